"""Objects of a drive: one per instance (instance classes) and one per stuff class.

Points are voxel-downsampled per class (centroid and *mean* colour of each voxel; the
original kept the first point, so its colours were sampled, not averaged), and objects with
too few points are dropped. Stuff objects span the whole drive; they are clustered per cell
later (``clustering.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from text2pos.kitti360.reader import Drive
from text2pos.labels import CLASS_INDEX, INSTANCE_CLASSES, LABEL_NAMES, MIN_POINTS, VOXEL_SIZE_M


@dataclass
class Objects:
    """Objects in a flat layout: object ``o`` owns ``xyz[offsets[o]:offsets[o+1]]``.

    ``xyz``: (P, 3) float64 world metres; ``rgb``: (P, 3) uint8; ``offsets``: (O+1,) int64;
    ``class_index``: (O,) int16 into ``labels.CLASS_NAMES``; ``instance_id``: (O,) int32 (the
    KITTI-360 instance id; for stuff, the id its points carry); ``is_stuff``: (O,) bool.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    offsets: np.ndarray
    class_index: np.ndarray
    instance_id: np.ndarray
    is_stuff: np.ndarray

    def __len__(self) -> int:
        return len(self.class_index)

    def points(self, o: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.offsets[o], self.offsets[o + 1]
        return self.xyz[a:b], self.rgb[a:b]


def voxel_downsample(
    xyz: np.ndarray, rgb: np.ndarray, voxel_m: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """One point per occupied voxel: the centroid of its points with their mean colour.

    Voxels are returned in the order of their first point, so the result is deterministic.
    """
    if not voxel_m or len(xyz) == 0:
        return xyz, rgb
    grid = np.floor(xyz / voxel_m).astype(np.int64)
    grid -= grid.min(0)
    extent = grid.max(0) + 1
    keys = (grid[:, 0] * extent[1] + grid[:, 1]) * extent[2] + grid[:, 2]
    _, first, inverse, counts = np.unique(
        keys, return_index=True, return_inverse=True, return_counts=True
    )
    values = np.column_stack([xyz, rgb.astype(np.float64)])
    sums = np.stack([np.bincount(inverse, values[:, c], len(counts)) for c in range(6)], 1)
    means = sums / counts[:, None]
    order = np.argsort(first, kind="stable")
    means = means[order]
    return means[:, :3], np.rint(means[:, 3:]).astype(np.uint8)


def extract_objects(drive: Drive) -> Objects:
    """Group a drive's points into downsampled objects (see module docstring)."""
    names = np.array([LABEL_NAMES.get(int(s), "") for s in np.unique(drive.semantic)])
    semantics = np.unique(drive.semantic)
    pieces_xyz, pieces_rgb, classes, instances, stuff = [], [], [], [], []
    for semantic, name in zip(semantics, names):
        in_class = np.flatnonzero(drive.semantic == semantic)
        if name in INSTANCE_CLASSES:
            ids, groups = np.unique(drive.instance[in_class], return_inverse=True)
            order = np.argsort(groups, kind="stable")
            bounds = np.searchsorted(groups[order], np.arange(len(ids) + 1))
            members = [in_class[order[bounds[k] : bounds[k + 1]]] for k in range(len(ids))]
            is_stuff = False
        else:
            ids, members, is_stuff = [int(drive.instance[in_class[0]])], [in_class], True
        for instance_id, idx in zip(ids, members):
            xyz, rgb = voxel_downsample(drive.xyz[idx], drive.rgb[idx], VOXEL_SIZE_M.get(name))
            if len(xyz) < MIN_POINTS[name]:
                continue
            pieces_xyz.append(xyz)
            pieces_rgb.append(rgb)
            classes.append(CLASS_INDEX[name])
            instances.append(int(instance_id))
            stuff.append(is_stuff)
    counts = np.array([len(p) for p in pieces_xyz], dtype=np.int64)
    return Objects(
        xyz=np.concatenate(pieces_xyz) if pieces_xyz else np.zeros((0, 3)),
        rgb=np.concatenate(pieces_rgb) if pieces_rgb else np.zeros((0, 3), np.uint8),
        offsets=np.concatenate([[0], np.cumsum(counts)]),
        class_index=np.array(classes, dtype=np.int16),
        instance_id=np.array(instances, dtype=np.int32),
        is_stuff=np.array(stuff, dtype=bool),
    )

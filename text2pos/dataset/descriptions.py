"""Query positions along the trajectory and their template descriptions.

A position is described by ``num_hints`` objects whose closest point is within
``hint_radius_m`` (in 2D; the original measured in 3D). Each hint reads
``The pose is {direction} of a {color} {class}.`` where the direction is where the
position lies relative to the object's closest point and the colour is the name of the
object's mean colour. Objects are seen as in a cell centred on the position: instances by
the in-cell criteria, stuff as DBSCAN clusters of its points in that cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from text2pos.config import PrepareConfig
from text2pos.dataset.cells import (
    SceneIndex,
    in_box,
    instances_in_box,
    stuff_clusters_in_box,
)
from text2pos.labels import CLASS_NAMES, COLOR_NAMES, color_name

DIRECTIONS: tuple[str, ...] = ("on-top", "north", "east", "south", "west")
STRATEGIES: tuple[str, ...] = ("closest", "directions", "classes")


def direction(offset_xy: np.ndarray, on_top_radius_m: float) -> np.ndarray:
    """Direction words for offsets ``pose - closest_point`` (..., 2), as indices into
    ``DIRECTIONS``: on-top within the radius, else east/west when |dx| >= |dy|."""
    dx, dy = offset_xy[..., 0], offset_xy[..., 1]
    horizontal = np.abs(dx) >= np.abs(dy)
    word = np.where(horizontal, np.where(dx > 0, 2, 4), np.where(dy > 0, 1, 3))
    return np.where(np.hypot(dx, dy) < on_top_radius_m, 0, word)


def hint_text(direction_index: int, color_index: int, class_index: int) -> str:
    return (
        f"The pose is {DIRECTIONS[direction_index]} of a "
        f"{COLOR_NAMES[color_index]} {CLASS_NAMES[class_index]}."
    )


def query_locations(trajectory_xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """(L, 2) locations every ``spacing_m`` metres of arc length along the trajectory."""
    step = np.linalg.norm(np.diff(trajectory_xy, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    s = np.arange(0.0, arc[-1] + 1e-9, spacing_m)
    return np.column_stack(
        [np.interp(s, arc, trajectory_xy[:, 0]), np.interp(s, arc, trajectory_xy[:, 1])]
    )


@dataclass
class SeenObject:
    """An object as seen from a position: ``source`` object index, ``cluster`` (0 for an
    instance), the indices of its points in the box (into the object's points), centre,
    closest point and mean colour."""

    source: int
    cluster: int
    point_idx: np.ndarray
    center: np.ndarray
    closest: np.ndarray
    rgb: np.ndarray
    distance: float
    class_index: int


def objects_in_box(
    index: SceneIndex, box: np.ndarray, conf: PrepareConfig, pose_xy: np.ndarray | None = None
) -> list[SeenObject]:
    """Instances and stuff clusters of ``box`` with geometry relative to ``pose_xy``."""
    seen = []
    objects = index.objects
    parts = [(o, 0, None) for o in instances_in_box(index, box, conf)]
    stuff = stuff_clusters_in_box(index, box, conf)
    for o, idx, labels in stuff.blocks:
        for k in range(1, int(labels.max(initial=0)) + 1):
            parts.append((o, k, idx[labels == k]))
    for o, k, idx in parts:
        xyz, rgb = objects.points(o)
        if idx is None:
            idx = np.flatnonzero(in_box(xyz, box))
        pts = xyz[idx]
        if pose_xy is None:
            closest, distance = pts.mean(0), 0.0
        else:
            d = np.hypot(pts[:, 0] - pose_xy[0], pts[:, 1] - pose_xy[1])
            j = int(d.argmin())
            closest, distance = pts[j], float(d[j])
        seen.append(
            SeenObject(
                source=int(o),
                cluster=int(k),
                point_idx=idx,
                center=pts.mean(0),
                closest=closest,
                rgb=rgb[idx].mean(0),
                distance=distance,
                class_index=int(objects.class_index[o]),
            )
        )
    return seen


def select(
    directions: np.ndarray, classes: np.ndarray, strategy: str, count: int
) -> tuple[int, ...]:
    """Pick ``count`` of the candidates (given sorted by distance) with one strategy:
    ``closest``: the closest ones; ``directions``: round-robin over the direction words, so
    that as many directions as possible are covered; ``classes``: round-robin over classes.
    Returns the picked candidate indices, increasing (so closest first)."""
    if strategy == "closest":
        return tuple(range(count))
    groups = directions if strategy == "directions" else classes
    queues: dict[int, list[int]] = {}
    for i, g in enumerate(groups):
        queues.setdefault(int(g), []).append(i)
    picked: list[int] = []
    while len(picked) < count:
        for queue in queues.values():
            if queue and len(picked) < count:
                picked.append(queue.pop(0))
    return tuple(sorted(picked))


@dataclass
class Queries:
    """Query positions of one scene and their descriptions (H hints each).

    Positions: ``pose_xy`` (Q, 2) world metres, ``pose_location`` (Q,) index of the
    trajectory location it was sampled around, ``pose_cell`` (Q,) its ground-truth cell.
    Descriptions: ``desc_pose`` (D,), ``desc_strategy`` (D,) index into ``STRATEGIES``.
    Hints, (D, H, ...): ``hint_source`` object index and ``hint_cluster`` (0 for an
    instance, else the stuff cluster seen from the position), ``hint_class``, ``hint_color``
    (index into ``COLOR_NAMES``), ``hint_direction`` (into ``DIRECTIONS``), ``hint_rgb`` mean
    colour 0-255, ``hint_center`` / ``hint_closest`` (D, H, 3) world, ``hint_cell_object``
    the matching object's index in the ground-truth cell's object list (-1: unmatched),
    ``hint_offset_center`` / ``hint_offset_closest`` (D, H, 2): pose minus the hinted
    object's centre / closest point, divided by the cell size, and ``hint_best_offset_*``
    the same for the matched cell object (0 when unmatched).
    """

    pose_xy: np.ndarray
    pose_location: np.ndarray
    pose_cell: np.ndarray
    desc_pose: np.ndarray
    desc_strategy: np.ndarray
    hint_source: np.ndarray
    hint_cluster: np.ndarray
    hint_class: np.ndarray
    hint_color: np.ndarray
    hint_direction: np.ndarray
    hint_rgb: np.ndarray
    hint_center: np.ndarray
    hint_closest: np.ndarray
    hint_cell_object: np.ndarray
    hint_offset_center: np.ndarray
    hint_offset_closest: np.ndarray
    hint_best_offset_center: np.ndarray
    hint_best_offset_closest: np.ndarray

    @classmethod
    def from_rows(cls, rows: dict[str, list], num_hints: int) -> Queries:
        """Queries from lists of per-position (``pose_*``), per-description (``desc_*``) and
        per-description hint rows (``hint_*``, H entries each), with the stored dtypes."""
        out = {}
        for name in cls.__dataclass_fields__:
            dtype = _DTYPES.get(name, np.float32)
            if rows[name]:
                out[name] = np.asarray(rows[name], dtype=dtype)
            else:
                out[name] = np.zeros(_empty_shape(name, num_hints), dtype=dtype)
        return cls(**out)

    def texts(self) -> list[list[str]]:
        return [
            [hint_text(d, c, k) for d, c, k in zip(dirs, cols, cls)]
            for dirs, cols, cls in zip(self.hint_direction, self.hint_color, self.hint_class)
        ]


_DTYPES = {
    "pose_xy": np.float64,
    "pose_location": np.int32,
    "pose_cell": np.int32,
    "desc_pose": np.int32,
    "desc_strategy": np.int8,
    "hint_source": np.int32,
    "hint_cluster": np.int16,
    "hint_class": np.int16,
    "hint_color": np.int8,
    "hint_direction": np.int8,
    "hint_cell_object": np.int32,
}  # the others are float32


def _empty_shape(name: str, num_hints: int) -> tuple[int, ...]:
    if name == "pose_xy":
        return (0, 2)
    if name in ("hint_rgb", "hint_center", "hint_closest"):
        return (0, num_hints, 3)
    if "offset" in name:
        return (0, num_hints, 2)
    return (0, num_hints) if name.startswith("hint_") else (0,)


def ground_truth_cell(pose_xy: np.ndarray, boxes: np.ndarray, tree) -> int:
    """The cell whose centre is nearest among those containing the position; -1 if none."""
    k = min(len(boxes), 32)
    if k == 0:
        return -1
    _, near = tree.query(pose_xy, k=k)
    for c in np.atleast_1d(near):
        if c < len(boxes) and in_box(pose_xy[None], boxes[c])[0]:
            return int(c)
    return -1


def match_in_cell(
    index: SceneIndex, cells, c: int, seen: SeenObject, conf: PrepareConfig
) -> tuple[int, np.ndarray]:
    """The object of cell c that a hinted object corresponds to (-1 if none), and its point
    indices. Instances match by identity; a stuff cluster matches the cell cluster of the same
    stuff object that shares the most points, if they share ``match_min_share`` of the smaller."""
    a, b = cells.object_offsets[c], cells.object_offsets[c + 1]
    sources, clusters = cells.object_source[a:b], cells.object_cluster[a:b]
    same = np.flatnonzero(sources == seen.source)
    if seen.cluster == 0:
        return (
            (int(same[0]), cells.object_points(c, int(same[0]), index.points_in_box))
            if len(same)
            else (-1, np.zeros(0, np.int64))
        )
    best, best_shared, best_idx = -1, 0, np.zeros(0, np.int64)
    for j in same:
        if clusters[j] == 0:
            continue
        idx = cells.object_points(c, int(j), index.points_in_box)
        shared = len(np.intersect1d(idx, seen.point_idx, assume_unique=True))
        if shared > best_shared:
            best, best_shared, best_idx = int(j), shared, idx
    if best >= 0 and best_shared >= conf.match_min_share * min(len(best_idx), len(seen.point_idx)):
        return best, best_idx
    return -1, np.zeros(0, np.int64)


def describe_scene(
    index: SceneIndex,
    cells,
    trajectory_xy: np.ndarray,
    conf: PrepareConfig,
    rng: np.random.Generator,
    progress=None,
) -> Queries:
    """Sample positions around the trajectory locations and describe each (module docstring)."""
    locations = query_locations(trajectory_xy, conf.location_spacing_m)
    shifts = rng.uniform(
        -conf.position_max_shift_m,
        conf.position_max_shift_m,
        (len(locations), conf.positions_per_location, 2),
    )
    positions = (locations[:, None, :] + shifts).reshape(-1, 2)
    location_of = np.repeat(np.arange(len(locations)), conf.positions_per_location)
    tree = cKDTree((cells.boxes[:, :2] + cells.boxes[:, 2:]) / 2) if len(cells) else None
    size = conf.cell_size_m
    H = conf.num_hints
    rows: dict[str, list] = {name: [] for name in Queries.__dataclass_fields__}
    for q, pose in enumerate(positions):
        if progress is not None:
            progress.update(1)
        c = ground_truth_cell(pose, cells.boxes, tree) if tree is not None else -1
        if c < 0:
            continue
        box = np.concatenate([pose - size / 2, pose + size / 2])
        seen = [
            s for s in objects_in_box(index, box, conf, pose) if s.distance <= conf.hint_radius_m
        ]
        if len(seen) < H:
            continue
        seen.sort(key=lambda s: (s.distance, s.source, s.cluster))
        closest = np.array([s.closest[:2] for s in seen])
        dirs = direction(pose - closest, conf.on_top_radius_m)
        classes = np.array([s.class_index for s in seen])
        chosen: dict[tuple[int, ...], str] = {}  # duplicates (same objects) are dropped
        for strategy in conf.strategies:
            chosen.setdefault(select(dirs, classes, strategy, H), strategy)
        p = len(rows["pose_xy"])
        rows["pose_xy"].append(pose)
        rows["pose_location"].append(location_of[q])
        rows["pose_cell"].append(c)
        matches = {}
        for strategy_pick, strategy in chosen.items():
            rows["desc_pose"].append(p)
            rows["desc_strategy"].append(STRATEGIES.index(strategy))
            hint = {name: [] for name in rows if name.startswith("hint_")}
            for i in strategy_pick:
                s = seen[i]
                if i not in matches:
                    matches[i] = match_in_cell(index, cells, c, s, conf)
                j, idx = matches[i]
                hint["hint_source"].append(s.source)
                hint["hint_cluster"].append(s.cluster)
                hint["hint_class"].append(s.class_index)
                hint["hint_color"].append(COLOR_NAMES.index(str(color_name(s.rgb))))
                hint["hint_direction"].append(dirs[i])
                hint["hint_rgb"].append(s.rgb)
                hint["hint_center"].append(s.center)
                hint["hint_closest"].append(s.closest)
                hint["hint_cell_object"].append(j)
                hint["hint_offset_center"].append((pose - s.center[:2]) / size)
                hint["hint_offset_closest"].append((pose - s.closest[:2]) / size)
                if j >= 0:
                    pts = index.objects.points(cells.object_source[cells.object_offsets[c] + j])[0][
                        idx
                    ]
                    d = np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1])
                    hint["hint_best_offset_center"].append((pose - pts[:, :2].mean(0)) / size)
                    hint["hint_best_offset_closest"].append((pose - pts[d.argmin(), :2]) / size)
                else:
                    hint["hint_best_offset_center"].append(np.zeros(2))
                    hint["hint_best_offset_closest"].append(np.zeros(2))
            for name, values in hint.items():
                rows[name].append(values)
    return Queries.from_rows(rows, H)

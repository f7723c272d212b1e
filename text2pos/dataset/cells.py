"""The cell database: square cells on a regular grid near the trajectory.

A cell holds (a) the instances with at least ``cell_min_share`` of their points, or at
least ``cell_min_points`` points, inside it, and (b) the DBSCAN clusters of each stuff
object's points inside it that have at least ``cluster_min_points`` points. Cells with
fewer than ``cell_min_objects`` objects are dropped. Membership of a point is half-open:
``x0 <= x < x0 + cell_size_m`` (same in y).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from text2pos.config import PrepareConfig
from text2pos.dataset.clustering import StuffGraph, keep_clusters
from text2pos.dataset.objects import Objects


@dataclass
class SceneIndex:
    """A drive's objects with what cell and query building need to be fast.

    ``graphs[o]``: the ``StuffGraph`` of stuff object o (its points sorted by tile);
    ``bounds``: (O, 4) xy bounding boxes ``x0, y0, x1, y1`` of every object.
    """

    objects: Objects
    graphs: dict[int, StuffGraph]
    bounds: np.ndarray

    def points_in_box(self, o: int, box: np.ndarray) -> np.ndarray:
        """Indices (increasing) of object o's points inside ``box``."""
        if o in self.graphs:
            return self.graphs[o].points_in_box(box)
        return np.flatnonzero(in_box(self.objects.points(o)[0], box))


def build_index(objects: Objects, conf: PrepareConfig, origin: np.ndarray) -> SceneIndex:
    graphs = {}
    for o in np.flatnonzero(objects.is_stuff):
        xyz, _ = objects.points(o)
        graphs[int(o)] = StuffGraph.build(
            xyz, conf.dbscan_eps_m, conf.dbscan_min_samples, conf.cell_stride_m, origin
        )
    bounds = np.zeros((len(objects), 4))
    for o in range(len(objects)):
        xyz, _ = objects.points(o)
        bounds[o] = [*xyz[:, :2].min(0), *xyz[:, :2].max(0)]
    return SceneIndex(objects, graphs, bounds)


def grid_origin(xy: np.ndarray, conf: PrepareConfig) -> np.ndarray:
    """A grid corner below every point, aligned to multiples of the stride in world metres."""
    margin = conf.cell_max_dist_m + conf.cell_size_m
    return np.floor((xy.min(0) - margin) / conf.cell_stride_m) * conf.cell_stride_m


def cell_boxes(trajectory_xy: np.ndarray, origin: np.ndarray, conf: PrepareConfig) -> np.ndarray:
    """(C, 4) candidate cell boxes ``x0, y0, x1, y1``: centres within ``cell_max_dist_m`` of
    the trajectory, on the stride grid anchored at ``origin``, ordered by (x0, y0)."""
    lo = trajectory_xy.min(0) - conf.cell_max_dist_m - conf.cell_size_m / 2
    hi = trajectory_xy.max(0) + conf.cell_max_dist_m
    i = np.arange(
        np.floor((lo[0] - origin[0]) / conf.cell_stride_m),
        (hi[0] - origin[0]) / conf.cell_stride_m + 1,
    )
    j = np.arange(
        np.floor((lo[1] - origin[1]) / conf.cell_stride_m),
        (hi[1] - origin[1]) / conf.cell_stride_m + 1,
    )
    gi, gj = np.meshgrid(i, j, indexing="ij")
    corners = origin + np.stack([gi.ravel(), gj.ravel()], axis=1) * conf.cell_stride_m
    centres = corners + conf.cell_size_m / 2
    dist, _ = cKDTree(trajectory_xy).query(
        centres, distance_upper_bound=conf.cell_max_dist_m + 1e-9
    )
    corners = corners[dist <= conf.cell_max_dist_m]
    return np.column_stack([corners, corners + conf.cell_size_m])


def in_box(xy: np.ndarray, box: np.ndarray) -> np.ndarray:
    """True (...) where points ``xy`` (..., 2 or 3; x and y are read) lie in boxes ``box``
    (..., 4) ``x0, y0, x1, y1``, half-open; the two broadcast."""
    return ((xy[..., :2] >= box[..., :2]) & (xy[..., :2] < box[..., 2:])).all(-1)


def instances_in_box(index: SceneIndex, box: np.ndarray, conf: PrepareConfig) -> list[int]:
    """Instances that belong to ``box`` by the in-cell criteria, by object index."""
    b = index.bounds
    overlap = (b[:, 0] < box[2]) & (b[:, 2] >= box[0]) & (b[:, 1] < box[3]) & (b[:, 3] >= box[1])
    found = []
    for o in np.flatnonzero(overlap & ~index.objects.is_stuff):
        xyz, _ = index.objects.points(o)
        inside = int(in_box(xyz, box).sum())
        if inside > 0 and (
            inside >= conf.cell_min_share * len(xyz) or inside >= conf.cell_min_points
        ):
            found.append(int(o))
    return found


@dataclass
class BoxClusters:
    """The kept clusters of the stuff objects in one box.

    ``blocks``: one ``(object, point_idx, labels)`` per stuff object with points in the box;
    ``labels`` is uint8 (0: in no kept cluster) over ``point_idx`` (increasing indices into
    the object's points). ``clusters``: ``(object, label)`` of each kept cluster, in order.
    """

    blocks: list[tuple[int, np.ndarray, np.ndarray]]
    clusters: list[tuple[int, int]]


def stuff_clusters_in_box(index: SceneIndex, box: np.ndarray, conf: PrepareConfig) -> BoxClusters:
    b = index.bounds
    blocks, clusters = [], []
    for o, graph in index.graphs.items():
        if not (b[o, 0] < box[2] and b[o, 2] >= box[0] and b[o, 1] < box[3] and b[o, 3] >= box[1]):
            continue
        idx, labels = graph.dbscan_in_box(box)
        if len(idx) == 0:
            continue
        kept = keep_clusters(labels, conf.cluster_min_points)
        blocks.append((o, idx, kept))
        clusters.extend((o, int(k)) for k in range(1, int(kept.max(initial=0)) + 1))
    return BoxClusters(blocks, clusters)


@dataclass
class Cells:
    """The cells of one scene.

    ``boxes``: (C, 4) ``x0, y0, x1, y1``; ``object_offsets``: (C+1,); cell c holds the objects
    ``object_source[a:b]`` (object index) with ``object_cluster[a:b]`` (0: an instance, the
    part of it inside the cell; k >= 1: cluster k of that stuff object in this cell).
    ``block_*``: the per-(cell, stuff object) uint8 cluster labels concatenated in
    ``labels``: block k is cell ``block_cell[k]``, object ``block_object[k]``, labels
    ``labels[block_offsets[k]:block_offsets[k+1]]`` over that object's points in the cell.
    """

    boxes: np.ndarray
    object_offsets: np.ndarray
    object_source: np.ndarray
    object_cluster: np.ndarray
    block_cell: np.ndarray
    block_object: np.ndarray
    block_offsets: np.ndarray
    labels: np.ndarray

    def __len__(self) -> int:
        return len(self.boxes)

    def block_labels(self, c: int, o: int) -> np.ndarray:
        """The cluster labels of stuff object o's points in cell c (blocks are in cell order)."""
        lo, hi = np.searchsorted(self.block_cell, [c, c + 1])
        k = lo + int(np.flatnonzero(self.block_object[lo:hi] == o)[0])
        return self.labels[self.block_offsets[k] : self.block_offsets[k + 1]]

    def object_points(
        self, c: int, j: int, points_in_box: Callable[[int, np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """Indices, into its source object's points, of the points of cell c's j-th object:
        the source's points in the cell, and of a stuff cluster only the cluster's.
        ``points_in_box(o, box)``: the indices of object o's points inside a box."""
        a = self.object_offsets[c]
        o, k = int(self.object_source[a + j]), int(self.object_cluster[a + j])
        idx = points_in_box(o, self.boxes[c])
        return idx if k == 0 else idx[self.block_labels(c, o) == k]


def build_cells(index: SceneIndex, boxes: np.ndarray, conf: PrepareConfig, progress=None) -> Cells:
    """Fill the candidate boxes with objects and drop cells with too few of them."""
    kept_boxes, sources, clusters_k, counts = [], [], [], []
    block_cell, block_object, block_labels = [], [], []
    for box in boxes:
        instances = instances_in_box(index, box, conf)
        stuff = stuff_clusters_in_box(index, box, conf)
        if progress is not None:
            progress.update(1)
        if len(instances) + len(stuff.clusters) < conf.cell_min_objects:
            continue
        c = len(kept_boxes)
        kept_boxes.append(box)
        sources.extend(instances + [o for o, _ in stuff.clusters])
        clusters_k.extend([0] * len(instances) + [k for _, k in stuff.clusters])
        counts.append(len(instances) + len(stuff.clusters))
        for o, _, labels in stuff.blocks:
            if labels.any():
                block_cell.append(c)
                block_object.append(o)
                block_labels.append(labels)
    block_sizes = np.array([len(x) for x in block_labels], dtype=np.int64)
    return Cells(
        boxes=np.array(kept_boxes, dtype=np.float64).reshape(-1, 4),
        object_offsets=np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]),
        object_source=np.array(sources, dtype=np.int32),
        object_cluster=np.array(clusters_k, dtype=np.int16),
        block_cell=np.array(block_cell, dtype=np.int32),
        block_object=np.array(block_object, dtype=np.int32),
        block_offsets=np.concatenate([[0], np.cumsum(block_sizes)]),
        labels=np.concatenate(block_labels) if block_labels else np.zeros(0, np.uint8),
    )

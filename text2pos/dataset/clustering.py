"""DBSCAN of a stuff object restricted to a box (a cell), for thousands of boxes.

KITTI360Pose splits each stuff object (vegetation, sidewalk, ...) into instances by running
DBSCAN on the object's points inside each cell. Run naively, every cell rebuilds a KD-tree
and recomputes neighbourhoods that its overlapping neighbours have already computed: that
cost (~0.2 s per cell) is what kept the paper at 10 m stride.

Here the eps-neighbourhood graph of each stuff object is built once. DBSCAN restricted to
a box is then a function of that graph alone: a point is *core* when it has at least
``min_samples`` neighbours (itself included) inside the box; clusters are the connected
components of core points; a border point joins the cluster of a core neighbour. The
labels are exactly scikit-learn's (``dbscan_reference``), including its numbering (clusters
in the order of their first core point) and its tie rule for border points reachable from
several clusters (the lowest-numbered cluster, since sklearn expands clusters one after
another in that order).

Points of a stuff object are kept sorted by their tile (``tile_m`` squares), so the points
of any box are a few contiguous index ranges, in increasing index order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

# Tile keys are tx * KEY_STRIDE + ty; districts are far smaller than KEY_STRIDE tiles.
KEY_STRIDE = 1 << 24


def tile_keys(xy: np.ndarray, tile_m: float, origin: np.ndarray) -> np.ndarray:
    tiles = np.floor((xy[:, :2] - origin) / tile_m).astype(np.int64)
    if len(tiles) and (tiles.min() < 0 or tiles.max() >= KEY_STRIDE):
        raise ValueError("points lie outside the tile grid; the grid origin is wrong")
    return tiles[:, 0] * KEY_STRIDE + tiles[:, 1]


def tile_order(xyz: np.ndarray, tile_m: float, origin: np.ndarray) -> np.ndarray:
    """The permutation that sorts points by tile (stable, so deterministic)."""
    return np.argsort(tile_keys(xyz, tile_m, origin), kind="stable")


@dataclass
class StuffGraph:
    """One stuff object's points (sorted by tile) and their eps-neighbourhood graph.

    ``xyz``: (P, 3); ``keys``: (P,) sorted tile keys; ``indptr`` (P+1,), ``indices`` (E,)
    int32: CSR adjacency of the pairs within ``eps`` (self excluded).
    """

    xyz: np.ndarray
    keys: np.ndarray
    tile_m: float
    origin: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray

    def __post_init__(self) -> None:
        self._local = np.full(len(self.xyz), -1, np.int32)

    @classmethod
    def build(cls, xyz: np.ndarray, eps: float, tile_m: float, origin: np.ndarray) -> StuffGraph:
        keys = tile_keys(xyz, tile_m, origin)
        if np.any(np.diff(keys) < 0):
            raise ValueError("stuff points must be sorted by tile (use tile_order)")
        pairs = cKDTree(xyz).query_pairs(eps, output_type="ndarray")
        src = np.concatenate([pairs[:, 0], pairs[:, 1]])
        dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
        order = np.lexsort((dst, src))  # rows by source, neighbours sorted within a row
        indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=len(xyz)))])
        return cls(xyz, keys, tile_m, np.asarray(origin), indptr, dst[order].astype(np.int32))

    def points_in_box(self, box: np.ndarray) -> np.ndarray:
        """Indices (increasing) of the points with x0 <= x < x1 and y0 <= y < y1.

        ``box``: (4,) ``x0, y0, x1, y1`` in world metres.
        """
        x0, y0, x1, y1 = box
        ox, oy = self.origin
        tx0, tx1 = int(np.floor((x0 - ox) / self.tile_m)), int(np.floor((x1 - ox) / self.tile_m))
        ty0, ty1 = int(np.floor((y0 - oy) / self.tile_m)), int(np.floor((y1 - oy) / self.tile_m))
        tx = np.arange(max(tx0, 0), tx1 + 1)
        lo = np.searchsorted(self.keys, tx * KEY_STRIDE + max(ty0, 0), "left")
        hi = np.searchsorted(self.keys, tx * KEY_STRIDE + ty1, "right")
        idx = _ranges(lo, hi)
        xy = self.xyz[idx, :2]
        inside = (xy[:, 0] >= x0) & (xy[:, 0] < x1) & (xy[:, 1] >= y0) & (xy[:, 1] < y1)
        return idx[inside]

    def dbscan_in_box(self, box: np.ndarray, min_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """DBSCAN of the points in ``box``, identical to ``dbscan_reference`` on them.

        Returns:
            idx: (n,) int64 indices of the points in the box, increasing.
            labels: (n,) int64 cluster per point, -1 for noise, numbered as sklearn does.
        """
        idx = self.points_in_box(box)
        n = len(idx)
        if n == 0:
            return idx, np.zeros(0, np.int64)
        starts, ends = self.indptr[idx], self.indptr[idx + 1]
        dst = self.indices[_ranges(starts, ends)]
        src = np.repeat(np.arange(n, dtype=np.int32), ends - starts)
        # Global-to-local map through a scratch array (reset before returning).
        self._local[idx] = np.arange(n, dtype=np.int32)
        local = self._local[dst]
        self._local[idx] = -1
        inside = local >= 0
        src, dst = src[inside], local[inside]
        core = np.bincount(src, minlength=n) + 1 >= min_samples
        labels = np.full(n, -1, np.int64)
        if not core.any():
            return idx, labels
        both = core[src] & core[dst]
        # src is non-decreasing, so the CSR matrix can be assembled without sorting.
        indptr = np.concatenate([[0], np.cumsum(np.bincount(src[both], minlength=n))])
        graph = csr_matrix((np.ones(int(both.sum()), np.int8), dst[both], indptr), (n, n))
        graph.has_sorted_indices = True  # rows keep the sorted order of the global graph
        # The graph is symmetric, so strong components are the undirected ones, and
        # scipy needs no transpose for them.
        _, component = connected_components(graph, directed=True, connection="strong")
        core_idx = np.flatnonzero(core)
        comps, first = np.unique(component[core_idx], return_index=True)
        rank = np.empty(component.max() + 1, np.int64)
        rank[comps[np.argsort(first)]] = np.arange(len(comps))
        labels[core_idx] = rank[component[core_idx]]
        border = ~core[src] & core[dst]
        if border.any():
            best = np.full(n, np.iinfo(np.int64).max)
            np.minimum.at(best, src[border], labels[dst[border]])
            reached = best != np.iinfo(np.int64).max
            labels[reached] = best[reached]
        return idx, labels


def _ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(lo[i], hi[i])`` for all i, vectorised."""
    lengths = np.maximum(hi - lo, 0)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    shift = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return np.arange(total) + shift


def dbscan_reference(xyz: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """The paper's way: scikit-learn DBSCAN on one cell's points of one stuff object."""
    from sklearn.cluster import DBSCAN

    if len(xyz) == 0:
        return np.zeros(0, np.int64)
    return DBSCAN(eps=eps, min_samples=min_samples).fit(xyz).labels_.astype(np.int64)


def keep_clusters(labels: np.ndarray, min_points: int) -> np.ndarray:
    """Relabel: clusters with >= ``min_points`` points become 1..K (in label order), the rest 0.

    Returns uint8 labels (a cell holds far fewer than 255 clusters of one stuff object).
    """
    out = np.zeros(len(labels), np.uint8)
    if len(labels) == 0:
        return out
    counts = np.bincount(labels[labels >= 0], minlength=1)
    big = np.flatnonzero(counts >= min_points)
    if len(big) > 255:
        raise ValueError(f"{len(big)} clusters in one box; at most 255 are supported")
    new = np.zeros(len(counts) + 1, np.uint8)
    new[big] = np.arange(1, len(big) + 1)
    out[labels >= 0] = new[labels[labels >= 0]]
    return out

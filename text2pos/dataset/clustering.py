"""DBSCAN of a stuff object restricted to a box (a cell), for thousands of boxes.

KITTI360Pose splits each stuff object (vegetation, sidewalk, ...) into instances by running
DBSCAN on the object's points inside each cell. Run naively, every cell rebuilds a KD-tree
and recomputes neighbourhoods that its overlapping neighbours have already computed: that
cost (~0.2 s per cell) is what kept the paper at 10 m stride.

Here the eps-neighbourhood graph of each stuff object is built once (a KD-tree pair query).
DBSCAN restricted to a box is then a function of that graph alone: a point is *core* when
it has at least ``min_samples`` neighbours (itself included) inside the box, and clusters
grow from core points through the graph's edges inside the box. The expansion is
scikit-learn's own algorithm (``dbscan_inner``), compiled, so the labels are exactly those
of ``dbscan_reference``, including the numbering and the cluster a border point reachable
from two clusters joins.

Points of a stuff object are kept sorted by their tile (``tile_m`` squares, the cell
stride), so the points of any box are a few contiguous index ranges, in increasing order.

Cells are unions of whole tiles, and neighbouring cells share most of their tiles. For
such a box the work shared between cells is done once per tile: a point's neighbours are
counted per neighbouring tile (so its in-box degree is a sum of at most 9 counts, no edge
visited), and the core points of each tile are joined into *tile components* through the
edges inside the tile. A box then only joins tile components through the edges that cross
tile borders, re-splits the rare tile component that lost a core point at the box's edge,
and assigns border points. Any other box (a query position's) takes the plain expansion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import cKDTree

# Tile keys are tx * KEY_STRIDE + ty; districts are far smaller than KEY_STRIDE tiles.
KEY_STRIDE = 1 << 24


def tile_keys(xy: np.ndarray, tile_m: float, origin: np.ndarray) -> np.ndarray:
    tiles = np.floor((xy[:, :2] - origin) / tile_m).astype(np.int64)
    if len(tiles) and (tiles.min() < 0 or tiles.max() >= KEY_STRIDE):
        raise ValueError("points lie outside the tile grid; the grid origin is wrong")
    return tiles[:, 0] * KEY_STRIDE + tiles[:, 1]


def points_in_box(
    xyz: np.ndarray, keys: np.ndarray, tile_m: float, origin: np.ndarray, box: np.ndarray
) -> np.ndarray:
    """Indices (increasing) of the points with ``x0 <= x < x1`` and ``y0 <= y < y1``, for
    points sorted by their tile ``keys`` (``tile_keys``): only the tiles under the box are
    read. ``box``: (4,) ``x0, y0, x1, y1`` in world metres; tiles below the grid hold no
    points, so the range is clamped at 0."""
    x0, y0, x1, y1 = box
    ox, oy = origin
    tx0, tx1 = int(np.floor((x0 - ox) / tile_m)), int(np.floor((x1 - ox) / tile_m))
    ty0, ty1 = int(np.floor((y0 - oy) / tile_m)), int(np.floor((y1 - oy) / tile_m))
    tx = np.arange(max(tx0, 0), tx1 + 1)
    lo = np.searchsorted(keys, tx * KEY_STRIDE + max(ty0, 0), "left")
    hi = np.searchsorted(keys, tx * KEY_STRIDE + ty1, "right")
    return _inside_of_ranges(xyz, lo, hi, float(x0), float(y0), float(x1), float(y1))


@numba.njit(cache=True, nogil=True)
def _inside_of_ranges(
    xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: float, y0: float, x1: float, y1: float
) -> np.ndarray:
    """The indices in ``lo[i]:hi[i]`` (over all i, in order) of the points inside the box;
    float32 points compare as float64. One pass, with no index or mask arrays: the
    descriptions of a scene ask for some 35 000 boxes."""
    out = np.empty(max(int(np.maximum(hi - lo, 0).sum()), 0), np.int64)
    n = 0
    for r in range(len(lo)):
        for i in range(lo[r], hi[r]):
            x, y = np.float64(xyz[i, 0]), np.float64(xyz[i, 1])
            if x >= x0 and x < x1 and y >= y0 and y < y1:
                out[n] = i
                n += 1
    return out[:n]


def tile_order(xyz: np.ndarray, tile_m: float, origin: np.ndarray) -> np.ndarray:
    """The permutation that sorts points by tile (stable, so deterministic)."""
    return np.argsort(tile_keys(xyz, tile_m, origin), kind="stable")


@dataclass
class StuffGraph:
    """One stuff object's points (sorted by tile) and their eps-neighbourhood graph.

    ``xyz``: (P, 3); ``keys``: (P,) sorted tile keys; ``indptr`` (P+1,), ``indices`` (E,)
    int32: CSR adjacency of the pairs within ``eps`` (self excluded). Per point: ``tx``,
    ``ty`` its tile; ``counts`` (P, 9) its neighbours per neighbouring tile
    (``(dx + 1) * 3 + dy + 1``); ``component`` its tile component (-1: never core).
    ``cross_indptr`` / ``cross_indices``: the CSR of the edges between core points of
    different tiles.
    """

    xyz: np.ndarray
    keys: np.ndarray
    tile_m: float
    origin: np.ndarray
    min_samples: int
    indptr: np.ndarray
    indices: np.ndarray
    tx: np.ndarray
    ty: np.ndarray
    counts: np.ndarray
    component: np.ndarray
    cross_indptr: np.ndarray
    cross_indices: np.ndarray

    def __post_init__(self) -> None:
        self._local = np.full(len(self.xyz), -1, np.int32)
        n_components = int(self.component.max(initial=-1)) + 1
        self._representative = np.full(n_components, -1, np.int32)
        self._split = np.zeros(n_components, np.bool_)

    @classmethod
    def build(
        cls, xyz: np.ndarray, eps: float, min_samples: int, tile_m: float, origin: np.ndarray
    ) -> StuffGraph:
        if tile_m <= eps:
            raise ValueError(f"tiles ({tile_m} m) must be larger than eps ({eps} m)")
        keys = tile_keys(xyz, tile_m, origin)
        if np.any(np.diff(keys) < 0):
            raise ValueError("stuff points must be sorted by tile (use tile_order)")
        pairs = cKDTree(xyz).query_pairs(eps, output_type="ndarray")
        indptr, indices = _symmetric_csr(pairs, len(xyz))
        del pairs
        tx = (keys // KEY_STRIDE).astype(np.int32)
        ty = (keys % KEY_STRIDE).astype(np.int32)
        counts, component, cross_indptr, cross_indices = _tile_structure(
            indptr, indices, tx, ty, min_samples
        )
        return cls(
            xyz,
            keys,
            tile_m,
            np.asarray(origin),
            min_samples,
            indptr,
            indices,
            tx,
            ty,
            counts,
            component,
            cross_indptr,
            cross_indices,
        )

    def points_in_box(self, box: np.ndarray) -> np.ndarray:
        """Indices (increasing) of the points with x0 <= x < x1 and y0 <= y < y1.

        ``box``: (4,) ``x0, y0, x1, y1`` in world metres.
        """
        return points_in_box(self.xyz, self.keys, self.tile_m, self.origin, box)

    def tile_range(self, box: np.ndarray) -> tuple[int, int, int, int] | None:
        """The tiles ``tx0, tx1, ty0, ty1`` (inclusive) that make up ``box``, or None when the
        box is not a union of whole tiles."""
        ox, oy = self.origin
        t = [(box[0] - ox) / self.tile_m, (box[2] - ox) / self.tile_m]
        t += [(box[1] - oy) / self.tile_m, (box[3] - oy) / self.tile_m]
        r = [round(v) for v in t]
        if any(abs(v - w) > 1e-9 for v, w in zip(t, r)) or r[0] < 0 or r[2] < 0:
            return None
        return r[0], r[1] - 1, r[2], r[3] - 1

    def dbscan_in_box(self, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DBSCAN of the points in ``box``, identical to ``dbscan_reference`` on them.

        Returns:
            idx: (n,) int64 indices of the points in the box, increasing.
            labels: (n,) int64 cluster per point, -1 for noise, numbered as sklearn does.
        """
        idx = self.points_in_box(box)
        tiles = self.tile_range(box)
        if tiles is not None:
            # Whole tiles: valid only if the box's points are exactly its tiles' points
            # (a point on a tile border could round to the other side).
            tx0, tx1, ty0, ty1 = tiles
            tx = np.arange(tx0, tx1 + 1)
            lo = np.searchsorted(self.keys, tx * KEY_STRIDE + ty0, "left")
            hi = np.searchsorted(self.keys, tx * KEY_STRIDE + ty1, "right")
            if int((hi - lo).sum()) == len(idx) and np.array_equal(_ranges(lo, hi), idx):
                labels = _dbscan_tiles(
                    idx,
                    tx0,
                    tx1,
                    ty0,
                    ty1,
                    self.indptr,
                    self.indices,
                    self.tx,
                    self.ty,
                    self.counts,
                    self.component,
                    self.cross_indptr,
                    self.cross_indices,
                    self._local,
                    self._representative,
                    self._split,
                    self.min_samples,
                )
                return idx, labels
        labels = _dbscan_kernel(idx, self.indptr, self.indices, self._local, self.min_samples)
        return idx, labels


@numba.njit(cache=True, nogil=True)
def _dbscan_kernel(idx, indptr, indices, local, min_samples):  # pragma: no cover (compiled)
    """sklearn's ``dbscan_inner`` on the subgraph induced by ``idx``.

    ``local`` is a scratch map from point index to position in ``idx`` (-1 elsewhere); it is
    restored before returning. Core: at least ``min_samples`` neighbours in the box, the
    point itself included. Clusters grow depth-first from each unlabelled core point in index
    order, so numbering and the label of a border point reached by two clusters are sklearn's.
    """
    n = idx.shape[0]
    for i in range(n):
        local[idx[i]] = i
    core = np.zeros(n, np.bool_)
    for i in range(n):
        count = 1
        for e in range(indptr[idx[i]], indptr[idx[i] + 1]):
            if local[indices[e]] >= 0:
                count += 1
        core[i] = count >= min_samples
    labels = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int64)
    label = 0
    for start in range(n):
        if labels[start] != -1 or not core[start]:
            continue
        top = 0
        i = start
        while True:
            if labels[i] == -1:
                labels[i] = label
                if core[i]:
                    for e in range(indptr[idx[i]], indptr[idx[i] + 1]):
                        v = local[indices[e]]
                        if v >= 0 and labels[v] == -1:
                            if top == stack.shape[0]:
                                grown = np.empty(2 * top, np.int64)
                                grown[:top] = stack
                                stack = grown
                            stack[top] = v
                            top += 1
            if top == 0:
                break
            top -= 1
            i = stack[top]
        label += 1
    for i in range(n):
        local[idx[i]] = -1
    return labels


@numba.njit(cache=True, nogil=True)
def _find(parent, i):  # pragma: no cover (compiled)
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:
        parent[i], i = root, parent[i]
    return root


@numba.njit(cache=True, nogil=True)
def _union(parent, i, j):  # pragma: no cover (compiled)
    a, b = _find(parent, i), _find(parent, j)
    if a != b:
        parent[max(a, b)] = min(a, b)


@numba.njit(cache=True, nogil=True)
def _number_components(parent, core):  # pragma: no cover (compiled)
    """Union-find components of the core points numbered 0, 1, ... in the order of their
    first point (sklearn's cluster order); -1 for points that are not core."""
    n = core.shape[0]
    labels = np.full(n, -1, np.int64)
    number = np.full(n, -1, np.int64)
    label = 0
    for i in range(n):
        if core[i]:
            r = _find(parent, i)
            if number[r] == -1:
                number[r] = label
                label += 1
            labels[i] = number[r]
    return labels


@numba.njit(cache=True, nogil=True)
def _symmetric_csr(pairs, n):  # pragma: no cover (compiled)
    """CSR adjacency (both directions) of an (E, 2) pair list, by counting sort."""
    indptr = np.zeros(n + 1, np.int64)
    for e in range(pairs.shape[0]):
        indptr[pairs[e, 0] + 1] += 1
        indptr[pairs[e, 1] + 1] += 1
    for p in range(n):
        indptr[p + 1] += indptr[p]
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[n], np.int32)
    for e in range(pairs.shape[0]):
        a, b = pairs[e, 0], pairs[e, 1]
        indices[fill[a]] = b
        fill[a] += 1
        indices[fill[b]] = a
        fill[b] += 1
    return indptr, indices


@numba.njit(cache=True, nogil=True)
def _tile_structure(indptr, indices, tx, ty, min_samples):  # pragma: no cover (compiled)
    """Per point: neighbours per neighbouring tile, and tile components of the points that
    are core when nothing is cut off; the CSR of the core-core edges crossing tiles."""
    n = tx.shape[0]
    counts = np.zeros((n, 9), np.int32)
    for p in range(n):
        for e in range(indptr[p], indptr[p + 1]):
            q = indices[e]
            counts[p, (tx[q] - tx[p] + 1) * 3 + ty[q] - ty[p] + 1] += 1
    core = np.zeros(n, np.bool_)
    for p in range(n):
        core[p] = counts[p].sum() + 1 >= min_samples
    parent = np.arange(n)
    cross_count = np.zeros(n + 1, np.int64)
    for p in range(n):
        if not core[p]:
            continue
        for e in range(indptr[p], indptr[p + 1]):
            q = indices[e]
            if core[q]:
                if tx[q] == tx[p] and ty[q] == ty[p]:
                    _union(parent, p, q)
                else:
                    cross_count[p + 1] += 1
    component = _number_components(parent, core).astype(np.int32)
    cross_indptr = np.cumsum(cross_count)
    cross_indices = np.empty(cross_indptr[n], np.int32)
    for p in range(n):
        if not core[p]:
            continue
        f = cross_indptr[p]
        for e in range(indptr[p], indptr[p + 1]):
            q = indices[e]
            if core[q] and not (tx[q] == tx[p] and ty[q] == ty[p]):
                cross_indices[f] = q
                f += 1
    return counts, component, cross_indptr, cross_indices


@numba.njit(cache=True, nogil=True)
def _dbscan_tiles(
    idx,
    tx0,
    tx1,
    ty0,
    ty1,
    indptr,
    indices,
    tx,
    ty,
    counts,
    component,
    cross_indptr,
    cross_indices,
    local,
    representative,
    split,
    min_samples,
):  # pragma: no cover (compiled)
    """DBSCAN of a box made of whole tiles, from the per-tile structure (module docstring).

    Scratch arrays ``local``, ``representative`` (-1) and ``split`` (False) are restored.
    """
    n = idx.shape[0]
    for i in range(n):
        local[idx[i]] = i
    # 1. Core in the box: the neighbours in the tiles that belong to the box.
    core = np.zeros(n, np.bool_)
    for i in range(n):
        p = idx[i]
        if component[p] < 0:
            continue
        degree = 1
        for dx in range(-1, 2):
            if tx0 <= tx[p] + dx <= tx1:
                for dy in range(-1, 2):
                    if ty0 <= ty[p] + dy <= ty1:
                        degree += counts[p, (dx + 1) * 3 + dy + 1]
        core[i] = degree >= min_samples
        if not core[i]:
            split[component[p]] = True  # lost a core point at the box's edge
    # 2. Tile components: one node each, unless split (then through intra-tile edges).
    parent = np.arange(n)
    for i in range(n):
        if core[i]:
            c = component[idx[i]]
            if not split[c]:
                if representative[c] == -1:
                    representative[c] = i
                parent[i] = representative[c]
    for i in range(n):
        p = idx[i]
        if core[i] and split[component[p]]:
            for e in range(indptr[p], indptr[p + 1]):
                j = local[indices[e]]
                if j > i and core[j] and component[indices[e]] == component[p]:
                    _union(parent, i, j)
    # 3. Join through the core-core edges that cross tile borders inside the box.
    for i in range(n):
        if core[i]:
            p = idx[i]
            for e in range(cross_indptr[p], cross_indptr[p + 1]):
                j = local[cross_indices[e]]
                if j > i and core[j]:
                    _union(parent, i, j)
    # 4. Number clusters by their first core point, as sklearn does.
    labels = _number_components(parent, core)
    # 5. A border point joins the lowest-numbered cluster among its core neighbours.
    for i in range(n):
        if not core[i]:
            p = idx[i]
            best = -1
            for e in range(indptr[p], indptr[p + 1]):
                j = local[indices[e]]
                if j >= 0 and core[j] and (best == -1 or labels[j] < best):
                    best = labels[j]
            labels[i] = best
    for i in range(n):
        p = idx[i]
        local[p] = -1
        if component[p] >= 0:
            representative[component[p]] = -1
            split[component[p]] = False
    return labels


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

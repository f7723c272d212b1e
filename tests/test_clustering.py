import numpy as np
import pytest

from text2pos.dataset.clustering import (
    StuffGraph,
    _ranges,
    dbscan_reference,
    keep_clusters,
    points_in_box,
    tile_keys,
    tile_order,
)

ORIGIN = np.array([-100.0, -100.0])


def blobs(rng, n_blobs=12, size=60, spread=0.35, extent=40.0):
    centres = rng.uniform(-extent / 2, extent / 2, (n_blobs, 3)) * [1, 1, 0.1]
    pts = np.concatenate([c + rng.normal(0, spread, (size, 3)) for c in centres])
    noise = rng.uniform(-extent / 2, extent / 2, (size, 3))
    return np.concatenate([pts, noise])


def graph_of(xyz, tile_m=10.0, eps=0.75, min_samples=5):
    xyz = xyz[tile_order(xyz, tile_m, ORIGIN)]
    return StuffGraph.build(xyz, eps, min_samples, tile_m, ORIGIN), xyz


def check_box(graph, xyz, box, eps=0.75):
    idx, labels = graph.dbscan_in_box(box)
    x, y = xyz[:, 0], xyz[:, 1]
    inside = np.flatnonzero((x >= box[0]) & (x < box[2]) & (y >= box[1]) & (y < box[3]))
    np.testing.assert_array_equal(idx, inside)
    np.testing.assert_array_equal(labels, dbscan_reference(xyz[inside], eps, graph.min_samples))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("min_samples", [3, 5, 8])
def test_any_box_equals_sklearn(seed, min_samples):
    rng = np.random.default_rng(seed)
    graph, xyz = graph_of(blobs(rng), min_samples=min_samples)
    for _ in range(12):
        x0, y0 = rng.uniform(-25, 5, 2)
        size = rng.choice([5.0, 13.0, 30.0])
        box = np.array([x0, y0, x0 + size, y0 + size])
        assert graph.tile_range(box) is None  # the plain expansion
        check_box(graph, xyz, box)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("tile_m", [3.0, 5.0, 10.0])
@pytest.mark.parametrize("min_samples", [3, 5, 8])
def test_tile_aligned_box_equals_sklearn(seed, tile_m, min_samples):
    # Dense blobs cut by tile borders, so tile components are split and joined.
    rng = np.random.default_rng(seed)
    cloud = blobs(rng, n_blobs=25, size=80, spread=0.6)
    graph, xyz = graph_of(cloud, tile_m, min_samples=min_samples)
    for _ in range(12):
        i, j = np.floor(rng.uniform(75, 115, 2) / tile_m)
        cells = int(rng.choice([1, 2, 3, 6]))
        corner = ORIGIN + np.array([i, j]) * tile_m
        box = np.concatenate([corner, corner + cells * tile_m])
        assert graph.tile_range(box) is not None  # the tile path
        check_box(graph, xyz, box)


def test_border_point_between_two_clusters_joins_the_first():
    # Two dense groups and one point within eps of a core point of each, but itself not core.
    left = np.column_stack([np.linspace(0, 0.4, 6), np.zeros(6), np.zeros(6)])
    right = left + [2.0, 0, 0]
    bridge = np.array([[1.2, 0.0, 0.0]])
    xyz = np.concatenate([left, right, bridge])
    for box in ([-1.0, -1.0, 5.0, 5.0], [-10.0, -10.0, 10.0, 10.0]):  # plain, then tiles
        graph, sorted_xyz = graph_of(xyz, eps=0.85)
        idx, labels = graph.dbscan_in_box(np.array(box))
        ref = dbscan_reference(sorted_xyz[idx], 0.85, 5)
        np.testing.assert_array_equal(labels, ref)
        assert len(set(ref[ref >= 0])) == 2


def test_empty_box():
    graph, _ = graph_of(blobs(np.random.default_rng(0)))
    idx, labels = graph.dbscan_in_box(np.array([500.0, 500.0, 530.0, 530.0]))
    assert len(idx) == 0 and len(labels) == 0


def test_unsorted_points_are_refused():
    xyz = np.array([[50.0, 0, 0], [0.0, 0, 0]])
    with pytest.raises(ValueError, match="sorted by tile"):
        StuffGraph.build(xyz, 0.75, 5, 10.0, ORIGIN)


def test_keep_clusters():
    labels = np.array([0, 0, 0, 1, -1, 2, 2, 2, 2, 1])
    np.testing.assert_array_equal(keep_clusters(labels, 3), [1, 1, 1, 0, 0, 2, 2, 2, 2, 0])
    assert keep_clusters(labels, 3).dtype == np.uint8


def test_points_in_box_matches_naive():
    # float32 points, boxes whose edges fall on points, on tile borders and below the grid
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-60, 60, (4000, 3)).astype(np.float32)
    xyz = xyz[tile_order(xyz, 8.0, ORIGIN)]
    keys = tile_keys(xyz, 8.0, ORIGIN)
    x, y = xyz[:, 0].astype(np.float64), xyz[:, 1].astype(np.float64)
    boxes = [rng.uniform(-70, 70, 2).tolist() + [0, 0] for _ in range(40)]
    boxes = [[a, b, a + rng.uniform(0, 40), b + rng.uniform(0, 40)] for a, b, _, _ in boxes]
    boxes += [[float(x[7]), float(y[7]), float(x[9]), float(y[9])], [-100.0, -100.0, -92.0, -84.0]]
    boxes += [[-150.0, -150.0, -20.0, 10.0], [-4.0, -4.0, -4.0, 30.0]]
    for box in boxes:
        x0, y0, x1, y1 = box
        naive = np.flatnonzero((x >= x0) & (x < x1) & (y >= y0) & (y < y1))
        np.testing.assert_array_equal(points_in_box(xyz, keys, 8.0, ORIGIN, np.array(box)), naive)


def test_ranges_matches_naive():
    lo, hi = np.array([3, 10, 10, 20]), np.array([6, 10, 12, 21])
    naive = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])
    np.testing.assert_array_equal(_ranges(lo, hi), naive)

import numpy as np

from text2pos.config import PrepareConfig
from text2pos.dataset.cells import build_cells, build_index, cell_boxes, in_box, instances_in_box
from text2pos.dataset.objects import Objects, voxel_downsample
from text2pos.labels import CLASS_INDEX

CONF = PrepareConfig(cell_min_objects=1)
ORIGIN = np.array([-200.0, -200.0])


def make_objects(parts):
    """parts: list of (class name, xyz array, is_stuff)."""
    xyz = np.concatenate([p[1] for p in parts])
    counts = [len(p[1]) for p in parts]
    return Objects(
        xyz=xyz.astype(np.float64),
        rgb=np.full((len(xyz), 3), 100, np.uint8),
        offsets=np.concatenate([[0], np.cumsum(counts)]),
        class_index=np.array([CLASS_INDEX[p[0]] for p in parts], np.int16),
        instance_id=np.arange(len(parts), dtype=np.int32),
        is_stuff=np.array([p[2] for p in parts]),
    )


def line(x0, x1, n, y=5.0):
    return np.column_stack([np.linspace(x0, x1, n, endpoint=False), np.full(n, y), np.zeros(n)])


def test_in_cell_criteria():
    box = np.array([0.0, 0.0, 30.0, 30.0])
    objects = make_objects(
        [
            ("pole", line(25, 31, 30), False),  # 25 of 30 points inside: in (share)
            ("building", line(20, 120, 1000), False),  # 100 of 1000 inside: 10% and < 250: out
            ("building", line(-10, 290, 3000), False),  # 300 inside: 10% but >= 250 points: in
            ("lamp", line(20, 50, 30), False),  # exactly 1/3 inside: in
            ("lamp", line(21.5, 51.5, 30), False),  # 9 of 30 inside: out
            ("box", line(40, 45, 30), False),  # outside
        ]
    )
    index = build_index(objects, CONF, ORIGIN)
    assert instances_in_box(index, box, CONF) == [0, 2, 3]


def test_half_open_boundary():
    xy = np.array([[0.0, 0.0], [30.0, 5.0], [29.999, 29.999], [5.0, 30.0]])
    assert in_box(xy, np.array([0.0, 0.0, 30.0, 30.0])).tolist() == [True, False, True, False]


def test_in_box_broadcasts_points_against_boxes():
    xyz = np.array([[1.0, 1.0, 7.0], [12.0, 3.0, -2.0]])  # z is not read
    boxes = np.array([[0.0, 0.0, 10.0, 10.0], [10.0, 0.0, 20.0, 10.0], [1.0, 1.0, 2.0, 2.0]])
    table = in_box(xyz[:, None], boxes[None, :])
    assert table.shape == (2, 3)
    assert table.tolist() == [[True, False, True], [False, True, False]]


def test_cell_grid_near_trajectory():
    conf = PrepareConfig()
    trajectory = np.column_stack([np.arange(0, 200.0), np.zeros(200)])
    origin = np.array([-100.0, -100.0])
    boxes = cell_boxes(trajectory, origin, conf)
    centres = (boxes[:, :2] + boxes[:, 2:]) / 2
    assert np.allclose(boxes[:, 2] - boxes[:, 0], 30.0)
    assert np.allclose(np.abs(centres[:, 1]), np.abs(centres[:, 1]).round())
    # every centre within 30 m of the trajectory; the grid is on the 10 m stride
    assert (np.abs(centres[:, 1]) <= 30.0 + 1e-9).all()
    assert np.allclose(((boxes[:, :2] - origin) / 10.0) % 1, 0)
    # and none is missed: each point of the band |y| <= 30 at the grid's x range has one
    ys = np.unique(centres[:, 1])
    assert ys.min() <= -25 and ys.max() >= 25


def test_stuff_clusters_and_min_objects():
    rng = np.random.default_rng(0)
    # Two separate hedges (stuff, 400 points each) and a small blob that is below 250 points.
    hedge1 = np.column_stack(
        [rng.uniform(2, 12, 400), rng.uniform(2, 3, 400), rng.uniform(0, 1, 400)]
    )
    hedge2 = hedge1 + [0, 15, 0]
    blob = np.column_stack([rng.uniform(20, 22, 100), rng.uniform(20, 22, 100), np.zeros(100)])
    veg = np.concatenate([hedge1, hedge2, blob])
    from text2pos.dataset.clustering import tile_order

    veg = veg[tile_order(veg, 10.0, ORIGIN)]
    objects = make_objects([("vegetation", veg, True), ("pole", line(25, 26, 30), False)])
    conf = PrepareConfig(cell_min_objects=3)
    index = build_index(objects, conf, ORIGIN)
    cells = build_cells(
        index, np.array([[0.0, 0.0, 30.0, 30.0], [100.0, 100.0, 130.0, 130.0]]), conf
    )
    assert len(cells) == 1  # the empty cell is dropped
    assert cells.object_source.tolist() == [1, 0, 0]
    assert cells.object_cluster.tolist() == [0, 1, 2]
    labels = cells.labels[cells.block_offsets[0] : cells.block_offsets[1]]
    assert np.bincount(labels).tolist() == [100, 400, 400]


def test_voxel_downsample_averages_colour():
    xyz = np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [1.1, 0.1, 0.1]])
    rgb = np.array([[0, 0, 0], [100, 200, 50], [10, 10, 10]], np.uint8)
    out_xyz, out_rgb = voxel_downsample(xyz, rgb, 0.5)
    np.testing.assert_allclose(out_xyz, [[0.15, 0.15, 0.15], [1.1, 0.1, 0.1]])
    np.testing.assert_array_equal(out_rgb, [[50, 100, 25], [10, 10, 10]])

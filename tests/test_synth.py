import hashlib
import json

import numpy as np
import pytest

from tests.conftest import TINY_CITY
from text2pos import config
from text2pos.kitti360.reader import list_drives, read_drive
from text2pos.labels import INSTANCE_CLASSES, LABEL_IDS, SMALL_INSTANCE_CLASSES, STUFF_CLASSES
from text2pos.synth import generate
from text2pos.synth.city import box_labels


def digest(root):
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def test_layout_and_split(tiny_city):
    drives = list_drives(tiny_city)
    splits = json.loads((tiny_city / "splits.json").read_text())
    assert sorted(sum(splits.values(), [])) == drives
    assert [len(splits[k]) for k in ("train", "val", "test")] == [1, 1, 1]
    for drive in drives:
        windows = sorted(
            (tiny_city / "data_3d_semantics" / "train" / drive / "static").glob("*.ply")
        )
        assert len(windows) >= 2
        first, last = windows[0].stem.split("_")
        assert len(first) == len(last) == 10 and int(first) == 0


def test_city_content(tiny_city):
    drive = read_drive(tiny_city, list_drives(tiny_city)[0])
    # a pose about every metre
    steps = np.linalg.norm(np.diff(drive.trajectory[:, :2], axis=0), axis=1)
    assert abs(np.median(steps) - 1.0) < 0.05
    present = set(np.unique(drive.semantic))
    for name in ("road", "sidewalk", "building", "vegetation", "lamp", "terrain"):
        assert LABEL_IDS[name] in present, name
    # instance classes carry distinct ids per object; stuff one id per class
    for name in INSTANCE_CLASSES:
        ids = np.unique(drive.instance[drive.semantic == LABEL_IDS[name]])
        assert (ids // 1000 == LABEL_IDS[name]).all()
    road = np.unique(drive.instance[drive.semantic == LABEL_IDS["road"]])
    assert road.tolist() == [LABEL_IDS["road"] * 1000]
    # denser next to the street
    dist = np.min(
        np.linalg.norm(drive.xyz[::50, None, :2] - drive.trajectory[None, ::5, :2], axis=2), axis=1
    )
    near, far = (
        (dist < 8).sum() / (np.pi * 8**2),
        ((dist > 20) & (dist < 28)).sum() / (np.pi * (28**2 - 20**2)),
    )
    assert near > 2 * far


def test_same_seed_same_bytes(tiny_city, tmp_path):
    again = generate.main(TINY_CITY, tmp_path / "again")
    assert digest(again) == digest(tiny_city)
    other = generate.main(config.replace(TINY_CITY, seed=1), tmp_path / "other")
    assert digest(other) != digest(tiny_city)


def test_city_of_an_older_config_is_kept(tmp_path):
    # a city made before a realism option existed has no key for it: it is that city
    older = config.to_dict(TINY_CITY)
    del older["label_box_margin_m"]
    (tmp_path / "synth_config.json").write_text(json.dumps(older))
    assert generate.main(TINY_CITY, tmp_path) == tmp_path
    assert [p.name for p in tmp_path.iterdir()] == ["synth_config.json"]
    with pytest.raises(config.ConfigError, match="another config"):
        generate.main(config.replace(TINY_CITY, label_box_margin_m=0.3), tmp_path)


def test_rerun_is_skipped_and_conflict_refused(tiny_city):
    before = {p: p.stat().st_mtime_ns for p in tiny_city.rglob("*.ply")}
    generate.main(TINY_CITY, tiny_city)
    assert before == {p: p.stat().st_mtime_ns for p in tiny_city.rglob("*.ply")}
    import pytest

    with pytest.raises(config.ConfigError, match="another config"):
        generate.main(config.replace(TINY_CITY, seed=5), tiny_city)


def _district(**options):
    return generate.district(config.replace(TINY_CITY, **options), 0, 320.0)[0]


GEOMETRY = ("x", "y", "z", "semantic")


def test_lighting_and_materials_change_colours_only():
    plain = _district()
    building = plain["semantic"] == LABEL_IDS["building"]
    for options in ({"lighting_sigma": 0.3}, {"shared_materials": True}):
        lit = _district(**options)
        for name in (*GEOMETRY, "instance", "confidence"):
            assert np.array_equal(lit[name], plain[name]), (options, name)
        changed = (lit["red"] != plain["red"]) | (lit["blue"] != plain["blue"])
        assert changed.mean() > 0.3, options
    shared = _district(shared_materials=True)
    # facades keep their style's colours; roads are one asphalt
    assert np.array_equal(shared["red"][building], plain["red"][building])
    road = plain["semantic"] == LABEL_IDS["road"]
    assert shared["green"][road].astype(float).std() < plain["green"][road].astype(float).std()


def test_houses_split_buildings_only():
    plain, rows = _district(), _district(house_width_m=7.0)
    building = plain["semantic"] == LABEL_IDS["building"]
    for name in GEOMETRY:
        assert np.array_equal(rows[name], plain[name]), name
    for name in ("red", "instance"):
        assert np.array_equal(rows[name][~building], plain[name][~building]), name
    before, after = (len(np.unique(d["instance"][building])) for d in (plain, rows))
    assert after > 1.5 * before
    assert (rows["instance"][building] // 1000 == LABEL_IDS["building"]).all()


def test_bushes_are_added_vegetation():
    plain, bushy = _district(), _district(bushes_per_lot=2.0)
    assert len(bushy) > len(plain)
    for name in (*GEOMETRY, "red", "instance"):
        assert np.array_equal(bushy[name][: len(plain)], plain[name]), name
    assert (bushy["semantic"][len(plain) :] == LABEL_IDS["vegetation"]).all()


def test_parked_cars_leave_holes_low_down():
    plain, parked = _district(), _district(parked_car_share=0.6)
    key = {tuple(r) for r in np.column_stack([parked[n] for n in GEOMETRY]).tolist()}
    rows = np.column_stack([plain[n] for n in GEOMETRY]).tolist()
    gone = np.array([tuple(r) not in key for r in rows])
    assert len(parked) == len(plain) - gone.sum() and 0.005 < gone.mean() < 0.2
    ground = plain["z"][~gone].min()
    assert (plain["z"][gone] - ground < 1.7).all()
    assert set(np.unique(plain["semantic"][gone])) >= {LABEL_IDS["road"], LABEL_IDS["sidewalk"]}


def test_box_labels_against_a_hand_made_scene():
    # a 0.4 x 0.2 m post along x on a ground grid, a tree crown beside it and another pole
    grid = np.stack(np.meshgrid(np.arange(-1.95, 2, 0.1), np.arange(-1.95, 2, 0.1)), -1)
    ground = np.column_stack([grid.reshape(-1, 2), np.zeros(grid.size // 2)])
    post = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.1, 0.1) for z in (0.0, 3.0)])
    leaves = np.array([[0.0, 0.5, 2.0], [0.0, 1.5, 2.0], [0.0, 0.0, 3.2]])
    other = np.array([[0.35, 0.0, 1.0]])
    xyz = np.concatenate([ground, post, leaves, other])
    road, veg, pole = LABEL_IDS["road"], LABEL_IDS["vegetation"], LABEL_IDS["pole"]
    semantic = np.concatenate(
        [np.full(len(ground), road), np.full(8, pole), np.full(3, veg), [pole]]
    ).astype(np.int32)
    instance = np.concatenate(
        [semantic[: len(ground)] * 1000, np.full(8, pole * 1000 + 1), [veg * 1000] * 3, [0]]
    ).astype(np.int32)
    instance[-1] = pole * 1000 + 2
    before = (semantic.copy(), instance.copy())
    new_semantic, new_instance = box_labels(xyz, semantic, instance, 0.3)
    assert np.array_equal(semantic, before[0]) and np.array_equal(instance, before[1])
    # naive: inside |x| <= 0.5, |y| <= 0.4, -0.3 <= z <= 3.3 (the other pole's own box is
    # a point grown by 0.3 m, and it comes later, so it wins where the two overlap)
    inside_first = (np.abs(xyz[:, 0]) <= 0.5 + 1e-9) & (np.abs(xyz[:, 1]) <= 0.4 + 1e-9)
    inside_first &= (xyz[:, 2] >= -0.3) & (xyz[:, 2] <= 3.3)
    inside_second = (np.abs(xyz[:, 0] - 0.35) <= 0.3 + 1e-9) & (np.abs(xyz[:, 1]) <= 0.3 + 1e-9)
    inside_second &= (xyz[:, 2] >= 0.7) & (xyz[:, 2] <= 1.3)
    stuff = np.arange(len(xyz)) < len(ground) + 8 + 3
    stuff[len(ground) : len(ground) + 8] = False
    expect = instance.copy()
    expect[stuff & inside_first] = pole * 1000 + 1
    expect[stuff & inside_second] = pole * 1000 + 2
    assert np.array_equal(new_instance, expect)
    assert np.array_equal(new_semantic, expect // 1000)
    assert (new_instance[len(ground) + 8 : len(ground) + 10] == veg * 1000).all()
    assert new_instance[len(ground) + 10] == pole * 1000 + 1  # leaves over the post's top


def test_label_boxes_relabel_stuff_only():
    plain, boxed = _district(), _district(label_box_margin_m=0.3)
    for name in ("x", "y", "z", "red", "green", "blue", "confidence"):
        assert np.array_equal(boxed[name], plain[name]), name
    changed = boxed["instance"] != plain["instance"]
    assert 0.0005 < changed.mean() < 0.05
    stuff = [LABEL_IDS[name] for name in STUFF_CLASSES]
    assert np.isin(plain["semantic"][changed], stuff).all()
    assert np.isin(boxed["semantic"][changed], [LABEL_IDS[n] for n in SMALL_INSTANCE_CLASSES]).all()
    assert np.array_equal(boxed["semantic"], boxed["instance"] // 1000)
    # every relabelled point lies within the margin of its new object's extent
    for object_id in np.unique(boxed["instance"][changed])[:50]:
        own = plain["instance"] == object_id
        taken = changed & (boxed["instance"] == object_id)
        xy = np.column_stack([plain["x"], plain["y"]])
        # a box corner is at most sqrt(2) x (the farthest own point + the margin) away
        reach = (np.linalg.norm(xy[own] - xy[own].mean(0), axis=1).max() + 0.3) * 2**0.5
        assert (np.linalg.norm(xy[taken] - xy[own].mean(0), axis=1) <= reach + 1e-3).all()
        assert (plain["z"][taken] >= plain["z"][own].min() - 0.3 - 1e-3).all()


def test_realism_options_checked():
    import pytest

    for bad in (
        {"house_width_m": 2.0},
        {"parked_car_share": 1.5},
        {"lighting_sigma": -1},
        {"label_box_margin_m": -0.1},
    ):
        with pytest.raises(config.ConfigError):
            config.replace(TINY_CITY, **bad)


def _naive_hidden(xyz, walls, sensors, height=1.7):
    """Exact reference for vertical walls ``(x0, y0, x1, y1, top)``: a point is seen from a
    sensor when no wall crosses the segment to it with its top above the line of sight."""
    hidden = np.ones(len(xyz), dtype=bool)
    for i, p in enumerate(xyz):
        for s in sensors:
            if np.hypot(*(p[:2] - s)) > 50.0:
                continue
            blocked = False
            for x0, y0, x1, y1, top in walls:
                a, b = np.array([x0, y0]), np.array([x1, y1])
                m = np.column_stack([p[:2] - s, a - b])
                if abs(np.linalg.det(m)) < 1e-12:
                    continue
                t, u = np.linalg.solve(m, a - s)  # s + t (p - s) = a + u (b - a)
                if 0 < t < 1 and 0 <= u <= 1:
                    blocked |= top > height + t * (p[2] - height)
            if not blocked:
                hidden[i] = False
                break
    return hidden


def test_line_of_sight_against_an_exact_reference():
    from text2pos.synth.city import hidden_from_route

    rng = np.random.default_rng(0)
    # a 60 x 6 m building, 10 m high, beside a straight drive, and a 2 m wall further on
    walls = [(-30, 10, 30, 10, 10.0), (-30, 16, 30, 16, 10.0), (-30, 10, -30, 16, 10.0)]
    walls += [(30, 10, 30, 16, 10.0), (35, -8, 50, -8, 2.0)]
    surface = []
    for x0, y0, x1, y1, top in walls:
        t = rng.random((4000, 1))
        xy = np.array([x0, y0]) + t * (np.array([x1, y1]) - np.array([x0, y0]))
        surface.append(np.column_stack([xy, rng.uniform(0, top, 4000)]))
    occluders = np.concatenate(surface)
    route = np.column_stack([np.arange(-20.0, 21.0), np.zeros(41)])
    sensors = route[::4]
    points = np.column_stack(
        [rng.uniform(-45, 60, 3000), rng.uniform(-30, 40, 3000), rng.uniform(0, 25, 3000)]
    )
    # leave out points within 0.7 m of a wall, where the 0.25 m grid decides either way
    near_wall = np.zeros(len(points), dtype=bool)
    for x0, y0, x1, y1, _ in walls:
        a, b = np.array([x0, y0]), np.array([x1, y1])
        u = np.clip((points[:, :2] - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        near_wall |= np.linalg.norm(points[:, :2] - (a + u[:, None] * (b - a)), axis=1) < 0.7
    points = points[~near_wall]
    conf = config.replace(TINY_CITY, line_of_sight=True)
    fast = hidden_from_route(points, occluders, route, conf, sensor_step_m=4.0)
    slow = _naive_hidden(points, walls, sensors)
    assert 0.2 < slow.mean() < 0.8  # both kinds are there
    assert (fast == slow).mean() > 0.98
    # behind the building, low down: hidden; high above it, or in front: seen
    probe = np.array([[0.0, 25.0, 0.5], [0.0, 25.0, 30.0], [0.0, 5.0, 0.5], [0.0, 16.0, 5.0]])
    assert hidden_from_route(probe, occluders, route, conf, sensor_step_m=4.0).tolist() == [
        True,
        False,
        False,
        True,
    ]


def test_line_of_sight_removes_points_only():
    plain, seen = _district(), _district(line_of_sight=True)
    names = (*GEOMETRY, "red", "green", "blue", "semantic", "instance", "confidence")
    key = {tuple(r) for r in np.column_stack([seen[n] for n in GEOMETRY]).tolist()}
    gone = np.array(
        [tuple(r) not in key for r in np.column_stack([plain[n] for n in GEOMETRY]).tolist()]
    )
    assert len(seen) == len(plain) - gone.sum() and 0.01 < gone.mean() < 0.4
    for name in names:
        assert np.array_equal(seen[name], plain[name][~gone]), name
    removed = plain["semantic"][gone]
    assert (removed == LABEL_IDS["building"]).mean() > 0.3  # mostly back walls
    road = plain["semantic"] == LABEL_IDS["road"]
    assert gone[road].mean() < 0.01  # the drive sees its own streets


def test_mature_crowns_change_vegetation_only():
    plain, wide = _district(), _district(street_tree_crown_m=10.0)
    veg = LABEL_IDS["vegetation"]
    for d in (plain, wide):
        assert (d["semantic"] == veg).any()
    # everything but the crowns is the same point for point, in the same order
    for name in (*GEOMETRY, "red", "instance"):
        assert np.array_equal(
            wide[name][wide["semantic"] != veg], plain[name][plain["semantic"] != veg]
        )
    # wider crowns: more leaves, higher up
    count, height = (
        [f(d["z"][d["semantic"] == veg]) for d in (plain, wide)] for f in (len, np.mean)
    )
    assert count[1] > 1.5 * count[0] and height[1] > height[0] + 1.0, (count, height)
    with pytest.raises(config.ConfigError):
        config.replace(TINY_CITY, street_tree_crown_m=2.0)


def test_shadows_against_a_hand_made_scene():
    from text2pos.synth.city import in_shadow

    rng = np.random.default_rng(0)
    # a 10 x 10 m house, 10 m high (walls only, as scanned), the sun in the south at 45 deg
    walls = []
    for a, b in (((0, 0), (10, 0)), ((10, 0), (10, 10)), ((10, 10), (0, 10)), ((0, 10), (0, 0))):
        t = rng.random((2000, 1))
        xy = np.array(a) + t * (np.array(b) - np.array(a))
        walls.append(np.column_stack([xy, rng.uniform(0, 10, 2000)]))
    house = np.concatenate(walls)
    ground = np.column_stack(
        [rng.uniform(-20, 30, 5000), rng.uniform(-20, 40, 5000), np.zeros(5000)]
    )
    ground = ground[
        ~((ground[:, 0] > -1) & (ground[:, 0] < 11) & (ground[:, 1] > -1)) | (ground[:, 1] > 21)
    ]
    sun = (-np.pi / 2, np.pi / 4)  # towards the sun: -y
    shade = in_shadow(ground, house, np.ones(len(house), bool), sun)
    # the shadow: x in [0, 10], y in [10, 20] (10 m high at 45 degrees)
    expect = (ground[:, 0] > 0) & (ground[:, 0] < 10) & (ground[:, 1] > 10) & (ground[:, 1] < 20)
    edge = (np.abs(ground[:, 0] - 0) < 0.6) | (np.abs(ground[:, 0] - 10) < 0.6)
    edge |= np.abs(ground[:, 1] - 20) < 0.6
    assert np.array_equal(shade[~edge], expect[~edge])
    # the house's north wall faces away from the sun; its south wall is lit
    facade = in_shadow(house, house, np.ones(len(house), bool), sun)
    north, south = house[:, 1] > 9.9, house[:, 1] < 0.1
    # (but for its top metre or so: the march starts 1 m away, above the eaves)
    assert facade[north & (house[:, 0] > 1) & (house[:, 0] < 9) & (house[:, 2] < 8.5)].all()
    assert not facade[south].any()


def test_shadows_darken_colours_only():
    plain, shaded = _district(), _district(shadow_brightness=0.5)
    for name in (*GEOMETRY, "instance", "confidence"):
        assert np.array_equal(shaded[name], plain[name]), name
    rgb = np.column_stack([plain[c] for c in ("red", "green", "blue")])
    dark = np.column_stack([shaded[c] for c in ("red", "green", "blue")])
    changed = (rgb != dark).any(1)
    assert 0.1 < changed.mean() < 0.9
    assert np.array_equal(dark[changed], (rgb[changed] * 0.5).astype(np.uint8))

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import TINY_PREPARE
from tests.test_synth import digest
from text2pos import config
from text2pos.dataset import prepare, schema
from text2pos.dataset.cells import in_box
from text2pos.errors import InputError


def test_stats_and_table(tiny_data):
    stats = json.loads((tiny_data / "stats.json").read_text())
    for split in ("train", "val", "test", "all"):
        s = stats[split]
        assert s["cells"] > 0 and s["positions"] > 0
        assert s["positions"] <= s["descriptions"] <= 3 * s["positions"]
        assert 0 < s["distinct_hint_sentences"] <= 6 * s["descriptions"]
        assert s["objects_per_cell"]["min"] >= 6
    assert stats["all"]["cells"] == sum(stats[k]["cells"] for k in ("train", "val", "test"))
    saved = json.loads((tiny_data / "config.json").read_text())
    assert saved["prepare"] == config.to_dict(TINY_PREPARE)
    assert saved["schema_version"] == schema.SCHEMA_VERSION


def test_cells_and_queries_are_consistent(tiny_data):
    scene_name = schema.read_splits(tiny_data)["val"][0]
    scene = schema.Scene(tiny_data, scene_name)
    for c in range(0, scene.num_cells, 7):
        cell = scene.cell(c)
        assert len(cell["cell_id"]) == 10 and len(cell["objects"]) >= 6
        for obj in cell["objects"]:
            assert obj["xyz"].shape[1] == 3 and len(obj["xyz"]) > 0
            assert (obj["xyz"][:, :2] >= 0).all() and (obj["xyz"][:, :2] < 1).all()
            if obj["cluster"] > 0:
                assert len(obj["xyz"]) >= 250
    q = scene.queries
    boxes = scene.cells["box"]
    for p, c in enumerate(q["pose_cell"]):
        assert in_box(q["pose_xy"][p][None], boxes[c])[0]
        # the ground-truth cell is the nearest containing cell centre
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        containing = [i for i in range(len(boxes)) if in_box(q["pose_xy"][p][None], boxes[i])[0]]
        d = np.linalg.norm(centres[containing] - q["pose_xy"][p], axis=1)
        assert np.isclose(np.linalg.norm(centres[c] - q["pose_xy"][p]), d.min())
    size = 30.0
    for d in range(0, scene.num_descriptions, 5):
        query = scene.query(d)
        assert len(query["hints"]) == TINY_PREPARE.num_hints
        assert all(h.startswith("The pose is ") and h.endswith(".") for h in query["hints"])
        pose = query["pose_xy"]
        # hinted objects are within 15 m (2D) of the position
        dist = np.linalg.norm(query["hint_closest"][:, :2] - pose, axis=1)
        assert (dist <= 15.0 + 1e-3).all()
        np.testing.assert_allclose(
            query["hint_offset_closest"] * size, pose - query["hint_closest"][:, :2], atol=1e-3
        )
        cell = scene.cell(query["cell"])
        for h, j in enumerate(query["hint_cell_object"]):
            if j < 0:
                continue
            obj = cell["objects"][j]
            centre = obj["xyz"][:, :2].mean(0) * size + cell["box"][:2]
            np.testing.assert_allclose(
                query["hint_best_offset_center"][h] * size, pose - centre, atol=1e-3
            )
            assert (
                obj["class_name"] == query["hints"][h].rsplit(" ", 1)[-1].rstrip(".")
                or obj["class_name"] in query["hints"][h]
            )


def test_descriptions_are_distinct_per_position(tiny_data):
    scene = schema.Scene(tiny_data, schema.read_splits(tiny_data)["train"][0])
    q = scene.queries
    for p in range(len(q["pose_xy"])):
        rows = np.flatnonzero(q["desc_pose"] == p)
        keys = {tuple(sorted(zip(q["hint_source"][r], q["hint_cluster"][r]))) for r in rows}
        assert len(keys) == len(rows)


def test_rerun_skips_and_same_config_same_files(tiny_city, tiny_data, tmp_path):
    stamp = {p: p.stat().st_mtime_ns for p in (tiny_data / "scenes").rglob("*.npz")}
    prepare.main(TINY_PREPARE, tiny_city, tiny_data)
    assert stamp == {p: p.stat().st_mtime_ns for p in (tiny_data / "scenes").rglob("*.npz")}
    # the same output from 2 worker processes
    again = prepare.main(TINY_PREPARE, tiny_city, tmp_path / "again", workers=2)
    assert digest(again / "scenes") == digest(tiny_data / "scenes")


def test_other_config_needs_overwrite(tiny_city, tiny_data):
    with pytest.raises(InputError, match="another config"):
        prepare.main(config.replace(TINY_PREPARE, seed=3), tiny_city, tiny_data)


def test_dask_cluster_gives_same_output(tiny_city, tiny_data, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        out = prepare.main(
            TINY_PREPARE, tiny_city, tmp_path / "dask", scheduler=cluster.scheduler_address
        )
    assert digest(out / "scenes") == digest(tiny_data / "scenes")


def test_unknown_split_drive(tiny_city, tmp_path):
    conf = config.replace(TINY_PREPARE, splits={"train": ["nope"], "val": [], "test": []})
    with pytest.raises(InputError, match="nope"):
        prepare.main(conf, tiny_city, tmp_path / "x")


def test_config_rejects_unknown_keys():
    with pytest.raises(config.ConfigError, match="unknown key"):
        config.from_dict(config.PrepareConfig, {"cell_sise_m": 30})
    with pytest.raises(config.ConfigError, match="expected int"):
        config.from_dict(config.PrepareConfig, {"num_hints": "six"})
    with pytest.raises(config.ConfigError, match="stride"):
        config.PrepareConfig(cell_stride_m=40.0)


def test_changed_map_is_prepared_again(tiny_city, tmp_path):
    import shutil

    city = tmp_path / "city"
    shutil.copytree(tiny_city, city)
    data = prepare.main(TINY_PREPARE, city, tmp_path / "data")
    scene = schema.read_splits(data)["val"][0]
    cells_file = schema.scene_dir(data, scene) / "cells.npz"
    before = cells_file.stat().st_mtime_ns
    # Drop the last window of that district: its map changed.
    windows = sorted((city / "data_3d_semantics" / "train" / scene / "static").glob("*.ply"))
    windows[-1].unlink()
    prepare.main(TINY_PREPARE, city, data)
    assert cells_file.stat().st_mtime_ns != before


def test_bad_window_fails_cleanly(tiny_city, tmp_path):
    import shutil

    from text2pos.cli import main as cli

    city = tmp_path / "city"
    shutil.copytree(tiny_city, city)
    scene = json.loads((city / "splits.json").read_text())["test"][0]
    window = sorted((city / "data_3d_semantics" / "train" / scene / "static").glob("*.ply"))[0]
    window.write_bytes(window.read_bytes()[:1000])  # truncated
    out = tmp_path / "data"
    assert cli(["prepare", "--kitti360", str(city), "--out", str(out)]) == 2
    assert not (schema.scene_dir(out, scene)).exists()  # nothing of the bad scene
    assert not (out / "stats.json").exists()
    # the finished scenes are complete and are kept for the next run
    for done in json.loads((city / "splits.json").read_text())["train"]:
        assert (schema.scene_dir(out, done) / "scene.json").is_file()


def test_killed_prepare_resumes_to_the_same_files(tiny_city, tiny_data, tmp_path):
    """``prepare`` killed with SIGKILL in the middle of a scene: the next run finishes it,
    and the dataset is byte-identical to an uninterrupted run's."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import TINY_PREPARE

    out = tmp_path / "data"
    scenes = [s for split in ("train", "val", "test") for s in schema.read_splits(tiny_data)[split]]
    code = (
        "import sys; from pathlib import Path; from tests.conftest import TINY_PREPARE; "
        "from text2pos.dataset import prepare; "
        "prepare.main(TINY_PREPARE, Path(sys.argv[1]), Path(sys.argv[2]))"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    process = subprocess.Popen(
        [sys.executable, "-c", code, str(tiny_city), str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    first_done = schema.scene_dir(out, scenes[0]) / "scene.json"
    second = schema.scene_dir(out, scenes[1])
    deadline = time.monotonic() + 300
    # Kill once the first scene is done and the second one is being written, if that is
    # caught, else while the second one is being computed.
    while not first_done.exists() and time.monotonic() < deadline:
        time.sleep(0.002)
    wait_until = time.monotonic() + 5
    while not (second / "objects.npz").exists() and time.monotonic() < wait_until:
        time.sleep(0.001)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert first_done.exists() and not (second / "scene.json").exists()
    assert not (out / "stats.json").exists()
    prepare.main(TINY_PREPARE, tiny_city, out)
    for name in ("config.json", "splits.json", "stats.json"):
        assert (out / name).read_bytes() == (tiny_data / name).read_bytes(), name
    assert digest(out / "scenes") == digest(tiny_data / "scenes")


def test_description_stats_against_a_naive_count(tiny_data):
    from collections import Counter

    from text2pos.dataset.schema import Scene, read_splits
    from text2pos.dataset.stats import description_stats
    from text2pos.labels import CLASS_INDEX, COLOR_NAMES, color_name

    scenes = [Scene(tiny_data, s) for s in read_splits(tiny_data)["val"]]
    stats = description_stats(scenes)
    # naive: every cell's objects as (class, colour name of their points in the cell)
    cells, unique, hints, consistent = [], 0, 0, []
    matched = agrees = 0
    for scene in scenes:
        labelled = []
        for c in range(scene.num_cells):
            objects = scene.cell(c)["objects"]
            labelled.append(
                [
                    (CLASS_INDEX[o["class_name"]], str(color_name(o["rgb"].astype(float).mean(0))))
                    for o in objects
                ]
            )
        cells += labelled
        q = scene.queries
        for d in range(scene.num_descriptions):
            c = int(q["pose_cell"][q["desc_pose"][d]])
            for h in range(q["hint_class"].shape[1]):
                key = (int(q["hint_class"][d, h]), COLOR_NAMES[q["hint_color"][d, h]])
                others = [i for i, o in enumerate(labelled[c]) if o == key]
                others = [i for i in others if i != q["hint_cell_object"][d, h]]
                unique += not others
                hints += 1
                j = int(q["hint_cell_object"][d, h])
                if j >= 0:
                    matched += 1
                    agrees += labelled[c][j][1] == key[1]
    for scene in scenes:
        q = scene.queries
        for d in range(scene.num_descriptions):
            want = Counter(
                (int(k), COLOR_NAMES[c]) for k, c in zip(q["hint_class"][d], q["hint_color"][d])
            )
            consistent.append(
                sum(all(Counter(cell)[key] >= n for key, n in want.items()) for cell in cells)
            )
    assert stats["hints"] == hints > 0
    assert stats["hint_color_agrees"] == pytest.approx(agrees / matched)
    assert stats["hints_unique_class_color"] == pytest.approx(unique / hints)
    assert stats["consistent_cells"]["mean"] == pytest.approx(np.mean(consistent))
    assert stats["consistent_cells"]["cells"] == len(cells)
    assert 0 < stats["hints_unique_class"] <= stats["hints_unique_class_color"] <= 1
    shares = stats["color_share_per_class"]
    assert all(sum(v.values()) == pytest.approx(1.0) for v in shares.values())


def test_fine_geometry_against_a_naive_loop(tiny_data):
    from text2pos.dataset.schema import Scene, read_splits
    from text2pos.dataset.stats import fine_geometry

    splits = read_splits(tiny_data)
    train = [Scene(tiny_data, s) for s in splits["train"]]
    val = [Scene(tiny_data, s) for s in splits["val"]]
    size = TINY_PREPARE.cell_size_m
    got = fine_geometry(train, val, size)
    # naive: per (class, direction) lists of training offsets, then one description at a time
    offsets: dict = {}
    for scene in train:
        q = scene.queries
        for d, h in zip(*np.nonzero(q["hint_cell_object"] >= 0)):
            key = (int(q["hint_class"][d, h]), int(q["hint_direction"][d, h]))
            offsets.setdefault(key, []).append(q["hint_best_offset_center"][d, h] * size)
    errors = {"matched_mean": [], "class_direction_offset": []}
    for scene in val:
        q = scene.queries
        for d in range(scene.num_descriptions):
            hs = [h for h in range(q["hint_class"].shape[1]) if q["hint_cell_object"][d, h] >= 0]
            if not hs:
                errors["matched_mean"].append(np.inf)
                errors["class_direction_offset"].append(np.inf)
                continue
            true = [q["hint_best_offset_center"][d, h] * size for h in hs]
            # the pose is at the origin: centre = -offset, estimate = centre + mean offset
            errors["matched_mean"].append(np.linalg.norm(np.mean([-t for t in true], 0)))
            learned = [
                np.mean(
                    offsets.get(
                        (int(q["hint_class"][d, h]), int(q["hint_direction"][d, h])), [np.zeros(2)]
                    ),
                    0,
                )
                for h in hs
            ]
            errors["class_direction_offset"].append(
                np.linalg.norm(np.mean([m - t for m, t in zip(learned, true)], 0))
            )
    for name, e in errors.items():
        want = [float(np.mean(np.array(e) < t)) for t in (2.0, 5.0, 10.0)]
        assert got[name] == pytest.approx(want), name
    assert 0 < got["matched_mean"][2] <= 1 and got["class_direction_offset"][0] > 0

"""Seeded corruptions of every kind of file text2pos reads, and of HTTP bodies: each gives a
one-line ``InputError`` (or a 4xx), never a traceback, and leaves nothing half-written."""

from __future__ import annotations

import json
import pickle
import shutil

import numpy as np
import pytest
import torch

from tests.conftest import vertices, write_drive
from text2pos import config
from text2pos.cli import main as cli
from text2pos.dataset import schema
from text2pos.errors import InputError
from text2pos.interop import kitti360pose
from text2pos.io import read_json
from text2pos.kitti360.ply import read_ply, write_ply
from text2pos.kitti360.reader import read_poses
from text2pos.models.calibration import FEATURES, Calibration
from text2pos.models.checkpoint import load_model, save_checkpoint
from text2pos.models.coarse import CoarseModel


def corruptions(data: bytes, rng: np.random.Generator, count: int) -> list[bytes]:
    """``count`` damaged copies of ``data``: flipped bytes, cut files, garbage spliced in."""
    out = []
    for i in range(count):
        b = bytearray(data)
        kind = i % 4
        if kind == 0:  # a few flipped bytes anywhere
            for at in rng.integers(0, len(b), rng.integers(1, 8)):
                b[at] ^= int(rng.integers(1, 256))
        elif kind == 1:  # cut short
            b = b[: int(rng.integers(0, len(b)))]
        elif kind == 2:  # bytes flipped in the first 512 (headers)
            for at in rng.integers(0, min(len(b), 512), rng.integers(1, 4)):
                b[at] ^= int(rng.integers(1, 256))
        else:  # random bytes spliced in
            at = int(rng.integers(0, len(b)))
            b[at:at] = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
        out.append(bytes(b))
    return out


def expect_clean(call, *args):
    """``call`` either works or raises a one-line ``InputError``."""
    try:
        return call(*args)
    except InputError as error:
        message = str(error)
        assert message and "\n" not in message, repr(message)
        return None


def no_partial_files(root) -> None:
    leftovers = [p for p in root.rglob("*") if ".tmp" in p.name or p.name.endswith(".partial")]
    assert not leftovers, leftovers


def test_fuzz_ply(tmp_path):
    rng = np.random.default_rng(0)
    v = vertices(rng.normal(size=(64, 3)), 11, 11001, rng.integers(0, 255, (64, 3)))
    write_ply(tmp_path / "good.ply", v)
    good = (tmp_path / "good.ply").read_bytes()
    header_end = good.index(b"end_header") + len(b"end_header\n")
    damaged = corruptions(good, rng, 60)
    nan = v.copy()
    nan["z"][3] = np.nan
    write_ply(tmp_path / "nan.ply", nan)
    damaged.append((tmp_path / "nan.ply").read_bytes())
    damaged.append(good[:header_end].replace(b"uchar red", b"float red") + good[header_end:])
    damaged.append(good.replace(b"element vertex 64", b"element vertex 99999999999"))
    damaged.append(good.replace(b"element vertex 64", b"element vertex -3"))
    for i, data in enumerate(damaged):
        path = tmp_path / f"bad_{i}.ply"
        path.write_bytes(data)
        out = expect_clean(read_ply, path)
        if out is not None:
            assert out.dtype.names[:3] == ("x", "y", "z") and np.isfinite(out["x"]).all()


def test_fuzz_poses(tmp_path):
    rng = np.random.default_rng(1)
    rows = [f"{f} 1 0 0 {f} 0 1 0 0 0 0 1 0" for f in range(20)]
    good = ("\n".join(rows) + "\n").encode()
    damaged = corruptions(good, rng, 40)
    damaged += [
        good.replace(b"1 0 0 5", b"1 0 nan 5"),
        good.replace(b"3 1 0 0 3", b"3 1 0 0"),
        b"",
        b"\xff\xfe\x00garbage",
        good.replace(b"7 1", b"2 1"),  # frames out of order
    ]
    for i, data in enumerate(damaged):
        path = tmp_path / f"poses_{i}.txt"
        path.write_bytes(data)
        expect_clean(read_poses, path)


def test_fuzz_prepare_from_damaged_drive(tmp_path):
    """prepare of a drive with a damaged window or poses file: exit 2, the bad scene absent,
    no temporary file left."""
    rng = np.random.default_rng(2)
    v = vertices(rng.uniform(0, 20, (500, 3)), 11, 11001)
    root = tmp_path / "city"
    write_drive(root, "d", [v])
    window = next((root / "data_3d_semantics").rglob("*.ply"))
    poses = root / "data_poses" / "d" / "poses.txt"
    (root / "splits.json").write_text(json.dumps({"train": ["d"], "val": [], "test": []}))
    originals = {window: window.read_bytes(), poses: poses.read_bytes()}
    for i in range(16):
        target = window if i % 2 else poses
        (damaged,) = corruptions(originals[target], rng, 1)
        target.write_bytes(damaged)
        out = tmp_path / f"data_{i}"
        code = cli(["prepare", "--kitti360", str(root), "--out", str(out)])
        assert code in (0, 2)
        if code == 2:
            assert not (schema.scene_dir(out, "d") / "scene.json").exists()
        if out.exists():
            no_partial_files(out)
        target.write_bytes(originals[target])


def test_fuzz_dataset_files(tiny_data, tmp_path):
    rng = np.random.default_rng(3)
    scene = schema.read_splits(tiny_data)["val"][0]
    for name in ("objects.npz", "cells.npz", "queries.npz"):
        good = (schema.scene_dir(tiny_data, scene) / name).read_bytes()
        for i, data in enumerate(corruptions(good, rng, 20)):
            data_dir = tmp_path / f"{name}_{i}"
            shutil.copytree(tiny_data / "scenes" / scene, schema.scene_dir(data_dir, scene))
            (schema.scene_dir(data_dir, scene) / name).write_bytes(data)
            loaded = expect_clean(schema.Scene, data_dir, scene)
            if loaded is not None:  # a change the checks cannot tell: reading still works
                loaded.cell(0), loaded.query(0)
            shutil.rmtree(data_dir)


def _rewrite_npz(path, **changes) -> None:
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez_compressed(path, **arrays)


@pytest.mark.parametrize(
    "name, changes, message",
    [
        ("objects.npz", {"xyz": np.zeros((4, 2), np.float32)}, "field xyz"),
        ("objects.npz", {"class_index": np.zeros(1, np.int16)}, "one entry per object"),
        ("cells.npz", {"box": np.zeros((3, 4))}, "one row per cell"),
        ("cells.npz", {"object_source": None}, "lacks the field object_source"),
        ("queries.npz", {"pose_xy": np.full((3, 2), np.nan)}, "fit|non-finite"),
        ("queries.npz", {"schema_version": np.int32(7)}, "schema version 7"),
    ],
)
def test_dataset_files_of_wrong_shape(tiny_data, tmp_path, name, changes, message):
    scene = schema.read_splits(tiny_data)["val"][0]
    data_dir = tmp_path / "data"
    shutil.copytree(tiny_data / "scenes" / scene, schema.scene_dir(data_dir, scene))
    path = schema.scene_dir(data_dir, scene) / name
    if any(v is None for v in changes.values()):
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files if changes.get(k, 0) is not None}
        np.savez_compressed(path, **arrays)
    else:
        _rewrite_npz(path, **changes)
    with pytest.raises(InputError, match=message):
        schema.Scene(data_dir, scene)


def test_fuzz_checkpoints(tmp_path):
    rng = np.random.default_rng(4)
    conf = config.replace(config.COARSE_PRESETS["paper"], model={"dim": 8})
    model = CoarseModel(conf.model, 5, 4)
    extra = {"vocabulary": ["<pad>", "<unk>", "a", "b", "c"], "feature_dim": 4}
    good_path = save_checkpoint(
        tmp_path / "good.pt", "coarse", model.state_dict(), config.to_dict(conf), extra
    )
    good = good_path.read_bytes()
    damaged = corruptions(good, rng, 40)
    payload = torch.load(good_path, weights_only=True)
    variants = [
        {**payload, "config": {**payload["config"], "model": {"dim": "wide"}}},
        {**payload, "config": ["not", "a", "mapping"]},
        {**payload, "extra": {"feature_dim": 4}},  # no vocabulary
        {**payload, "state_dict": {k: v.reshape(-1)[:1] for k, v in payload["state_dict"].items()}},
        {**payload, "state_dict": "weights"},
        {**payload, "kind": "fine"},
        {**payload, "format_version": 99},
    ]
    for i, variant in enumerate(variants):
        path = tmp_path / f"variant_{i}.pt"
        torch.save(variant, path)
        damaged.append(path.read_bytes())
    for i, data in enumerate(damaged):
        path = tmp_path / f"bad_{i}.pt"
        path.write_bytes(data)
        expect_clean(load_model, path, "coarse")


def test_fuzz_calibrations(tmp_path):
    """Damaged calibration files (bytes, and JSON values of the wrong kind) give a one-line
    error or, where still well-formed, finite probabilities."""
    rng = np.random.default_rng(5)
    features = rng.normal(size=(300, 3, len(FEATURES)))
    good = Calibration.fit(features, {"5": features[..., 0] > 0, "10": features[..., 1] > 0})
    text = json.dumps(good.to_dict()).encode()
    damaged = corruptions(text, rng, 60)
    values = good.to_dict()
    for change in (
        {"mean": "zero"},
        {"weights": {"5": {"best": [1, 2]}}},
        {"weights": {"5": None}},
        {"bias": []},
        {"weights": {"five": values["weights"]["5"]}, "bias": {"five": values["bias"]["5"]}},
        {"context": 3},
        {"groups": ["all"]},
    ):
        damaged.append(json.dumps({**values, **change}).encode())
    damaged += [b"[]", b"null", b"\xff\xfe"]
    for i, data in enumerate(damaged):
        path = tmp_path / f"bad_{i}.json"
        path.write_bytes(data)
        calibration = expect_clean(lambda p: Calibration.from_dict(read_json(p), str(p)), path)
        if calibration is not None:
            for p in calibration.probabilities(features).values():
                assert np.isfinite(p).all() and ((0 <= p) & (p <= 1)).all()


def test_fuzz_kitti360pose_pickles(tiny_data, tmp_path):
    rng = np.random.default_rng(5)
    exported = kitti360pose.export(tiny_data, tmp_path / "exported")
    scene = schema.read_splits(tiny_data)["val"][0]
    cells_file = exported / "cells" / f"{scene}.pkl"
    good = cells_file.read_bytes()
    damaged = corruptions(good, rng, 30)
    with kitti360pose._pickle_module():
        cells = kitti360pose.restricted_load(cells_file)
        broken_cell = kitti360pose.Cell(id="x", objects=[1, 2])  # no bbox_w, objects not Object3d
        damaged += [
            pickle.dumps([broken_cell], protocol=2),
            pickle.dumps({"cells": cells[:2]}),
            pickle.dumps([cells[0], "text"]),
        ]
    for i, data in enumerate(damaged):
        src = tmp_path / f"src_{i}"
        (src / "cells").mkdir(parents=True)
        (src / "poses").mkdir()
        (src / "cells" / f"{scene}.pkl").write_bytes(data)
        shutil.copy(exported / "poses" / f"{scene}.pkl", src / "poses" / f"{scene}.pkl")
        out = tmp_path / f"out_{i}"
        expect_clean(kitti360pose.import_, src, out)
        if out.exists():
            no_partial_files(out)
        shutil.rmtree(src)


def test_fuzz_http_bodies(tiny_data, tiny_models):
    from fastapi.testclient import TestClient

    from text2pos.localize import Localizer
    from text2pos.service.app import create_app

    coarse, fine = tiny_models
    rng = np.random.default_rng(6)
    good = json.dumps({"text": "The pose is west of a gray pole.", "k": 3}).encode()
    bodies = corruptions(good, rng, 40)
    bodies += [
        b"",
        b"null",
        b"[]",
        b'{"text": 3}',
        b'{"text": "The pose is west of a gray pole.", "k": "ten"}',
        b'{"text": "The pose is west of a gray pole.", "k": 1e9}',
        b'{"text": "The pose is west of a gray pole.", "extra": 1}',
        b'{"text": "\\ud800"}',
        json.dumps({"text": "pole " * 5000}).encode(),
        b"\xff\xfe{",
    ]
    localizer = Localizer.load(tiny_data, coarse, fine, split="val")
    with TestClient(create_app(localizer, tiny_data)) as client:
        for body in bodies:
            response = client.post(
                "/localize", content=body, headers={"content-type": "application/json"}
            )
            assert response.status_code in (200, 400, 413, 422), (body, response.text)
            if response.status_code != 200:
                error = response.json()["error"]
                assert error and "\n" not in error

import hashlib
import json

import numpy as np

from tests.conftest import TINY_CITY
from text2pos import config
from text2pos.kitti360.reader import list_drives, read_drive
from text2pos.labels import INSTANCE_CLASSES, LABEL_IDS
from text2pos.synth import generate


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


def test_rerun_is_skipped_and_conflict_refused(tiny_city):
    before = {p: p.stat().st_mtime_ns for p in tiny_city.rglob("*.ply")}
    generate.main(TINY_CITY, tiny_city)
    assert before == {p: p.stat().st_mtime_ns for p in tiny_city.rglob("*.ply")}
    import pytest

    with pytest.raises(config.ConfigError, match="another config"):
        generate.main(config.replace(TINY_CITY, seed=5), tiny_city)

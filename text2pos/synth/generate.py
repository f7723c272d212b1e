"""``text2pos synth``: write a procedural city in the KITTI-360 layout.

Output, exactly as KITTI-360 lays it out (plus a split file):
```
OUT/data_3d_semantics/train/<drive>/static/<first>_<last>.ply
OUT/data_poses/<drive>/poses.txt
OUT/splits.json      {"train": [drive, ...], "val": [...], "test": [...]}
OUT/synth_config.json
```
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from text2pos import config as config_module
from text2pos.config import SynthConfig
from text2pos.io import atomic_path, write_json
from text2pos.kitti360.ply import KITTI360_VERTEX, write_ply
from text2pos.kitti360.reader import POSES_DIR, SEMANTICS_DIR
from text2pos.labels import LABEL_IDS
from text2pos.synth.city import (
    OCCLUDER_CLASSES,
    REALISM_STREAMS,
    PointSet,
    box_labels,
    build_junctions,
    build_street,
    hidden_by_cars,
    hidden_from_route,
    in_shadow,
    make_styles,
    parked_cars,
    scan,
    sun_direction,
)
from text2pos.synth.streets import drive, poses_from_route, street_network


def drive_name(index: int) -> str:
    return f"synth_drive_{index:04d}_sync"


def district(conf: SynthConfig, index: int, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Generate one district: returns its KITTI-360 vertex array and (F, 3, 4) poses."""
    rng = np.random.default_rng([conf.seed, index])
    styles = make_styles(np.random.default_rng([conf.seed, 1_000_000]), conf.num_styles)
    streets = street_network(rng, 300.0 + 0.45 * length_m, conf)
    route, driven = drive(rng, streets, length_m)
    streams = {
        name: np.random.default_rng([conf.seed, index, 2_000_000 + k])
        for name, k in REALISM_STREAMS.items()
    }
    points = PointSet(rng, conf, streams)
    style_of = rng.integers(0, len(styles), len(streets.edges))
    for e in driven:
        build_street(points, rng, streets.polylines[e], styles[style_of[e]], conf.density_near)
    build_junctions(points, rng, streets, np.unique(streets.edges[driven]), conf.density_near)
    xyz, rgb, semantic, instance = points.arrays()
    occluders = None
    if conf.line_of_sight:  # every solid surface, scanned or not
        occluders = xyz[np.isin(semantic, [LABEL_IDS[name] for name in OCCLUDER_CLASSES])]
    if conf.shadow_brightness > 0:
        above = xyz[:, 2] > 0.3  # everything standing on the ground casts a shadow
        building = semantic[above] == LABEL_IDS["building"]
        shaded = in_shadow(xyz, xyz[above], building, sun_direction(streams["sun"]))
        rgb = np.where(shaded[:, None], rgb * conf.shadow_brightness, rgb).astype(np.uint8)
    keep = scan(xyz, route, rng, conf)
    xyz, rgb, semantic, instance = xyz[keep], rgb[keep], semantic[keep], instance[keep]
    seen = np.ones(len(xyz), dtype=bool)
    if conf.parked_car_share > 0:
        cars = parked_cars(
            [streets.polylines[e] for e in driven],
            [styles[style_of[e]] for e in driven],
            streams["cars"],
            conf.parked_car_share,
        )
        seen = ~hidden_by_cars(xyz, 0.0, cars)
    if occluders is not None:
        seen &= ~hidden_from_route(xyz, occluders, route, conf)
    if conf.label_box_margin_m > 0:  # labelled in the map as it was scanned
        semantic[seen], instance[seen] = box_labels(
            xyz[seen], semantic[seen], instance[seen], conf.label_box_margin_m
        )
    # Districts sit at different places of one world frame, as KITTI-360's drives do.
    origin = np.array([1000.0 + 4000.0 * index, 2000.0, 110.0])
    xyz = xyz + origin
    route3 = np.column_stack([route, np.zeros(len(route))]) + origin
    poses = poses_from_route(route3[:, :2], height_m=origin[2] + 1.7)
    vertices = np.empty(len(xyz), dtype=KITTI360_VERTEX)
    vertices["x"], vertices["y"], vertices["z"] = xyz.T.astype(np.float32)
    vertices["red"], vertices["green"], vertices["blue"] = rgb.T
    vertices["semantic"], vertices["instance"] = semantic, instance
    vertices["visible"] = 1
    vertices["confidence"] = rng.uniform(0.6, 1.0, len(xyz)).astype(np.float32)
    return vertices[seen], poses


def write_drive(root: Path, name: str, vertices: np.ndarray, poses: np.ndarray, conf) -> None:
    """Write the overlapping static windows and poses.txt of one drive."""
    static = root / SEMANTICS_DIR / name / "static"
    static.mkdir(parents=True, exist_ok=True)
    xy = np.column_stack([vertices["x"], vertices["y"]]).astype(np.float64)
    _, frame = cKDTree(poses[:, :2, 3]).query(xy)
    num_frames = len(poses)
    for first in range(0, num_frames, conf.window_frames):
        last = min(first + conf.window_frames - 1, num_frames - 1)
        ovl = conf.window_overlap_frames
        inside = (frame >= first - ovl) & (frame <= last + ovl)
        write_ply(static / f"{first:010d}_{last:010d}.ply", vertices[inside])
    pose_dir = root / POSES_DIR / name
    pose_dir.mkdir(parents=True, exist_ok=True)
    rows = np.column_stack([np.arange(num_frames), poses.reshape(num_frames, 12)])
    with atomic_path(pose_dir / "poses.txt") as tmp:
        np.savetxt(tmp, rows, fmt=["%d"] + ["%.9f"] * 12)


def main(conf: SynthConfig, out: Path, overwrite: bool = False) -> Path:
    """Generate the city described by ``conf`` into ``out``; returns ``out``.

    Idempotent: an existing output with the same config is left as it is.
    """
    out = Path(out)
    conf_file = out / "synth_config.json"
    if conf_file.exists() and not overwrite:
        # A field added since the city was made reads as its default, which is off.
        try:
            saved = config_module.from_dict(SynthConfig, json.loads(conf_file.read_text()))
        except (config_module.ConfigError, json.JSONDecodeError):
            saved = None
        if saved == conf:
            return out
        raise config_module.ConfigError(
            f"{out}: holds a city made with another config; pass --overwrite to replace it"
        )
    # Build in a temporary folder and move into place, so a cut-off run leaves nothing.
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    jobs = (
        [("train", conf.train_length_m)] * conf.num_train
        + [("val", conf.val_length_m)] * conf.num_val
        + [("test", conf.test_length_m)] * conf.num_test
    )
    splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for index, (split, length) in enumerate(tqdm(jobs, desc="synth districts", unit="district")):
        vertices, poses = district(conf, index, length)
        write_drive(tmp, drive_name(index), vertices, poses, conf)
        splits[split].append(drive_name(index))
    write_json(tmp / "splits.json", splits, sort_keys=False)
    config_module.save(conf, tmp / "synth_config.json")
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out

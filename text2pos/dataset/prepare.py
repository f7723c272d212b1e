"""``text2pos prepare``: a KITTI-360 layout in, a KITTI360Pose-style dataset out.

Each scene (drive) is an independent unit of work: objects, stuff clustering per cell, the
cell database, query positions and descriptions. Scenes run in this process, in
``workers`` processes, or on a Dask distributed cluster; the output is the same. A scene
whose ``scene.json`` exists was finished with the same config and is skipped.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from text2pos import config as config_module
from text2pos.config import PrepareConfig
from text2pos.dataset import schema
from text2pos.dataset.cells import build_cells, build_index, cell_boxes, grid_origin
from text2pos.dataset.clustering import tile_order
from text2pos.dataset.descriptions import describe_scene
from text2pos.dataset.objects import Objects, extract_objects
from text2pos.dataset.stats import scene_stats, summarize, table
from text2pos.errors import InputError
from text2pos.io import write_json
from text2pos.kitti360.reader import POSES_DIR, list_drives, read_drive, window_files
from text2pos.kitti360.splits import KITTI360POSE_SPLITS


def scene_short(scene: str) -> str:
    """4 characters naming the scene in cell ids (``{short}_{idx:05d}``, 10 characters)."""
    match = re.search(r"drive_(\d{4})", scene)
    return match.group(1) if match else f"{zlib.crc32(scene.encode()) % 10000:04d}"


def sort_stuff_by_tile(objects: Objects, tile_m: float, origin: np.ndarray) -> None:
    """Reorder each stuff object's points by tile, in place, so boxes are index ranges."""
    for o in np.flatnonzero(objects.is_stuff):
        a, b = objects.offsets[o], objects.offsets[o + 1]
        order = tile_order(objects.xyz[a:b], tile_m, origin)
        objects.xyz[a:b] = objects.xyz[a:b][order]
        objects.rgb[a:b] = objects.rgb[a:b][order]


def input_fingerprint(root: Path, scene: str) -> str:
    """A hash of the scene's input files (windows and poses), to notice a changed map."""
    digest = hashlib.blake2b(digest_size=16)
    files = [*window_files(root, scene), root / POSES_DIR / scene / "poses.txt"]
    for path in files:
        digest.update(path.name.encode())
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 22), b""):
                digest.update(chunk)
    return digest.hexdigest()


def is_done(root: Path, scene: str, out: Path) -> bool:
    """A scene is done when its scene.json exists and was made from the same input files."""
    marker = schema.scene_dir(out, scene) / "scene.json"
    if not marker.is_file():
        return False
    return json.loads(marker.read_text()).get("input_fingerprint") == input_fingerprint(root, scene)


def prepare_scene(root: str, scene: str, conf_dict: dict, out: str, progress: bool = True) -> dict:
    """Prepare one scene into ``out/scenes/<scene>``; returns its statistics."""
    conf = config_module.from_dict(PrepareConfig, conf_dict)
    # A scene not done is made again from nothing: what a killed run left of it goes.
    shutil.rmtree(schema.scene_dir(Path(out), scene), ignore_errors=True)
    drive = read_drive(Path(root), scene)
    objects = extract_objects(drive)
    if len(objects) == 0:
        raise InputError(f"{scene}: no objects of the KITTI360Pose classes")
    # Work in float32-rounded coordinates, as they are stored, so reloading is exact.
    objects.xyz = objects.xyz.astype(np.float32).astype(np.float64)
    trajectory = drive.trajectory[:, :2]
    origin = grid_origin(np.concatenate([objects.xyz[:, :2], trajectory]), conf)
    sort_stuff_by_tile(objects, conf.cell_stride_m, origin)
    index = build_index(objects, conf, origin)
    boxes = cell_boxes(trajectory, origin, conf)
    with tqdm(
        total=len(boxes), desc=f"{scene} cells", unit="cell", disable=not progress, leave=False
    ) as bar:
        cells = build_cells(index, boxes, conf, bar)
    rng = np.random.default_rng([conf.seed, zlib.crc32(scene.encode())])
    with tqdm(desc=f"{scene} queries", unit="pos", disable=not progress, leave=False) as bar:
        queries = describe_scene(index, cells, trajectory, conf, rng, bar)
    short = scene_short(scene)
    cell_ids = [f"{short}_{i:05d}" for i in range(len(cells))]
    z_range = (float(objects.xyz[:, 2].min()), float(objects.xyz[:, 2].max()))
    schema.save_scene(
        Path(out), scene, objects, origin, conf.cell_stride_m, cells, cell_ids, z_range, queries
    )
    stats = scene_stats(objects, cells, queries, drive.xyz[:, :2], trajectory)
    stats["input_fingerprint"] = input_fingerprint(Path(root), scene)
    write_json(schema.scene_dir(Path(out), scene) / "scene.json", stats)
    return stats


def resolve_splits(root: Path, drives: list[str], conf: PrepareConfig) -> dict[str, list[str]]:
    """The split from the config, else ``ROOT/splits.json``, else KITTI360Pose's."""
    if conf.splits:
        splits = conf.splits
    elif (root / "splits.json").is_file():
        splits = json.loads((root / "splits.json").read_text())
    elif set(sum(KITTI360POSE_SPLITS.values(), [])) >= set(drives):
        splits = {k: [d for d in v if d in drives] for k, v in KITTI360POSE_SPLITS.items()}
    else:
        raise InputError(
            f"{root}: no splits.json and the drives are not KITTI-360's; give --splits"
        )
    unknown = sorted(set(sum(splits.values(), [])) - set(drives))
    if unknown:
        raise InputError(f"split names drive(s) not in {root}: {', '.join(unknown)}")
    return {k: list(splits.get(k, [])) for k in ("train", "val", "test")}


def main(
    conf: PrepareConfig,
    kitti360: Path,
    out: Path,
    workers: int = 1,
    scheduler: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Build the dataset of all scenes named by the split; returns ``out``."""
    root, out = Path(kitti360), Path(out)
    drives = list_drives(root)
    splits = resolve_splits(root, drives, conf)
    scenes = [s for split in ("train", "val", "test") for s in splits[split]]
    resolved = {"schema_version": schema.SCHEMA_VERSION, "prepare": config_module.to_dict(conf)}
    config_file = out / "config.json"
    if config_file.exists():
        previous = json.loads(config_file.read_text())
        if (
            previous.get("prepare") != resolved["prepare"]
            or previous.get("schema_version") != resolved["schema_version"]
        ):
            if not overwrite:
                raise InputError(
                    f"{out}: holds a dataset built with another config; pass --overwrite"
                )
            shutil.rmtree(out / "scenes", ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    write_json(config_file, {**resolved, "source": str(root.resolve())})
    todo = [s for s in scenes if not is_done(root, s, out)]
    conf_dict = config_module.to_dict(conf)
    if todo:
        if scheduler:
            _run_dask(scheduler, str(root), todo, conf_dict, str(out))
        elif workers > 1:
            with ProcessPoolExecutor(workers) as pool:
                futures = [
                    pool.submit(prepare_scene, str(root), s, conf_dict, str(out), False)
                    for s in todo
                ]
                for f in tqdm(futures, desc="scenes", unit="scene"):
                    f.result()
        else:
            for s in tqdm(todo, desc="scenes", unit="scene"):
                prepare_scene(str(root), s, conf_dict, str(out))
    write_json(out / "splits.json", splits)
    per_scene = {
        s: json.loads((schema.scene_dir(out, s) / "scene.json").read_text()) for s in scenes
    }
    stats = summarize(per_scene, splits)
    write_json(out / "stats.json", stats)
    print(table(stats))
    return out


def _run_dask(
    address: str, root: str, scenes: list[str], conf_dict: dict[str, Any], out: str
) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InputError(
            "--scheduler needs Dask distributed: pip install 'text2pos[dask]'"
        ) from None

    with Client(address) as client:
        futures = [
            client.submit(prepare_scene, root, s, conf_dict, out, False, pure=False) for s in scenes
        ]
        for f in tqdm(
            as_completed(futures), total=len(futures), desc="scenes (dask)", unit="scene"
        ):
            f.result()

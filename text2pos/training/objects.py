"""The dataset's cell objects as model inputs: sampled points and per-object attributes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from text2pos.dataset.schema import Scene, read_splits
from text2pos.labels import CLASS_INDEX


def normalize_object(xyz_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre an object's points and scale them into the unit sphere; also its log extent.

    Returns points (N, 3) and log_size (3,) = log(extent in metres + 0.05).
    """
    center = xyz_m.mean(0)
    radius = max(float(np.linalg.norm(xyz_m - center, axis=1).max()), 1e-3)
    log_size = np.log(xyz_m.max(0) - xyz_m.min(0) + 0.05)
    return (xyz_m - center) / radius, log_size


def scene_objects(scene: Scene, num_points: int, seed: int) -> dict[str, np.ndarray]:
    """Every object of every cell of ``scene``, in cell order.

    Returns ``cell_offsets`` (C+1,): cell c's objects are rows ``cell_offsets[c]:[c+1]``;
    ``points`` (M, num_points, 6) float32: xyz in the object's unit sphere, rgb in [0, 1];
    ``log_size`` (M, 3); ``center`` (M, 3) the object's mean point in the cell frame
    ([0, 1] in xy); ``rgb`` (M, 3) mean colour in [0, 1]; ``class_index`` (M,);
    ``num_points`` (M,) points the object has in the cell.
    """
    rng = np.random.default_rng([seed, scene.num_cells])
    rows: dict[str, list] = {
        k: [] for k in ("points", "log_size", "center", "rgb", "class_index", "num_points")
    }
    offsets = [0]
    for c in range(scene.num_cells):
        cell = scene.cell(c)
        size = float(cell["box"][2] - cell["box"][0])
        for obj in cell["objects"]:
            xyz, rgb = obj["xyz"], obj["rgb"].astype(np.float32) / 255.0
            n = len(xyz)
            pick = rng.choice(n, num_points, replace=n < num_points)
            unit, log_size = normalize_object(xyz[pick] * size)
            rows["points"].append(np.concatenate([unit, rgb[pick]], axis=1).astype(np.float32))
            rows["log_size"].append(log_size)
            rows["center"].append(xyz.mean(0))
            rows["rgb"].append(rgb.mean(0))
            rows["class_index"].append(CLASS_INDEX[obj["class_name"]])
            rows["num_points"].append(n)
        offsets.append(offsets[-1] + len(cell["objects"]))
    out = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
    out["points"] = out["points"].reshape(-1, num_points, 6)
    out["class_index"] = out["class_index"].astype(np.int64)
    out["num_points"] = out["num_points"].astype(np.int64)
    out["cell_offsets"] = np.asarray(offsets, dtype=np.int64)
    return out


def split_scenes(data: Path, split: str) -> list[str]:
    return read_splits(data)[split]

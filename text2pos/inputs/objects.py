"""The dataset's cell objects as model inputs: sampled points and per-object attributes."""

from __future__ import annotations

import hashlib

import numpy as np

from text2pos.dataset.schema import Scene


def normalize_object(xyz_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre an object's points and scale them into the unit sphere; also its log extent.

    Returns points (N, 3) and log_size (3,) = log(extent in metres + 0.05).
    """
    center = xyz_m.mean(0)
    radius = max(float(np.linalg.norm(xyz_m - center, axis=1).max()), 1e-3)
    log_size = np.log(xyz_m.max(0) - xyz_m.min(0) + 0.05)
    return (xyz_m - center) / radius, log_size


def scene_objects(
    scene: Scene, num_points: int, seed: int, share: bool = True
) -> dict[str, np.ndarray]:
    """Every object of every cell of ``scene``, in cell order, and point samples of them.

    Neighbouring cells overlap, so most objects (every instance a cell holds whole, and
    many stuff clusters) recur in several cells with the very same points. With ``share``
    each distinct object is sampled once, and its sample (and so its PointNet++ features)
    serves all its rows; without, every row has a sample of its own (pretraining takes
    the copies as differently sampled examples, as the paper does).

    Returns ``cell_offsets`` (C+1,): cell c's objects are rows ``cell_offsets[c]:[c+1]``;
    per row (M): ``distinct`` (M,) its distinct object, ``log_size`` (M, 3) log extent in
    metres, ``center`` (M, 3) the object's mean point in the cell frame ([0, 1] in xy),
    ``rgb`` (M, 3) mean colour in [0, 1], ``class_index`` (M,), ``num_points`` (M,) points
    the object has in the cell; per distinct object (U): ``points`` (U, num_points, 6)
    float32, xyz in the object's unit sphere and rgb in [0, 1].
    """
    rng = np.random.default_rng([seed, scene.num_cells])
    cells, objects = scene.cells, scene.objects
    rows: dict[str, list] = {
        k: [] for k in ("distinct", "log_size", "center", "rgb", "class_index", "num_points")
    }
    samples, sample_log_size, seen = [], [], {}
    for c in range(scene.num_cells):
        box = cells["box"][c]
        frame = np.array([box[0], box[1], cells["z_range"][c][0]])
        size = float(box[2] - box[0])
        a, b = cells["object_offsets"][c], cells["object_offsets"][c + 1]
        for j, o in enumerate(cells["object_source"][a:b]):
            idx = int(objects["offsets"][o]) + scene.cell_object_points(c, j)
            if share:
                key = (int(o), hashlib.blake2b(idx.tobytes(), digest_size=16).digest())
            else:
                key = (c, j)
            xyz = objects["xyz"][idx].astype(np.float64)
            rgb = objects["rgb"][idx].astype(np.float32) / 255.0
            if key not in seen:
                seen[key] = len(samples)
                pick = rng.choice(len(idx), num_points, replace=len(idx) < num_points)
                unit, log_size = normalize_object(xyz[pick])
                samples.append(np.concatenate([unit, rgb[pick]], axis=1).astype(np.float32))
                sample_log_size.append(log_size)
            rows["distinct"].append(seen[key])
            rows["log_size"].append(sample_log_size[seen[key]])
            rows["center"].append((xyz.mean(0) - frame) / size)
            rows["rgb"].append(rgb.mean(0))
            rows["class_index"].append(int(objects["class_index"][o]))
            rows["num_points"].append(len(idx))
    out = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
    for name in ("distinct", "class_index", "num_points"):
        out[name] = out[name].astype(np.int64)
    out["points"] = np.asarray(samples, np.float32).reshape(-1, num_points, 6)
    out["cell_offsets"] = np.asarray(cells["object_offsets"], dtype=np.int64)
    return out

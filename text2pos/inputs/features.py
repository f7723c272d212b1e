"""The cache that makes coarse and fine training cost seconds per epoch: cell objects with
their frozen PointNet++ features, one set per rotation about z (the instance-rotation
augmentation), cached per scene next to the PointNet++ checkpoint. The cache records what
it was made from and is rebuilt when that changes.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from text2pos.dataset import schema
from text2pos.dataset.schema import Scene
from text2pos.inputs.objects import scene_objects
from text2pos.io import save_npz
from text2pos.models.checkpoint import load_model
from text2pos.models.ops import rotate_z


def file_digest(path: Path) -> str:
    """The file's content digest. Loading a Localizer asks for a checkpoint's several
    times (its cell index, its calibration): a file unchanged since the last call (same
    inode, size and modification time; the writers of text2pos.io replace a file by
    renaming a new one onto it, which gives it a new inode) is not read again."""
    status = Path(path).stat()
    return _content_digest(
        str(Path(path).resolve()), status.st_ino, status.st_size, status.st_mtime_ns
    )


@functools.lru_cache(maxsize=256)
def _content_digest(path: str, inode: int, size: int, mtime_ns: int) -> str:
    digest = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


# Part of what a cache records it was made from: a cache of another layout is rebuilt.
_CACHE_LAYOUT = "distinct-objects-1"
GROUPING_BATCH = 512


@torch.no_grad()
def scene_features(
    data: Path, scene: str, pointnet: Path, device: str = "cpu", rotations: int | None = None
) -> dict[str, np.ndarray]:
    """Cell objects of ``scene`` (the per-row fields of ``objects.scene_objects``) and
    ``features`` (R, M, D) float16: the backbone's features of each object under R
    rotations about z (rotation 0 is the object as it is). R is the checkpoint's
    ``rotations`` for training; inference asks for ``rotations=1``, and a cache with
    more rotations serves it. The backbone runs once per distinct object (and rotation),
    and the cache stores the features of the distinct objects."""
    pointnet = Path(pointnet)
    folder = pointnet.parent / "features"
    folder.mkdir(exist_ok=True)
    path = folder / f"{scene}.npz"
    source = ":".join(
        [
            _CACHE_LAYOUT,
            file_digest(pointnet),
            file_digest(schema.scene_dir(data, scene) / "cells.npz"),
        ]
    )
    model, conf, _ = load_model(pointnet, "pointnet", device)
    rotations = conf.rotations if rotations is None else rotations
    cached = None
    if path.is_file():
        with np.load(path, allow_pickle=False) as f:
            if str(f["source"]) == source and f["distinct_features"].shape[0] >= rotations:
                cached = {k: f[k] for k in f.files if k != "source"}
    if cached is None:
        cached = scene_objects(Scene(data, scene), conf.model.num_points, seed=0)
        points = torch.from_numpy(cached.pop("points"))
        features = np.zeros((rotations, len(points), conf.model.feature_dim), np.float16)
        # The sampling and grouping run once per object for all rotations (they do not
        # change under one) in large batches, where their per-step cost is spread; the
        # MLPs run in small batches, whose activations stay in the CPU's caches.
        mlp_batch = 64 if device == "cpu" else GROUPING_BATCH
        for i in tqdm(
            range(0, len(points), GROUPING_BATCH),
            desc=f"{scene} features ({rotations} rotations)",
            unit="batch",
            leave=False,
        ):
            chunk = points[i : i + GROUPING_BATCH].to(device)
            groupings = model.backbone.groupings(chunk[..., :3])
            for r in range(rotations):
                angle = torch.full((len(chunk),), 2 * np.pi * r / conf.rotations, device=device)
                rotated = rotate_z(chunk, angle)
                for j in range(0, len(chunk), mlp_batch):
                    part = [(c[j : j + mlp_batch], g[j : j + mlp_batch]) for c, g in groupings]
                    out = model.backbone(rotated[j : j + mlp_batch], part)
                    features[r, i + j : i + j + len(out)] = out.cpu().numpy()
        cached["distinct_features"] = features
        save_npz(path, compressed=False, source=np.asarray(source), **cached)
    distinct = cached.pop("distinct")
    cached["features"] = cached.pop("distinct_features")[:rotations, distinct]
    return cached

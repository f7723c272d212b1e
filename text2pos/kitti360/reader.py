"""Reading the official KITTI-360 layout.

```
ROOT/data_3d_semantics/train/<drive>/static/<first>_<last>.ply   # overlapping windows
ROOT/data_poses/<drive>/poses.txt                                # frame + 3x4 vehicle-to-world
```
Windows overlap, so the same point (and the same instance) appears in several files; the
reader merges them into one point set per drive without duplicates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from text2pos.errors import InputError
from text2pos.kitti360.ply import read_ply
from text2pos.labels import LABEL_NAMES

SEMANTICS_DIR = Path("data_3d_semantics") / "train"
POSES_DIR = Path("data_poses")


@dataclass
class Drive:
    """One drive (a district), its map points merged over all windows and its trajectory.

    ``xyz``: (P, 3) float64 world metres; ``rgb``: (P, 3) uint8; ``semantic``, ``instance``:
    (P,) int32 KITTI-360 label and global instance id; ``frames``: (F,) int64;
    ``poses``: (F, 3, 4) float64 vehicle-to-world. Points of labels outside KITTI360Pose's
    21 classes (cars, persons, ...) are dropped.
    """

    name: str
    xyz: np.ndarray
    rgb: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    frames: np.ndarray
    poses: np.ndarray

    @property
    def trajectory(self) -> np.ndarray:
        """(F, 3) vehicle positions in world metres."""
        return self.poses[:, :, 3]


def list_drives(root: Path) -> list[str]:
    """Drive folder names under ``ROOT/data_3d_semantics/train``, sorted."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: KITTI-360 folder does not exist")
    semantics = root / SEMANTICS_DIR
    if not semantics.is_dir():
        raise InputError(f"{root}: missing folder {SEMANTICS_DIR} (not a KITTI-360 layout)")
    drives = sorted(d.name for d in semantics.iterdir() if d.is_dir())
    if not drives:
        raise InputError(f"{semantics}: holds no drive folders")
    return drives


def read_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``poses.txt``: returns frames (F,) int64 and poses (F, 3, 4) float64."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: poses file does not exist")
    try:
        text = path.read_bytes().decode("ascii")
    except UnicodeDecodeError as error:
        raise InputError(f"{path}: not a text file of numbers (byte {error.start})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words:
            continue
        if len(words) != 13:
            raise InputError(
                f"{path}:{number}: expected 13 columns (frame + 3x4 matrix), got {len(words)}"
            )
        try:
            rows.append([float(w) for w in words])
        except ValueError:
            raise InputError(f"{path}:{number}: non-numeric value in {line.strip()!r}") from None
    if not rows:
        raise InputError(f"{path}: poses file is empty")
    table = np.asarray(rows)
    if not np.isfinite(table).all():
        raise InputError(f"{path}: poses contain non-finite values")
    frames = table[:, 0].astype(np.int64)
    if np.any(np.diff(frames) <= 0):
        raise InputError(f"{path}: frame indices are not strictly increasing")
    return frames, table[:, 1:].reshape(-1, 3, 4)


def window_files(root: Path, drive: str) -> list[Path]:
    static = Path(root) / SEMANTICS_DIR / drive / "static"
    if not static.is_dir():
        raise InputError(f"{static}: missing static windows folder of drive {drive}")
    files = sorted(static.glob("*.ply"))
    if not files:
        raise InputError(f"{static}: holds no .ply windows")
    return files


def merge_windows(windows: list[np.ndarray]) -> np.ndarray:
    """Concatenate windows and drop the points that several windows hold.

    A point is a duplicate when x, y, z, semantic and instance are all bit-identical; the
    first occurrence (in window order) is kept and the original order is preserved.
    """
    points = np.concatenate(windows)
    if len(windows) == 1 or len(points) == 0:
        return points
    keys = [points[name].view(np.int32) for name in ("semantic", "instance", "z", "y", "x")]
    order = np.lexsort(keys)
    same = np.ones(len(points) - 1, dtype=bool)
    for key in keys:
        sorted_key = key[order]
        same &= sorted_key[1:] == sorted_key[:-1]
    # Within a run of identical points the lexsort is stable, so the first is the earliest.
    duplicate = np.zeros(len(points), dtype=bool)
    duplicate[order[1:][same]] = True
    return points[~duplicate]


def read_drive(root: Path, drive: str) -> Drive:
    """Read one drive: all its windows merged, and its poses."""
    root = Path(root)
    poses_file = root / POSES_DIR / drive / "poses.txt"
    if not poses_file.is_file():
        raise InputError(f"{poses_file}: drive {drive} has no poses")
    frames, poses = read_poses(poses_file)
    points = merge_windows([read_ply(f) for f in window_files(root, drive)])
    keep = np.isin(points["semantic"], np.fromiter(LABEL_NAMES, dtype=np.int32))
    points = points[keep]
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    rgb = np.stack([points["red"], points["green"], points["blue"]], axis=1)
    return Drive(
        name=drive,
        xyz=xyz,
        rgb=rgb.astype(np.uint8),
        semantic=points["semantic"].astype(np.int32),
        instance=points["instance"].astype(np.int32),
        frames=frames,
        poses=poses,
    )

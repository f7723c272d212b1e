"""The KITTI360Pose split of the real KITTI-360 drives (Text2Pos Sec. 3)."""

from __future__ import annotations

KITTI360POSE_SPLITS: dict[str, list[str]] = {
    "train": [f"2013_05_28_drive_{d}_sync" for d in ("0000", "0002", "0004", "0006", "0007")],
    "val": ["2013_05_28_drive_0010_sync"],
    "test": [f"2013_05_28_drive_{d}_sync" for d in ("0003", "0005", "0009")],
}

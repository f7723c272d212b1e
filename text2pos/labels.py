"""The KITTI-360 labels used by KITTI360Pose, and the colour names of hints.

Ids are KITTI-360's official label ids (``kitti360scripts.helpers.labels``); only the
ones KITTI360Pose uses are listed, so that text2pos need not depend on that package.
"""

from __future__ import annotations

import re

import numpy as np

# KITTI-360 label id -> KITTI360Pose class name.
LABEL_NAMES: dict[int, str] = {
    7: "road",
    8: "sidewalk",
    9: "parking",
    11: "building",
    12: "wall",
    13: "fence",
    14: "guard rail",
    15: "bridge",
    16: "tunnel",
    17: "pole",
    19: "traffic light",
    20: "traffic sign",
    21: "vegetation",
    22: "terrain",
    34: "garage",
    36: "stop",
    37: "smallpole",
    38: "lamp",
    39: "trash bin",
    40: "vending machine",
    41: "box",
}
LABEL_IDS: dict[str, int] = {name: label for label, name in LABEL_NAMES.items()}

INSTANCE_CLASSES: tuple[str, ...] = (
    "building",
    "pole",
    "traffic light",
    "traffic sign",
    "garage",
    "stop",
    "smallpole",
    "lamp",
    "trash bin",
    "vending machine",
    "box",
)
STUFF_CLASSES: tuple[str, ...] = (
    "sidewalk",
    "road",
    "parking",
    "wall",
    "fence",
    "guard rail",
    "bridge",
    "tunnel",
    "vegetation",
    "terrain",
)
# One colour per class, close to the usual KITTI-360 palette.
CLASS_COLORS: dict[str, str] = {
    "building": "#b45a3c",
    "pole": "#999999",
    "traffic light": "#faaa1e",
    "traffic sign": "#dcdc00",
    "garage": "#64503c",
    "stop": "#9664c8",
    "smallpole": "#7a7a7a",
    "lamp": "#ffd700",
    "trash bin": "#6e3c8c",
    "vending machine": "#ff3c6e",
    "box": "#00c8c8",
    "sidewalk": "#f423e8",
    "road": "#804080",
    "parking": "#faaaa0",
    "wall": "#66669c",
    "fence": "#be9999",
    "guard rail": "#b4a5b4",
    "bridge": "#966464",
    "tunnel": "#965a00",
    "vegetation": "#6b8e23",
    "terrain": "#98fb98",
}

# Index 0 is padding, as in KITTI360Pose; class indices are stable across versions.
CLASS_NAMES: tuple[str, ...] = ("pad", *INSTANCE_CLASSES, *STUFF_CLASSES)
CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}

# The order in which the published code's cells hold their objects (its class table): the
# instance classes, then road before sidewalk, vegetation and terrain last; within a class,
# by instance id.
PUBLISHED_CLASS_ORDER: tuple[str, ...] = (
    *INSTANCE_CLASSES,
    "road",
    "sidewalk",
    *(name for name in STUFF_CLASSES if name not in ("road", "sidewalk")),
)

# Voxel size (m) for downsampling; classes not listed are kept at full resolution.
VOXEL_SIZE_M: dict[str, float] = {
    **dict.fromkeys(
        ("building", "road", "sidewalk", "parking", "bridge", "tunnel", "vegetation", "terrain"),
        0.25,
    ),
    **dict.fromkeys(("garage", "wall", "fence", "guard rail"), 0.125),
}

# The small instance classes: kept from 25 points, and boxed by KITTI-360's annotators.
SMALL_INSTANCE_CLASSES: tuple[str, ...] = tuple(
    name for name in INSTANCE_CLASSES if name not in ("building", "garage")
)

# Minimum points for an object (after downsampling) to be kept.
MIN_POINTS: dict[str, int] = {
    **dict.fromkeys(SMALL_INSTANCE_CLASSES, 25),
    **dict.fromkeys(
        ("building", "garage", "wall", "fence", "guard rail", "vegetation", "terrain"), 250
    ),
    **dict.fromkeys(("road", "sidewalk", "parking", "bridge", "tunnel"), 1000),
}

# Colour centres fitted on KITTI-360 object mean colours (RGB 0-255). KITTI360Pose names two
# of them "gray"; the darker of the two is "dark-gray" here so that every name is distinct.
COLOR_NAMES: tuple[str, ...] = (
    "dark-green",
    "gray",
    "gray-green",
    "bright-gray",
    "dark-gray",
    "black",
    "green",
    "beige",
)
COLOR_CENTERS_RGB: np.ndarray = np.array(
    [
        [47.3, 49.8, 42.4],
        [136.3, 137.0, 126.0],
        [87.5, 91.7, 80.1],
        [213.9, 216.3, 207.2],
        [110.4, 112.9, 103.7],
        [27.5, 28.4, 25.2],
        [66.7, 70.2, 60.2],
        [171.0, 170.1, 155.0],
    ]
)
# What the published KITTI360Pose files call each colour (for export only).
KITTI360POSE_COLOR_NAMES: tuple[str, ...] = (
    "dark-green",
    "gray",
    "gray-green",
    "bright-gray",
    "gray",
    "black",
    "green",
    "beige",
)


def color_name(rgb: np.ndarray) -> np.ndarray:
    """Names of the nearest colour centres (L2 in RGB 0-255).

    Args:
        rgb: ``(..., 3)`` mean colours in 0-255.
    Returns:
        array of colour names with shape ``rgb.shape[:-1]``.
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    d = ((rgb[..., None, :] - COLOR_CENTERS_RGB) ** 2).sum(-1)
    return np.asarray(COLOR_NAMES)[d.argmin(-1)]


# Longest names first, so that "traffic light" is found before a shorter name inside it.
_NAMED_CLASS = re.compile(
    r"\b(" + "|".join(re.escape(n) for n in sorted(CLASS_NAMES[1:], key=len, reverse=True)) + r")\b"
)


def named_class(sentence: str) -> int:
    """Index of the (last) object class a hint names, 0 when it names none:
    ``"The pose is west of a dark-green vegetation."`` -> ``CLASS_INDEX["vegetation"]``."""
    found = _NAMED_CLASS.findall(sentence.lower())
    return CLASS_INDEX[found[-1]] if found else 0

"""Dataset statistics in the layout of the paper's dataset-statistics table."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from text2pos.labels import CLASS_NAMES


def scene_stats(
    objects, cells, queries, map_xy: np.ndarray, trajectory_xy: np.ndarray | None
) -> dict[str, Any]:
    """Per-scene figures, saved in ``scene.json`` and summed per split by ``summarize``.

    ``map_xy``: the map's points (the area is their bounding box, as in the paper's table);
    ``trajectory_xy``: the drive's positions, when known.
    """
    extent = map_xy.max(0) - map_xy.min(0) if len(map_xy) else np.zeros(2)
    if trajectory_xy is not None and len(trajectory_xy) > 1:
        trajectory_km = float(np.linalg.norm(np.diff(trajectory_xy, axis=0), axis=1).sum() / 1e3)
    else:
        trajectory_km = 0.0
    # Union of the cell squares, on the stride grid (each cell covers whole stride tiles).
    tiles = set()
    if len(cells):
        stride = float(
            np.min(
                np.diff(np.unique(cells.boxes[:, 0])), initial=cells.boxes[0, 2] - cells.boxes[0, 0]
            )
        )
        size = cells.boxes[0, 2] - cells.boxes[0, 0]
        n = int(round(size / stride))
        for x0, y0 in np.rint(cells.boxes[:, :2] / stride).astype(np.int64):
            tiles.update((x0 + i, y0 + j) for i in range(n) for j in range(n))
        cell_area = len(tiles) * stride**2
    else:
        cell_area = 0.0
    sentences = sorted({t for row in queries.texts() for t in row})
    matched = queries.hint_cell_object >= 0
    return {
        "num_points": int(len(map_xy)),
        "num_objects": int(len(objects)),
        "num_cells": int(len(cells)),
        "num_positions": int(len(queries.pose_xy)),
        "num_descriptions": int(len(queries.desc_pose)),
        "area_km2": float(extent[0] * extent[1] / 1e6),
        "cell_area_km2": float(cell_area / 1e6),
        "trajectory_km": trajectory_km,
        "objects_per_cell": np.diff(cells.object_offsets).tolist(),
        "hint_sentences": sentences,
        "hinted_classes": dict(Counter(CLASS_NAMES[c] for c in queries.hint_class.ravel())),
        "hints_matched": int(matched.sum()),
        "hints": int(matched.size),
    }


def summarize(per_scene: dict[str, dict], splits: dict[str, list[str]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    groups = {**splits, "all": [s for v in splits.values() for s in v]}
    for split, scenes in groups.items():
        rows = [per_scene[s] for s in scenes]
        per_cell = np.array([n for r in rows for n in r["objects_per_cell"]], dtype=float)
        classes: Counter = Counter()
        for r in rows:
            classes.update(r["hinted_classes"])
        hints = sum(r["hints"] for r in rows)
        out[split] = {
            "scenes": len(rows),
            "area_km2": sum(r["area_km2"] for r in rows),
            "cell_area_km2": sum(r["cell_area_km2"] for r in rows),
            "trajectory_km": sum(r["trajectory_km"] for r in rows),
            "cells": sum(r["num_cells"] for r in rows),
            "positions": sum(r["num_positions"] for r in rows),
            "descriptions": sum(r["num_descriptions"] for r in rows),
            "distinct_hint_sentences": len({t for r in rows for t in r["hint_sentences"]}),
            "objects_per_cell": {
                "mean": float(per_cell.mean()) if len(per_cell) else 0.0,
                "median": float(np.median(per_cell)) if len(per_cell) else 0.0,
                "min": int(per_cell.min()) if len(per_cell) else 0,
                "max": int(per_cell.max()) if len(per_cell) else 0,
            },
            "hinted_class_frequency": {k: v / max(hints, 1) for k, v in classes.most_common()},
            "hints_matched_share": sum(r["hints_matched"] for r in rows) / max(hints, 1),
        }
    return out


def table(stats: dict[str, Any]) -> str:
    """The paper's dataset-statistics table (plus cells), as Markdown."""
    lines = [
        "| Split | # Scenes | Area [km²] | # Cells | # Positions | # Descriptions "
        "| # Distinct hints |",
        "|---|---|---|---|---|---|---|",
    ]
    for split in ("train", "val", "test", "all"):
        s = stats[split]
        lines.append(
            f"| {split} | {s['scenes']} | {s['area_km2']:.2f} | {s['cells']} | {s['positions']} "
            f"| {s['descriptions']} | {s['distinct_hint_sentences']} |"
        )
    a = stats["all"]
    per_cell = a["objects_per_cell"]
    lines.append("")
    lines.append(
        f"objects per cell: mean {per_cell['mean']:.1f}, median {per_cell['median']:.0f}, "
        f"min {per_cell['min']}, max {per_cell['max']}; hints matched in their cell: "
        f"{a['hints_matched_share']:.1%}"
    )
    freq = ", ".join(f"{k} {v:.1%}" for k, v in list(a["hinted_class_frequency"].items())[:12])
    lines.append(f"hinted classes: {freq}")
    return "\n".join(lines)

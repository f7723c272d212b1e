"""Dataset statistics in the layout of the paper's dataset-statistics table."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from text2pos.dataset.descriptions import DIRECTIONS
from text2pos.labels import CLASS_NAMES, COLOR_NAMES, color_name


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


def cell_object_labels(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every cell object's class index and colour name index (of its mean colour inside
    the cell), in cell order, and the cells' offsets into them: ``classes`` (M,),
    ``colors`` (M,) into ``COLOR_NAMES``, ``offsets`` (C+1,). ``scene``: a ``schema.Scene``."""
    offsets = np.asarray(scene.cells["object_offsets"], dtype=np.int64)
    sources = scene.cells["object_source"]
    classes = np.asarray(scene.objects["class_index"], dtype=np.int64)[sources]
    mean_rgb = np.zeros((len(sources), 3))
    for c in range(scene.num_cells):
        for j in range(offsets[c + 1] - offsets[c]):
            o = int(sources[offsets[c] + j])
            a = int(scene.objects["offsets"][o])
            idx = a + scene.cell_object_points(c, j)
            mean_rgb[offsets[c] + j] = scene.objects["rgb"][idx].astype(np.float64).mean(0)
    colors = np.array([COLOR_NAMES.index(str(n)) for n in color_name(mean_rgb)], dtype=np.int64)
    return classes, colors.reshape(len(sources)), offsets


def description_stats(scenes: list) -> dict[str, Any]:
    """Model-free hardness of a split's descriptions (no model, only the labels and
    colours), for setting a city beside KITTI360Pose:

    - ``hints_unique_class_color`` / ``hints_unique_class``: share of hints whose object
      is the only one of its class and colour name (of its class) in the position's cell;
    - ``alike_per_hint``: mean number of other objects of the hint's class and colour in
      the cell;
    - ``consistent_cells``: per description, how many cells of the split hold all its
      (class, colour) pairs, as many times as it names them (directions left aside): the
      cells a retrieval by classes and colours alone cannot tell apart (median, mean, and
      the share of descriptions with only one such cell);
    - ``color_share_per_class``: per hinted class, the share of each colour name;
    - ``hint_chroma``: median and mean of max - min of the hinted objects' mean RGB (0-255);
      every KITTI360Pose colour centre has 3 to 16;
    - ``hint_color_agrees``: share of matched hints whose colour name (of the object around
      the position) is that of its object in the ground-truth cell (cut to that cell).
    """
    bins = len(CLASS_NAMES) * len(COLOR_NAMES)
    cell_counts, desc_counts = [], []
    unique_cc = unique_c = alike = hints = matched = color_agrees = 0
    pairs: Counter = Counter()
    chroma = []
    for scene in scenes:
        classes, colors, offsets = cell_object_labels(scene)
        keys = classes * len(COLOR_NAMES) + colors
        counts = np.zeros((scene.num_cells, bins), dtype=np.int16)
        for c in range(scene.num_cells):
            np.add.at(counts[c], keys[offsets[c] : offsets[c + 1]], 1)
        q = scene.queries
        cell_of = q["pose_cell"][q["desc_pose"]]
        hint_keys = q["hint_class"].astype(np.int64) * len(COLOR_NAMES) + q["hint_color"]
        for d in range(len(cell_of)):
            c = int(cell_of[d])
            a, b = offsets[c], offsets[c + 1]
            for h in range(hint_keys.shape[1]):
                same_cc = keys[a:b] == hint_keys[d, h]
                same_c = classes[a:b] == q["hint_class"][d, h]
                j = int(q["hint_cell_object"][d, h])
                if j >= 0:
                    same_cc[j] = same_c[j] = False
                    matched += 1
                    color_agrees += int(colors[a + j] == q["hint_color"][d, h])
                unique_cc += not same_cc.any()
                unique_c += not same_c.any()
                alike += int(same_cc.sum())
                hints += 1
        want = np.zeros((len(cell_of), bins), dtype=np.int16)
        for h in range(hint_keys.shape[1]):
            np.add.at(want, (np.arange(len(cell_of)), hint_keys[:, h]), 1)
        cell_counts.append(counts)
        desc_counts.append(want)
        pairs.update(zip(q["hint_class"].ravel().tolist(), q["hint_color"].ravel().tolist()))
        rgb = q["hint_rgb"].reshape(-1, 3)
        chroma.append(rgb.max(1) - rgb.min(1))
    all_cells = np.concatenate(cell_counts) if cell_counts else np.zeros((0, bins), np.int16)
    consistent = []
    for want in desc_counts:
        for chunk in np.array_split(want, max(1, len(want) // 256)):
            if len(chunk):
                ok = (all_cells[None] >= chunk[:, None]).all(-1)
                consistent.append(ok.sum(1))
    consistent_n = np.concatenate(consistent) if consistent else np.zeros(0)
    per_class: dict[str, dict[str, float]] = {}
    for k in sorted({k for k, _ in pairs}):
        total = sum(n for (kk, _), n in pairs.items() if kk == k)
        per_class[CLASS_NAMES[k]] = {
            COLOR_NAMES[col]: n / total
            for (kk, col), n in sorted(pairs.items(), key=lambda kv: -kv[1])
            if kk == k
        }
    chroma_all = np.concatenate(chroma) if chroma else np.zeros(0)
    return {
        "hints": hints,
        "hints_unique_class_color": unique_cc / max(hints, 1),
        "hints_unique_class": unique_c / max(hints, 1),
        "alike_per_hint": alike / max(hints, 1),
        "hint_color_agrees": color_agrees / max(matched, 1),
        "consistent_cells": {
            "median": float(np.median(consistent_n)) if len(consistent_n) else 0.0,
            "mean": float(consistent_n.mean()) if len(consistent_n) else 0.0,
            "only_one_share": float((consistent_n <= 1).mean()) if len(consistent_n) else 0.0,
            "cells": int(len(all_cells)),
        },
        "color_share_per_class": per_class,
        "hint_chroma": {
            "median": float(np.median(chroma_all)) if len(chroma_all) else 0.0,
            "mean": float(chroma_all.mean()) if len(chroma_all) else 0.0,
        },
    }


def fine_geometry(train_scenes: list, eval_scenes: list, cell_size_m: float) -> dict[str, Any]:
    """How far the true matches alone place a position in its ground-truth cell (no model):
    recall within 2/5/10 m of

    - ``matched_mean``: the mean of the centres of the description's matched objects;
    - ``class_direction_offset``: each matched object's centre plus the mean offset
      (position minus centre) of hints of its class and direction word over the training
      split, averaged over the description's matched hints.

    The second is what a translation regressor that reads only the class and the direction
    could reach with the true matches: a floor for the paper's matching oracle. Descriptions
    with no matched hint count as misses. ``*_scenes``: ``schema.Scene`` lists.
    """
    bins = len(CLASS_NAMES) * len(DIRECTIONS)

    def hints(scenes):
        keys, offsets, matched = [], [], []
        for scene in scenes:
            q = scene.queries
            keys.append(q["hint_class"].astype(np.int64) * len(DIRECTIONS) + q["hint_direction"])
            offsets.append(q["hint_best_offset_center"] * cell_size_m)
            matched.append(q["hint_cell_object"] >= 0)
        return np.concatenate(keys), np.concatenate(offsets), np.concatenate(matched)

    keys, offsets, matched = hints(train_scenes)
    total, count = np.zeros((bins, 2)), np.zeros(bins)
    np.add.at(total, keys[matched], offsets[matched])
    np.add.at(count, keys[matched], 1)
    mean_offset = total / np.maximum(count, 1)[:, None]
    keys, offsets, matched = hints(eval_scenes)
    weight = matched.astype(np.float64)[..., None]
    n = np.maximum(weight.sum(1), 1)
    # an estimate's error is the mean over matched hints of (estimate - position)
    errors = {
        "matched_mean": np.linalg.norm((-offsets * weight).sum(1) / n, axis=1),
        "class_direction_offset": np.linalg.norm(
            ((mean_offset[keys] - offsets) * weight).sum(1) / n, axis=1
        ),
    }
    none = ~matched.any(1)
    return {
        name: [float(((e < t) & ~none).mean()) if len(e) else 0.0 for t in (2.0, 5.0, 10.0)]
        for name, e in errors.items()
    }

"""Render the figure tables of README.md and docs/*.md from the JSON under
benchmarks/results/, so that no figure in them is typed by hand.

A rendered table sits between two markers in the markdown:

    <!-- table NAME: rendered from benchmarks/results/FILE.json by benchmarks/render_docs.py -->
    ...
    <!-- end table NAME -->

and everything between them is replaced by ``TABLES[NAME]`` rendered from its JSON, with a
line naming the command, date, commit and machine that made the figures.
``tests/test_docs.py`` fails when a file differs from its rendering.

    python benchmarks/render_docs.py           # rewrite the tables in place
    python benchmarks/render_docs.py --check   # list the tables that differ; exit 1 if any
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(
    r"(<!-- table (?P<name>[\w-]+): rendered from [^>]*-->\n)"
    r"(?P<body>.*?)"
    r"(<!-- end table (?P=name) -->)",
    re.S,
)
KS = ("1", "5", "10")


def load(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def source(results: dict) -> str:
    """The line under a table: what made its figures, when, at which commit, where."""
    where = results["machine"] + (f", {results['cores']} cores" if "cores" in results else "")
    line = (
        f"Measured {results['date']} at commit {results['commit']} on {where} "
        f"with `{results['command']}`"
    )
    if results.get("transcribed"):
        line += f"; transcribed {results['transcribed']}"
    return f"<sub>{line}.</sub>"


def recall_cells(recall: dict) -> list[str]:
    """k=1, 5, 10, each as recall within 5/10/15 m."""
    return ["/".join(f"{recall[k][e]:.2f}" for e in ("5", "10", "15")) for k in KS]


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def reach() -> list[str]:
    """README: the current models on the realistic `kitti360` city and on the easier `full`
    city, beside the published figures on KITTI360Pose."""
    realistic, paper = load("kitti360_city.json"), load(REALISTIC_PAPER)
    full, published = load("full_city.json"), load("published.json")
    hard = "synthetic `kitti360` city (as hard as KITTI-360), test"
    rows = []
    for run, recall in realistic["runs"].items():
        rows.append(
            [f"text2pos `best`, seed {run.split()[-1]}", hard, *recall_cells(recall["fine"])]
        )
    for run, values in paper["runs"].items():
        cells = ["/".join(f"{v:.2f}" for v in values["test"][k]) for k in KS]
        rows.append([f"text2pos `paper`, seed {run.split()[-1]}", hard, *cells])
    for run, label in [
        ("best seed 0", "text2pos `best`, seed 0"),
        ("best seed 1", "text2pos `best`, seed 1"),
        ("paper seed 0", "text2pos `paper` as of 74bc0e4 (the paper's text), seed 0"),
        ("paper seed 1", "text2pos `paper` as of 74bc0e4 (the paper's text), seed 1"),
    ]:
        order = "fine" if run.startswith("best") else "fine_coarse_order"
        easier = "synthetic `full` city (easier), test"
        rows.append([label, easier, *recall_cells(full["runs"][run][order])])
    for method in ("Text2Pos (CVPR 2022)", "Text2Loc (CVPR 2024)", "MNCL (AAAI 2025)"):
        rows.append(
            [method, "KITTI360Pose test (real)", *recall_cells(published["methods"][method])]
        )
    header = ["method", "data", "k=1", "k=5", "k=10"]
    return [
        *table(header, rows),
        "",
        "Localization recall: the share of descriptions whose best answer among the top k "
        "lies within 5/10/15 m of the truth. `paper` rows rank the cells by their score "
        "alone, as the paper does; `best` re-ranks them by its calibration "
        "([docs/results.md](docs/results.md)). On the `kitti360` city the paper's method "
        "lands near its published KITTI360Pose figures ([docs/dataset.md](docs/dataset.md)), "
        "so ratios there compare with the field's; the `full` city is far easier.",
        "",
        f"<sub>`kitti360` city, `best`: {source(realistic)[5:-7]}; `paper`: "
        f"{source(paper)[5:-7]}.</sub> <sub>`full` city: {source(full)[5:-7]}.</sub> "
        f"<sub>Published figures: {published['source']}.</sub>",
    ]


def full_city() -> list[str]:
    """docs/results.md: every evaluated variant of the full city's test split."""
    full = load("full_city.json")
    names = {
        "fine": "the pipeline, answers ranked by the calibration",
        "fine_coarse_order": "the pipeline, answers in the order of the cell scores",
        "coarse": "retrieval alone (the centre of each retrieved cell)",
        "coarse_oracle": "the ground-truth cell ranked first",
    }
    rows = []
    for run, variants in full["runs"].items():
        for variant, label in names.items():
            if variant in variants and len(variants[variant]) == len(KS):
                rows.append([run, label, *recall_cells(variants[variant])])
    header = ["models", "answers", "k=1 within 5/10/15 m", "k=5", "k=10"]
    note = f"{full['num_queries']} test descriptions, {full['num_cells']} test cells."
    return [*table(header, rows), "", note, "", source(full)]


def free_text() -> list[str]:
    """docs/results.md: held-out free text against the template, with the ratio."""
    full = load("full_city.json")
    labels = {
        "fine": "template",
        "fine_free": "held-out free text, every colour said",
        "fine_free_omitted": "held-out free text, 15 % of the colours left out",
    }
    rows = []
    for run, variants in full["runs"].items():
        if "fine_free" not in variants:
            continue
        for variant, label in labels.items():
            rows.append([run, label, *recall_cells(variants[variant])])
            if variant != "fine":
                ratio = full["free_to_template"][run][variant]
                rows.append(["", "its recall / the template's", *recall_cells(ratio)])
    header = ["models", "text", "k=1 within 5/10/15 m", "k=5", "k=10"]
    return [*table(header, rows), "", source(full)]


def handwritten() -> list[str]:
    """docs/results.md: the hand-written test set, read and as annotated."""
    hw = load("handwritten_full.json")
    reader = hw["reader"]
    rows = [[text, *recall_cells(recall)] for text, recall in hw["recall"].items()]
    header = [f"text ({hw['descriptions']} test positions)", "k=1 within 5/10/15 m", "k=5", "k=10"]
    reading = (
        f"The reader at the first reading of this set: {reader['fully_right']:.3f} of its "
        f"{reader['hints']} hints fully right (class {reader['class']:.3f}, colour "
        f"{reader['color']:.3f}, relation {reader['relation']:.3f}); {reader['refused']} "
        "descriptions refused."
    )
    return [*table(header, rows), "", reading, "", source(hw)]


def writers_test() -> list[str]:
    """docs/results.md: the test batches by independent writers at their first reading, on
    the realistic city: per batch and together, the text as read, as its writers meant it
    (a perfect reader) and the template of the same positions; the reader's accuracy; per
    style the ratio of the text as read to the perfect reading."""
    r = load("writers_test_kitti360.json")
    groups = {"all": r["all"], **r.get("per_batch", {})}
    rows = []
    for name, g in groups.items():
        label = "both batches" if name == "all" else name
        for text, recall in g["recall"].items():
            rows.append([f"{label} ({g['descriptions']})", text, *recall_cells(recall)])
    accuracy = [
        [
            "both batches" if name == "all" else name,
            f"{g['hint_accuracy']['all']:.3f}",
            f"{g['hint_accuracy']['class']:.3f}",
            f"{g['hint_accuracy']['color']:.3f}",
            f"{g['hint_accuracy']['relation']:.3f}",
            f"{g['refused']}",
        ]
        for name, g in groups.items()
    ]
    styles = []
    for style, g in r.get("per_style", {}).items():
        read, meant = g["recall"]["as written, read"], g["recall"]["as written, a perfect reader"]
        ratio = [
            f"{read[k][e] / meant[k][e]:.2f}" if meant[k][e] > 0 else "-"
            for k, e in (("1", "5"), ("10", "15"))
        ]
        styles.append([style, f"{g['descriptions']}", f"{read['1']['5']:.2f}", *ratio])
    return [
        *table(["batch", "text", "k=1 within 5/10/15 m", "k=5", "k=10"], rows),
        "",
        *table(
            ["batch", "reader: all three right", "class", "colour", "relation", "refused"], accuracy
        ),
        "",
        *table(
            [
                "style",
                "descriptions",
                "as read, k=1 within 5 m",
                "as read / perfect reader, k=1 within 5 m",
                "the same, k=10 within 15 m",
            ],
            styles,
        ),
        "",
        source(r),
    ]


def reader_table(w: dict) -> list[str]:
    """The reader's per-hint accuracy per style and over all, from ``writers.py stats``."""
    r = w["reader"]
    styles = [
        [style, f"{x['all']:.2f}", f"{x['class']:.2f}", f"{x['color']:.2f}", f"{x['relation']:.2f}"]
        for style, x in sorted(w["reader_per_style"].items(), key=lambda kv: -kv[1]["all"])
    ]
    styles.append(
        [
            "**all**",
            f"{r['all']:.3f}",
            f"{r['class']:.3f}",
            f"{r['color']:.3f}",
            f"{r['relation']:.3f}",
        ]
    )
    lines = [
        "The reader's per-hint accuracy (class, colour and relation all right; each alone; "
        "annotated and read hints paired one to one):",
        "",
        *table(["style", "all three", "class", "colour", "relation"], styles),
    ]
    if r.get("of_those_where_it_lies") is not None:
        lines += [
            "",
            f"{r['no_direction_read_as_one']:.3f} of the hints are ones the writer gave no "
            'direction and the reader gave one (counted wrong above), from "behind it", a '
            "list or the clause around them; the object lies that way for "
            f"{r['of_those_where_it_lies']:.2f} of them. Descriptions refused: {r['refused']}.",
        ]
    return lines


def writers() -> list[str]:
    """docs/language.md: how the independent writers describe, and the reader on them."""
    w = load("writers_dev.json")
    d = w["descriptions"]
    summary = (
        f"{d['descriptions']} descriptions; per description {d['objects_named']:.2f} objects "
        f"named, {d['not_in_map']:.2f} things not in the map, {d['words_median']:.0f} words "
        f"(median). Per named object: a colour said {d['colour_said']:.2f}, a direction "
        f"{d['direction_said']:.2f}, a distance {d['distance_said']:.2f}."
    )
    per_class = [
        [name, str(c["named"]), f"{c['colour_said']:.2f}"]
        for name, c in d["colour_said_per_class"].items()
    ]
    return [
        summary,
        "",
        *table(["class named", "times", "colour said"], per_class),
        "",
        *reader_table(w),
        "",
        source(w),
    ]


def writers_first_reading(name: str) -> Callable[[], list[str]]:
    """docs/language.md: the reader on two test batches at their first reading."""

    def render() -> list[str]:
        w = load(name)
        return [*reader_table(w), "", source(w)]

    return render


def latency() -> list[str]:
    """docs/results.md: time of one query."""
    loc = load("localize_full_city.json")
    rows = []
    for row in loc["rows"]:
        batch = row["batch_queries_per_s"]
        rows.append(
            [
                row["stage"],
                row["database"],
                f"{row['p50_ms']:.1f} ms",
                f"{row['p99_ms']:.1f} ms",
                f"{batch:,}".replace(",", " ") + " queries/s" if batch else "",
            ]
        )
    header = ["stage", "database", "single query p50", "p99", "batches of 256"]
    return [*table(header, rows), "", source(loc)]


def demo_spread() -> list[str]:
    """docs/results.md: every run of the demo's schedule, and their spread."""
    spread = load("demo_spread.json")
    rows = []
    for run in spread["runs"]:
        recall = "/".join(f"{run['recall_within_5m'][k]:.2f}" for k in KS)
        rows.append([str(run["seed"]), run["kernel"], str(run["threads"]), recall])
    header = ["seed", "CPU kernels", "threads", "test recall k=1/5/10 within 5 m"]
    return [*table(header, rows), "", *demo_range_lines(spread), "", source(spread)]


def demo_range_lines(spread: dict) -> list[str]:
    summary = spread["recall_within_5m"]
    rows = [
        [f"k={k}", f"{s['mean']:.3f}", f"{s['min']:.3f}", f"{s['max']:.3f}"]
        for k, s in summary.items()
    ]
    return table(["test recall within 5 m", "mean", "min", "max"], rows)


def demo_range() -> list[str]:
    """README: what the demo's runs give."""
    spread = load("demo_spread.json")
    runs = spread["runs"]
    seeds = sorted({r["seed"] for r in runs})
    kernels = sorted({r["kernel"] for r in runs})
    threads = sorted({r["threads"] for r in runs})
    return [
        *demo_range_lines(spread),
        "",
        f"<sub>{len(runs)} runs: seeds {', '.join(map(str, seeds))}; CPU kernels "
        f"{', '.join(kernels)}; {' and '.join(map(str, threads))} threads "
        "([docs/results.md](docs/results.md)).</sub> " + source(spread),
    ]


def demo_time() -> list[str]:
    """docs/results.md: `make demo` from a clean clone, at several hours."""
    timed = load("demo_time.json")
    rows = []
    for run in timed["runs"]:
        wall = run["wall_s"]
        stages = ", ".join(f"{name} {s:.0f}" for name, s in run["stages_s"].items())
        recall = "/".join(f"{run['recall_within_5m'][k]:.2f}" for k in KS)
        rows.append(
            [
                run["started_utc"],
                run["commit"],
                f"{int(wall // 60)} min {wall % 60:.0f} s",
                f"{run['besides_stages_s']:.0f}",
                stages,
                recall + ("" if run["inside"] else " (outside the range)"),
            ]
        )
    header = [
        "started (UTC)",
        "commit",
        "make demo",
        "install and the rest, s",
        "stages, s",
        "test recall k=1/5/10 within 5 m",
    ]
    return [*table(header, rows), "", source(timed)]


# The cities of docs/dataset.md's realism statistics, in order: (results file, label). The
# statistics of the cities trained on before a statistic was recorded come from a rerun of
# ``--stats-only`` on the same city (``*_stats.json``).
# The presets as they were before line_of_sight and street_tree_crown_m joined them (the
# first five options; the files were named realism_kitti360*.json then).
KITTI360_FIVE = "`kitti360`, the first five options (the size of `full`)"
KITTI360_SMALL_FIVE = "`kitti360-small`, the first five options"
KITTI360_LOS_CROWNS = (
    "`kitti360`: the five + `line_of_sight`, `street_tree_crown_m=10` (the preset)"
)
# The `paper` runs on the realistic city that `best` is set beside.
REALISTIC_PAPER = "realism_kitti360_los_crowns.json"
REALISM_STATS_CITIES = [
    ("realism_small_stats.json", "`small`"),
    ("realism_small_house_width_m.json", "`small` + `house_width_m=8`"),
    ("realism_small_bushes_per_lot.json", "`small` + `bushes_per_lot=1`"),
    ("realism_small_shared_materials.json", "`small` + `shared_materials`"),
    ("realism_small_lighting_sigma.json", "`small` + `lighting_sigma=0.2`"),
    ("realism_small_parked_car_share.json", "`small` + `parked_car_share=0.5`"),
    ("realism_small_label_box_margin_m.json", "`small` + `label_box_margin_m=0.3`"),
    ("realism_small_line_of_sight.json", "`small` + `line_of_sight`"),
    ("realism_small_street_tree_crown_m.json", "`small` + `street_tree_crown_m=10`"),
    ("realism_small_shadow_brightness.json", "`small` + `shadow_brightness=0.5`"),
    ("realism_kitti360-small_five_stats.json", KITTI360_SMALL_FIVE),
    ("realism_full.json", "`full`"),
    ("realism_kitti360_five_stats.json", KITTI360_FIVE),
    ("realism_kitti360_los_crowns.json", KITTI360_LOS_CROWNS),
]
# The cities the paper's method was trained on, in order.
REALISM_CITIES = [
    ("realism_small.json", "`small`"),
    ("realism_kitti360-small_five.json", KITTI360_SMALL_FIVE),
    ("realism_kitti360_five.json", KITTI360_FIVE),
    ("realism_kitti360_los_crowns.json", KITTI360_LOS_CROWNS),
    ("realism_full_coarse.json", "`full`, retrieval trained alone"),
    ("realism_kitti360_coarse.json", "`kitti360`, retrieval trained alone"),
]


def _realism_files(cities=REALISM_CITIES) -> list[tuple[dict, str]]:
    return [(load(f), label) for f, label in cities if (RESULTS / f).exists()]


def _triple(values: list[float] | None) -> str:
    return "/".join(f"{v:.2f}" for v in values) if values else "-"


def realism_stats() -> list[str]:
    """docs/dataset.md: model-free statistics of each city's test split."""
    rows, sources = [], []
    for results, label in _realism_files(REALISM_STATS_CITIES):
        s = results["data"]["test"]
        c = s["consistent_cells"]
        geometry = s.get("fine_geometry", {})
        agrees = s.get("hint_color_agrees")
        rows.append(
            [
                label,
                f"{s['objects_per_cell']['mean']:.1f}",
                f"{s['hints_unique_class_color']:.2f}",
                f"{s['hints_unique_class']:.2f}",
                f"{s['alike_per_hint']:.2f}",
                f"{c['median']:.0f} / {c['mean']:.1f} of {c['cells']}",
                f"{c['only_one_share']:.2f}",
                f"{s['distinct_hint_sentences']}",
                f"{s['hint_chroma']['median']:.1f}",
                f"{agrees:.3f}" if agrees is not None else "-",
                _triple(geometry.get("matched_mean")),
                _triple(geometry.get("class_direction_offset")),
            ]
        )
        sources.append(f"- {label}: " + source(results))
    header = [
        "city (test split)",
        "objects per cell",
        "hints unique in class+colour",
        "unique in class",
        "alike objects per hint",
        "cells holding a description's classes+colours (median / mean)",
        "descriptions with one such cell",
        "distinct hints",
        "hint chroma (median)",
        "hint colour = its cell object's",
        "true matches: mean of centres, within 2/5/10 m (paper, predicted matches: 0.15/0.62/0.97)",
        "true matches + class-and-direction mean offset (paper's matching oracle: 0.34/0.91/1.00)",
    ]
    return [*table(header, rows), "", *sources]


def _seeds(count: int) -> str:
    return f"{count} seed" + ("" if count == 1 else "s")


def _beside(ours: list[float], paper: list[float]) -> str:
    return "/".join(f"{a:.2f}" for a in ours) + " (" + "/".join(f"{b:.2f}" for b in paper) + ")"


def realism_paper() -> list[str]:
    """docs/dataset.md: the paper presets on each city beside the paper's tables: the test
    and validation recall, the fine stage in the ground-truth cell and the pipeline's
    oracles (validation), each figure followed by the paper's in brackets."""
    recall_rows, fine_rows, oracle_rows, sources, alike_lines = [], [], [], [], []
    fine_names = {
        "cell_centre": "cell centre",
        "matched_mean": "mean of matched",
        "fine": "the model",
        "matching_oracle": "matching oracle",
        "translation_oracle": "translation oracle",
    }
    for results, label in _realism_files():
        mean = results.get("mean")
        if not mean:
            continue
        paper, seeds = results["paper"], len(results["runs"])
        for split in ("test", "val"):
            if f"{split}_retrieval" not in mean:  # the split was not evaluated
                continue
            if split in mean:
                cells = [_beside(mean[split][k], paper[split][k]) for k in KS]
                recall_rows.append([label, f"{split}, mean of {_seeds(seeds)}", *cells])
            theirs = paper.get("val_retrieval")  # results written before it was recorded
            ours = mean[f"{split}_retrieval"]
            cells = [
                _beside(ours[k], theirs[k]) if theirs else "/".join(f"{a:.2f}" for a in ours[k])
                for k in KS
            ]
            recall_rows.append([label, f"{split}, retrieval alone, {_seeds(seeds)}", *cells])
        sources.append(f"- {label}: " + source(results))
        if "val" not in mean:
            continue
        stage = mean.get("val_fine_stage", {})
        row = [_beside(stage[n], paper["fine_stage"][n]) if n in stage else "-" for n in fine_names]
        m = mean.get("val_matching") or {}
        match = f"{m['precision']:.2f}/{m['recall']:.2f} (0.78/0.76)" if m else "-"
        accuracy = mean.get("pointnet_val_accuracy")
        fine_rows.append([label, *row, match, f"{accuracy:.2f}" if accuracy else "-"])
        alike = mean.get("val_matching_by_alike")
        if alike:
            groups = ", ".join(
                f"{name}: {g['share']:.2f} of the hints, recall {g['recall']:.2f}"
                for name, g in alike.items()
            )
            alike_lines.append(f"- {label}: {groups}.")
        oracles = mean.get("val_oracles", {})
        for name, by_k in paper["oracles"].items():
            if name in oracles:
                cells = [_beside(oracles[name][k], by_k[k]) if k in by_k else "-" for k in KS]
                oracle_rows.append([label, name.replace("_", " "), *cells])
    if not recall_rows:
        return ["(no city has been trained on yet)"]
    alike_block = []
    if alike_lines:
        alike_block = [
            "The matcher's recall by how many objects of the hinted class the cell holds "
            "(1: the only one), validation:",
            "",
            *alike_lines,
            "",
        ]
    return [
        "Recall at k=1/5/10 within 5/10/15 m (the paper's in brackets; for retrieval alone "
        "the paper gives its validation figures only):",
        "",
        *table(["city", "split", "k=1", "k=5", "k=10"], recall_rows),
        "",
        "The fine stage in the ground-truth cell, validation, within 2/5/10 m, and the "
        "pretrained PointNet++'s class accuracy on the validation objects (the paper gives "
        "none):",
        "",
        *table(["city", *fine_names.values(), "matching P/R", "PointNet++ accuracy"], fine_rows),
        "",
        *alike_block,
        "The pipeline with oracles and random stages, validation, within 5/10/15 m:",
        "",
        *table(["city", "variant", "k=1", "k=5", "k=10"], oracle_rows),
        "",
        *sources,
    ]


def realistic_city() -> list[str]:
    """docs/results.md: ``best`` beside ``paper`` on the realistic `kitti360` city (test
    split), the ratio at k=1 within 5 m beside the published methods' ratios to Text2Pos
    on KITTI360Pose."""
    best, paper = load("kitti360_city.json"), load(REALISTIC_PAPER)
    published = load("published.json")["methods"]
    rows = []
    best_runs = {run: r for run, r in best["runs"].items() if run.startswith("best")}
    for run, recall in best_runs.items():
        rows.append([f"`best`, seed {run.split()[-1]}", *recall_cells(recall["fine"])])
    paper_runs = paper["runs"]
    for run, values in paper_runs.items():
        cells = ["/".join(f"{v:.2f}" for v in values["test"][k]) for k in KS]
        rows.append([f"`paper`, seed {run.split()[-1]}", *cells])
    paper_k1 = np.mean([v["test"]["1"][0] for v in paper_runs.values()])
    best_k1 = [r["fine"]["1"]["5"] for r in best_runs.values()]
    best_k10 = [r["fine"]["10"]["15"] for r in best_runs.values()]
    text2pos = published["Text2Pos (CVPR 2022)"]["1"]["5"]
    field = ", ".join(
        f"{m} {published[m]['1']['5'] / text2pos:.1f}x"
        for m in ("Text2Loc (CVPR 2024)", "CMMLoc (CVPR 2025)", "MNCL (AAAI 2025)")
    )
    seeds = _seeds(len(best_runs))
    return [
        *table(["models", "k=1 within 5/10/15 m", "k=5", "k=10"], rows),
        "",
        f"`best` over `paper` at k=1 within 5 m: {min(best_k1) / paper_k1:.1f}x for the worst "
        f"of {seeds} of `best` against the mean of {_seeds(len(paper_runs))} of `paper` "
        f"(`best` {min(best_k1):.2f}, `paper` {paper_k1:.2f}); `best` at k=10 within 15 m: "
        f"{min(best_k10):.3f} at worst. On KITTI360Pose the published methods over "
        f"Text2Pos: {field}.",
        "",
        "- `best`: " + source(best),
        "- `paper`: " + source(paper),
    ]


# Writers' batches on the `kitti360` city through each model: (batches, model, file).
WRITERS_MODELS = [
    (
        "b1, b2 (development since their first reading)",
        "`best` seed 0",
        "writers_test_kitti360.json",
    ),
    (
        "b1, b2 (development since their first reading)",
        "`best` seed 1",
        "writers_b12_best_seed1.json",
    ),
    (
        "b1, b2 (development since their first reading)",
        "`best` + people 0.5, seed 0",
        "writers_b12_people_seed0.json",
    ),
    ("b3, b4 (first reading)", "`best` seed 0", "writers_b34_best_seed0.json"),
    ("b3, b4 (first reading)", "`best` seed 1", "writers_b34_best_seed1.json"),
    ("b3, b4 (first reading)", "`best` + people 0.5, seed 0", "writers_b34_people_seed0.json"),
    ("b5, b6 (first reading)", "`best` seed 0", "writers_b56_best_seed0.json"),
    ("b5, b6 (first reading)", "`best` seed 1", "writers_b56_best_seed1.json"),
    ("b5, b6 (first reading)", "`best` + people 0.5, seed 0", "writers_b56_people_seed0.json"),
    ("b5, b6 (first reading)", "`best` + people 0.2, seed 0", "writers_b56_people02_seed0.json"),
    (
        "b5, b6 (first reading)",
        "`best` + people 0.3, people's colours, seed 0",
        "writers_b56_peoplec03_seed0.json",
    ),
]


def writers_models() -> list[str]:
    """docs/results.md: the writers' batches through `best` and `best` trained on
    descriptions as people give them: the text as read, as meant, and the template of the
    same positions, at k=1 within 5 m and k=10 within 15 m; the reader on each set."""
    rows, readers, sources = [], {}, []
    for batches, model, name in WRITERS_MODELS:
        r = load(name)
        g = r["all"]
        cells = [
            f"{g['recall'][text]['1']['5']:.2f} / {g['recall'][text]['10']['15']:.2f}"
            for text in (
                "as written, read",
                "as written, a perfect reader",
                "template, same positions",
            )
        ]
        rows.append([batches, model, *cells])
        readers[batches] = g
        sources.append(f"- {batches}, {model}: " + source(r))
    reader = [
        [b, f"{g['descriptions']}", f"{g['hint_accuracy']['all']:.3f}", f"{g['refused']}"]
        for b, g in readers.items()
    ]
    return [
        *table(
            [
                "batches",
                "models",
                "as written, read: k=1 within 5 m / k=10 within 15 m",
                "a perfect reader",
                "template, same positions",
            ],
            rows,
        ),
        "",
        *table(["batches", "descriptions", "reader: all three right", "refused"], reader),
        "",
        *sources,
    ]


MATCHER_ERRORS = (
    "matcher_errors_kitti360_paper_seed0.json",
    "matcher_errors_kitti360_paper_seed1.json",
)
MISTAKES = {
    "same_class_and_colour": "to another of its class and colour name",
    "same_class_other_colour": "to another of its class",
    "other_class": "to another class",
    "left_unmatched": "to none",
    "matched_without_true_match": "a hint without a true match matched",
}


def matcher_errors() -> list[str]:
    """docs/dataset.md: the matcher's mistakes in the ground-truth cell, by cut rule."""
    runs = [load(name) for name in MATCHER_ERRORS]
    rows = []
    for keep in ("hinted_classes", "stored_order"):
        for run in runs:
            r = run["rules"][keep]
            seed = Path(run["fine"]).parent.name.split("seed")[-1]
            within = "/".join(f"{r['within_m'][e]:.2f}" for e in ("2", "5", "10"))
            rows.append(
                [
                    f"`{keep}`",
                    seed,
                    f"{r['precision']:.2f}/{r['recall']:.2f}",
                    f"{r['true_matches_shown']:.3f}",
                    within,
                    *(f"{r['mistakes'][kind]:.3f}" for kind in MISTAKES),
                ]
            )
    header = [
        "cut (`model.keep`)",
        "seed",
        "matching P/R",
        "true matches shown",
        "within 2/5/10 m",
        *MISTAKES.values(),
    ]
    note = (
        "The last five columns are shares of the true matches the model was shown: a true "
        "match given to another object of its class and colour name, to another of its "
        "class, to another class, to none; and the hints without a true match that were "
        "given an object."
    )
    return [*table(header, rows), "", note, "", *(source(run) for run in runs)]


# The demo's schedule on its city with one realism option changed (benchmarks/demo_spread.py
# --city-set): file, label; the first row is the demo's own city.
DEMO_ABLATIONS = (
    ("demo_spread.json", "`kitti360-small` (the demo's city: the seven options)"),
    ("demo_ablation_street_tree_crown_m.json", "without `street_tree_crown_m`"),
    ("demo_ablation_shared_materials.json", "without `shared_materials`"),
    ("demo_ablation_line_of_sight.json", "without `line_of_sight`"),
    ("demo_ablation_house_width_m.json", "without `house_width_m`"),
    ("demo_ablation_bushes_per_lot.json", "without `bushes_per_lot`"),
    ("demo_ablation_lighting_sigma.json", "without `lighting_sigma`"),
    ("demo_ablation_parked_car_share.json", "without `parked_car_share`"),
    ("demo_ablation_label_box_margin_m.json", "with `label_box_margin_m=0.3` too"),
    ("demo_ablation_none.json", "none of them (the `small` city)"),
)
ABLATION_RUNS = {(0, "avx2", 2), (1, "avx2", 2)}


def demo_ablation() -> list[str]:
    """docs/dataset.md: the demo's test recall with each realism option left out."""
    rows, sources, base = [], [], None
    for name, label in DEMO_ABLATIONS:
        results = load(name)
        runs = [
            r for r in results["runs"] if (r["seed"], r["kernel"], r["threads"]) in ABLATION_RUNS
        ]
        mean = {k: float(np.mean([r["recall_within_5m"][k] for r in runs])) for k in KS}
        base = mean if base is None else base
        each = "; ".join("/".join(f"{r['recall_within_5m'][k]:.2f}" for k in KS) for r in runs)
        change = "/".join(f"{mean[k] - base[k]:+.2f}" for k in KS) if mean is not base else "-"
        rows.append([label, "/".join(f"{mean[k]:.2f}" for k in KS), change, each])
        sources.append(f"- {label}: {source(results)}")
    header = [
        "city",
        "test recall within 5 m, k=1/5/10 (mean of seeds 0 and 1)",
        "change",
        "seed 0; seed 1",
    ]
    return [*table(header, rows), "", *sources]


TABLES: dict[str, Callable[[], list[str]]] = {
    "realism-stats": realism_stats,
    "realism-paper": realism_paper,
    "reach": reach,
    "full-city": full_city,
    "realistic-city": realistic_city,
    "free-text": free_text,
    "handwritten": handwritten,
    "writers": writers,
    "writers-first-reading": writers_first_reading("writers_test_b78_reading.json"),
    "writers-first-reading-b910": writers_first_reading("writers_test_b910_reading.json"),
    "writers-test": writers_test,
    "writers-models": writers_models,
    "latency": latency,
    "demo-spread": demo_spread,
    "demo-range": demo_range,
    "demo-time": demo_time,
    "matcher-errors": matcher_errors,
    "demo-ablation": demo_ablation,
}


def render(text: str) -> str:
    """``text`` with every table block rendered anew."""

    def one(match: re.Match) -> str:
        name = match["name"]
        if name not in TABLES:
            raise SystemExit(f"unknown table {name!r}; known: {', '.join(TABLES)}")
        return match.group(1) + "\n".join(TABLES[name]()) + "\n" + match.group(4)

    return BLOCK.sub(one, text)


def differing(paths: list[Path] = DOCUMENTS) -> list[str]:
    """The files whose tables differ from their rendering."""
    return [str(p.relative_to(ROOT)) for p in paths if render(p.read_text()) != p.read_text()]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="only list the files that differ")
    args = parser.parse_args()
    if args.check:
        stale = differing()
        for name in stale:
            print(f"{name}: its tables differ from benchmarks/results/ (run {__file__})")
        sys.exit(1 if stale else 0)
    for path in DOCUMENTS:
        text = path.read_text()
        if render(text) != text:
            path.write_text(render(text))
            print(f"rendered {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()

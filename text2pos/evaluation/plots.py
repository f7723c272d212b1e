"""Evaluation figures: recall against the distance threshold, and the paper's figure of the
top-3 retrieved cells for a few successes and failures."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from text2pos.dataset.schema import Scene  # noqa: E402
from text2pos.io import atomic_path  # noqa: E402
from text2pos.labels import CLASS_COLORS  # noqa: E402


def _save(fig, path: Path) -> Path:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def ablation_curves(results: dict[str, dict[str, dict]], path: Path) -> Path:
    """One panel per ablation (``{ablation: {value: {"fine": recall}}}``, the layout of
    ``benchmarks/ablations.py``): fine recall against the ablated value, a colour per k,
    a line style per threshold."""
    ablations = {name: rows for name, rows in results.items() if rows}
    fig, axes = plt.subplots(1, len(ablations), figsize=(5 * len(ablations), 3.8), squeeze=False)
    for ax, (name, rows) in zip(axes[0], ablations.items()):
        values = sorted(rows, key=float)
        first = rows[values[0]]["fine"]
        for i, k in enumerate(first):
            for style, eps in zip(("-", "--", ":"), first[k]):
                recall = [rows[v]["fine"][k][eps] for v in values]
                ax.plot(
                    [float(v) for v in values],
                    recall,
                    style,
                    marker="o",
                    color=f"C{i}",
                    label=f"top-{k}, {eps} m",
                )
        ax.set_xlabel(name.replace("_m", " (m)"))
        ax.set_ylabel("localization recall")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7, ncol=3, loc="lower right")
    fig.tight_layout()
    return _save(fig, Path(path))


def reliability_diagram(best: dict[str, dict[str, dict]], path: Path) -> Path:
    """One panel per distance: the observed share of best answers within it against their
    predicted probability, from their reliability per variant and distance
    (``{variant: {distance: metrics.reliability(...)}}``), the diagonal for perfect
    calibration, and the count per bin below."""
    distances = list(next(iter(best.values())))
    fig, axes = plt.subplots(
        2,
        len(distances),
        figsize=(4.2 * len(distances), 5.2),
        squeeze=False,
        gridspec_kw={"height_ratios": [3, 1]},
        sharex=True,
    )
    for j, distance in enumerate(distances):
        ax, counts = axes[0][j], axes[1][j]
        ax.plot([0, 1], [0, 1], ":", color="gray", label="perfect")
        for i, (name, by_distance) in enumerate(best.items()):
            r = by_distance[distance]
            bins = len(r["count"])
            centres = (np.arange(bins) + 0.5) / bins
            filled = np.array(r["count"]) > 0
            ax.plot(
                np.array(r["mean_probability"])[filled],
                np.array(r["observed"])[filled],
                "o-",
                color=f"C{i}",
                label=f"{name} (ECE {r['ece']:.3f})",
            )
            counts.bar(centres + (i - 0.5) * 0.04, r["count"], width=0.04, color=f"C{i}")
        ax.set_title(f"best answer within {distance} m")
        ax.set_ylabel("observed share")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
        counts.set_xlabel("predicted probability")
        counts.set_ylabel("answers")
    fig.tight_layout()
    return _save(fig, Path(path))


def recall_vs_threshold(
    predictions: dict[str, np.ndarray], top_k: tuple[int, ...], path: Path, max_m: float = 30.0
) -> Path:
    """Recall of the fine (solid) and coarse (dashed) estimates against the threshold."""
    eps = np.linspace(0, max_m, 121)
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, k in enumerate(top_k):
        for name, style in (("fine", "-"), ("coarse", "--")):
            best = predictions[f"{name}_error_m"][:, :k].min(1)
            recall = (best[None, :] < eps[:, None]).mean(1)
            ax.plot(eps, recall, style, color=f"C{i}", label=f"{name}, top-{k}")
    ax.set_xlabel("threshold (m)")
    ax.set_ylabel("localization recall")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def pick_examples(predictions: dict[str, np.ndarray], num: int, seed: int) -> list[int]:
    """``num`` successes (top-1 within 5 m), then ``num`` failures (beyond 15 m), seeded."""
    best = predictions["fine_error_m"][:, 0]
    rng = np.random.default_rng(seed)
    picks = []
    for chosen in (np.flatnonzero(best < 5), np.flatnonzero(~(best < 15))):
        picks += [int(q) for q in rng.permutation(chosen)[:num]]
    return picks or [0]


def top3_figure(
    data: Path, localizer, predictions: dict[str, np.ndarray], queries: list[int], path: Path
) -> Path:
    """A row per query: the hints, then the top-3 cells with their objects coloured by
    class, the true position (star) and the estimate (cross); cells that hold the true
    position framed green, the others red."""
    db = localizer.database
    best = predictions["fine_error_m"][:, 0]
    scenes: dict[int, Scene] = {}
    first_cell = {s: int(np.flatnonzero(db.cell_scene == s)[0]) for s in np.unique(db.cell_scene)}
    cols = min(3, predictions["top_cells"].shape[1])
    fig, axes = plt.subplots(
        len(queries), cols + 1, figsize=(3 * (cols + 1), 3 * len(queries)), squeeze=False
    )
    present = set()
    for row, q in enumerate(queries):
        text_ax = axes[row, 0]
        text_ax.axis("off")
        hints = "\n".join(textwrap.fill(str(h), 34) for h in db.desc_hints[q])
        verdict = f"top-1 error {best[q]:.1f} m" if np.isfinite(best[q]) else "top-1 elsewhere"
        text_ax.text(0, 1, f"query {q} ({verdict})\n\n{hints}", va="top", fontsize=7)
        truth = predictions["truth_xy"][q]
        truth_scene = db.cell_scene[predictions["truth_cell"][q]]
        for j in range(cols):
            ax = axes[row, j + 1]
            c = int(predictions["top_cells"][q, j])
            s = int(db.cell_scene[c])
            if s not in scenes:
                scenes[s] = Scene(data, db.scenes[s])
            cell = scenes[s].cell(c - first_cell[s])
            box = cell["box"]
            size = box[2] - box[0]
            for obj in cell["objects"]:
                xy = box[:2] + obj["xyz"][:, :2] * size
                pick = xy[:: max(1, len(xy) // 800)]
                ax.scatter(*pick.T, s=0.3, color=CLASS_COLORS.get(obj["class_name"], "k"))
                present.add(obj["class_name"])
            holds = db.holds(np.array(c), truth_scene, truth)
            if truth_scene == s:
                ax.plot(*truth, "*", color="gold", markersize=14, markeredgecolor="k")
            ax.plot(*predictions["fine_xy"][q, j], "x", color="k", markersize=10, mew=2)
            ax.set_xlim(box[0], box[2])
            ax.set_ylim(box[1], box[3])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set_color("green" if holds else "red")
                spine.set_linewidth(3)
            ax.set_title(f"#{j + 1} score {predictions['scores'][q, j]:.2f}", fontsize=8)
    handles = [Patch(color=CLASS_COLORS[n], label=n) for n in sorted(present)]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, path)

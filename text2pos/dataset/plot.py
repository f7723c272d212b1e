"""``text2pos plot-map``: a bird's-eye picture of a prepared district."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from text2pos.dataset import schema  # noqa: E402
from text2pos.errors import InputError  # noqa: E402
from text2pos.io import atomic_path  # noqa: E402
from text2pos.labels import CLASS_COLORS, CLASS_NAMES  # noqa: E402


def plot_map(
    data: Path, scene: str | None, out: Path, num_queries: int = 8, max_points: int = 400_000
) -> Path:
    """Points coloured by class, the trajectory, every cell's outline, and a few query
    positions with arrows to their ground-truth cell centres. Returns ``out``."""
    data = Path(data)
    if scene is None:
        splits = schema.read_splits(data)
        scene = (splits["val"] or splits["train"] or splits["test"])[0]
    scene_data = schema.Scene(data, scene)
    objects, cells, queries = scene_data.objects, scene_data.cells, scene_data.queries
    xyz = objects["xyz"]
    point_class = np.repeat(objects["class_index"], np.diff(objects["offsets"]))
    step = max(1, len(xyz) // max_points)
    # Draw ground classes first so that objects stay visible on top.
    ground = {"road", "sidewalk", "parking", "terrain"}
    order = np.argsort([CLASS_NAMES[c] not in ground for c in point_class[::step]], kind="stable")
    sel_xyz, sel_class = xyz[::step][order], point_class[::step][order]
    colors = np.array([CLASS_COLORS.get(n, "#000000") for n in CLASS_NAMES])[sel_class]
    fig, ax = plt.subplots(figsize=(12, 12))
    ax.scatter(sel_xyz[:, 0], sel_xyz[:, 1], c=colors, s=0.3, linewidths=0, rasterized=True)
    for box in cells["box"]:
        ax.add_patch(
            Rectangle(
                box[:2],
                box[2] - box[0],
                box[3] - box[1],
                fill=False,
                lw=0.2,
                ec="#3050ff",
                alpha=0.35,
            )
        )
    meta = json.loads((schema.scene_dir(data, scene) / "scene.json").read_text())
    rng = np.random.default_rng(0)
    poses = queries["pose_xy"]
    if len(poses):
        pick = rng.choice(len(poses), size=min(num_queries, len(poses)), replace=False)
        for p in pick:
            box = cells["box"][queries["pose_cell"][p]]
            ax.add_patch(
                Rectangle(
                    box[:2], box[2] - box[0], box[3] - box[1], fill=False, lw=1.5, ec="#00a000"
                )
            )
            ax.plot(*poses[p], marker="*", color="red", markersize=12, markeredgecolor="black")
    present = sorted({CLASS_NAMES[c] for c in objects["class_index"]})
    handles = [Patch(color=CLASS_COLORS[n], label=n) for n in present]
    handles += [
        Patch(fill=False, ec="#3050ff", label="cells"),
        Patch(fill=False, ec="#00a000", label="ground-truth cell of a query"),
        plt.Line2D([], [], marker="*", color="red", ls="", label="query position"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{scene}: {meta['num_cells']} cells, {meta['num_positions']} positions, "
        f"{meta['num_descriptions']} descriptions"
    )
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise InputError(f"{out}: plot-map writes PNG; give a path ending in .png")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out, ".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out

"""The cell database as the models' inputs: the cells and descriptions of some scenes as
arrays, padded batches of cells, the hints of descriptions, and the object rows the fine
model sees in a cell.

Padded layout of a batch of B cells (N = most instances of a cell in the batch):

    features (B, N, F) | rgb (B, N, 3) | center (B, N, 3) | log_size (B, N, 3)
    log_count (B, N)   | mask (B, N): True for real instances, False for padding

Cell-frame coordinates put the cell's corner (x0, y0) at 0 and its far corner at 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from text2pos.dataset.cells import in_box
from text2pos.dataset.schema import Scene, read_splits
from text2pos.errors import InputError
from text2pos.inputs.features import scene_features
from text2pos.labels import CLASS_NAMES, PUBLISHED_CLASS_ORDER, named_class
from text2pos.models.coarse import CoarseModel


@dataclass
class CellDatabase:
    """The cells and descriptions of some scenes (a split, or the whole map at inference).

    Objects (M total): ``features`` (R, M, F) float16 for R rotations, ``rgb``, ``center``,
    ``log_size`` (M, 3), ``log_count`` (M,). Cells (C): ``cell_offsets`` (C+1,) into the
    objects, ``cell_scene`` (C,), ``cell_center_w`` (C, 2) world centre, ``cell_size`` (C,).
    Descriptions (D): ``desc_cell`` (D,) ground-truth cell, ``desc_pose_w`` (D, 2),
    ``desc_hints`` (D, H) sentences, plus the per-hint ground truth of queries.npz.
    """

    features: np.ndarray
    rgb: np.ndarray
    center: np.ndarray
    log_size: np.ndarray
    log_count: np.ndarray
    class_index: np.ndarray
    cell_offsets: np.ndarray
    cell_scene: np.ndarray
    cell_center_w: np.ndarray
    cell_size: np.ndarray
    desc_cell: np.ndarray
    desc_pose_w: np.ndarray
    desc_hints: np.ndarray
    desc_hint_cell_object: np.ndarray
    desc_offset_center: np.ndarray
    desc_best_offset_center: np.ndarray
    desc_offset_closest: np.ndarray
    scenes: list[str]

    @property
    def num_cells(self) -> int:
        return len(self.cell_offsets) - 1

    @property
    def num_descriptions(self) -> int:
        return len(self.desc_cell)

    def cell_spacing_m(self) -> float:
        """The median distance from a cell's centre to the nearest other centre of its
        scene: the stride of the grid the cells were laid on (nan without two cells in a
        scene)."""
        nearest = np.full(self.num_cells, np.nan)
        for scene in np.unique(self.cell_scene):
            rows = np.flatnonzero(self.cell_scene == scene)
            if len(rows) > 1:
                centres = self.cell_center_w[rows]
                nearest[rows] = cKDTree(centres).query(centres, k=2)[0][:, 1]
        return float(np.nanmedian(nearest)) if np.isfinite(nearest).any() else float("nan")

    def cell_corner(self, cells: np.ndarray) -> np.ndarray:
        """World xy (..., 2) of the low corner (x0, y0) of ``cells`` (...)."""
        return self.cell_center_w[cells] - self.cell_size[cells][..., None] / 2

    def cell_box(self, cells: np.ndarray) -> np.ndarray:
        """World boxes (..., 4) ``x0, y0, x1, y1`` of ``cells`` (...)."""
        corner = self.cell_corner(cells)
        return np.concatenate([corner, corner + self.cell_size[cells][..., None]], axis=-1)

    def holds(self, cells: np.ndarray, scene: np.ndarray, xy_w: np.ndarray) -> np.ndarray:
        """True (...) where ``cells`` (...) hold world positions ``xy_w`` (..., 2) of scenes
        ``scene`` (...); a box is half-open, ``[x0, x1) x [y0, y1)``, as when the dataset
        assigns positions to cells."""
        return in_box(xy_w, self.cell_box(cells)) & (self.cell_scene[cells] == scene)

    def to_world(self, cells: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Cell-frame positions (..., 2) in ``cells`` (...) as world xy (..., 2)."""
        return self.cell_corner(cells) + xy * self.cell_size[cells][..., None]

    def to_cell_frame(self, cells: np.ndarray, xy_w: np.ndarray) -> np.ndarray:
        """World xy (..., 2) in the frame of ``cells`` (...)."""
        return (xy_w - self.cell_corner(cells)) / self.cell_size[cells][..., None]


def load_split(
    data: Path, split: str, pointnet: Path, device: str = "cpu", rotations: int | None = None
) -> CellDatabase:
    scenes = read_splits(data).get(split, [])
    if not scenes:
        raise InputError(f"{data}: the {split} split has no scenes")
    return load_scenes(data, scenes, pointnet, device, rotations)


def load_scenes(
    data: Path,
    scenes: list[str],
    pointnet: Path,
    device: str = "cpu",
    rotations: int | None = None,
) -> CellDatabase:
    """The cells and descriptions of ``scenes``, one after the other, with the features of
    ``rotations`` rotations (default: the PointNet++ checkpoint's)."""
    parts: dict[str, list] = {}
    cell_base, object_base = 0, 0
    for s, name in enumerate(scenes):
        objects = scene_features(data, name, pointnet, device, rotations)
        scene = Scene(data, name)
        q = scene.queries
        boxes = scene.cells["box"]
        pose_of = q["desc_pose"]
        rows = {
            "features": objects["features"],
            "rgb": objects["rgb"],
            "center": objects["center"],
            "log_size": objects["log_size"],
            "log_count": np.log(objects["num_points"].astype(np.float32)),
            "class_index": objects["class_index"],
            "cell_offsets": objects["cell_offsets"][1:] + object_base,
            "cell_scene": np.full(len(boxes), s),
            "cell_center_w": (boxes[:, :2] + boxes[:, 2:]) / 2,
            "cell_size": boxes[:, 2] - boxes[:, 0],
            "desc_cell": q["pose_cell"][pose_of] + cell_base,
            "desc_pose_w": q["pose_xy"][pose_of],
            "desc_hints": q["hint_text"],
            "desc_hint_cell_object": q["hint_cell_object"],
            "desc_offset_center": q["hint_offset_center"],
            "desc_best_offset_center": q["hint_best_offset_center"],
            "desc_offset_closest": q["hint_offset_closest"],
        }
        for k, v in rows.items():
            parts.setdefault(k, []).append(v)
        cell_base += len(boxes)
        object_base += len(objects["rgb"])
    out = {k: np.concatenate(v, axis=1 if k == "features" else 0) for k, v in parts.items()}
    out["cell_offsets"] = np.concatenate([[0], out["cell_offsets"]])
    return CellDatabase(**out, scenes=scenes)


def cell_batch(
    database: CellDatabase, cells: np.ndarray, rotation: np.ndarray | None = None
) -> dict[str, torch.Tensor]:
    """The padded batch of ``cells`` with all their instances (see module docstring), with
    the features of cached rotation ``rotation[b]`` for cell b (default 0: as they are)."""
    rows = [np.arange(database.cell_offsets[c], database.cell_offsets[c + 1]) for c in cells]
    return object_batch(database, rows, rotation)


def object_batch(
    database: CellDatabase, rows: list[np.ndarray], rotation: np.ndarray | None = None
) -> dict[str, torch.Tensor]:
    """A padded batch whose b-th cell holds the object rows ``rows[b]``, in that order."""
    counts = np.array([len(r) for r in rows])
    b, n = len(rows), max(int(counts.max(initial=1)), 1)
    index = np.zeros((b, n), np.int64)
    mask = np.arange(n)[None] < counts[:, None]
    if counts.sum():
        index[mask] = np.concatenate(rows)
    r = np.zeros(b, np.int64) if rotation is None else rotation
    features = database.features[r[:, None], index].astype(np.float32)
    return {
        "features": torch.from_numpy(features),
        "rgb": torch.from_numpy(database.rgb[index]),
        "center": torch.from_numpy(database.center[index]),
        "log_size": torch.from_numpy(database.log_size[index]),
        "log_count": torch.from_numpy(database.log_count[index]),
        "mask": torch.from_numpy(mask),
    }


def description_hints(database: CellDatabase, descriptions: np.ndarray) -> list[list[str]]:
    """The hint sentences of ``descriptions`` (D,), in stored order."""
    return [[str(h) for h in database.desc_hints[d]] for d in descriptions]


# each class's rank in the published code's cell order (labels.PUBLISHED_CLASS_ORDER)
_PUBLISHED_RANK = np.array(
    [PUBLISHED_CLASS_ORDER.index(c) if c in PUBLISHED_CLASS_ORDER else -1 for c in CLASS_NAMES]
)


def cell_order(database: CellDatabase, c: int, keep: str) -> np.ndarray:
    """The objects of cell ``c`` (positions in it) in the order in which a cut keeps them
    with the ``keep`` rule (before the hinted classes are put first, for
    ``hinted_classes``): ``hinted_classes`` largest (most points) first, ``stored_order``
    as the published code's cells hold them (``labels.PUBLISHED_CLASS_ORDER``, then as
    stored)."""
    start, stop = database.cell_offsets[c], database.cell_offsets[c + 1]
    if keep == "stored_order":
        return np.argsort(_PUBLISHED_RANK[database.class_index[start:stop]], kind="stable")
    return np.argsort(-database.log_count[start:stop], kind="stable")


def inference_rows(
    database: CellDatabase,
    cells: np.ndarray,
    hints: list[list[str]],
    max_instances: int,
    keep: str = "hinted_classes",
) -> list[np.ndarray]:
    """The object rows the fine model sees in each cell at inference, where the hinted
    objects are unknown, at most ``max_instances``. ``keep="hinted_classes"``: objects of a
    class that one of the hints names first, then the others, each group largest (most
    points) first. ``keep="stored_order"``: the first objects in the order the published
    code's cells hold them, as its evaluation cuts a cell (instances first, vegetation and
    terrain last: in a crowded cell those may be cut though a hint names them)."""
    rows = []
    for c, sentences in zip(cells, hints):
        start = database.cell_offsets[c]
        order = cell_order(database, c, keep)
        if keep == "hinted_classes":
            named = np.isin(
                database.class_index[start + order], [named_class(s) for s in sentences]
            )
            order = order[np.argsort(~named, kind="stable")]
        rows.append(start + order[:max_instances])
    return rows


def hint_positions(
    database: CellDatabase,
    descriptions: np.ndarray,
    rows: np.ndarray | list[np.ndarray],
    truth: np.ndarray | None = None,
) -> np.ndarray:
    """The ground truth of each hint of ``descriptions`` (D,) as a position in the object
    rows a model saw in the description's ground-truth cell (``rows[d]``, -1: padding):
    (D, H), -1 where the hint's object is unmatched or not among the rows. ``truth``
    (D, H): the hints' objects in the cell, if not the descriptions' own hints'."""
    start = database.cell_offsets[database.desc_cell[descriptions]][:, None]
    if truth is None:
        truth = database.desc_hint_cell_object[descriptions]
    truth_rows = np.where(truth >= 0, start + truth, -2)
    width = max((len(r) for r in rows), default=0)
    padded = np.full((len(rows), max(width, 1)), -1, np.int64)
    for i, r in enumerate(rows):
        padded[i, : len(r)] = r
    hit = padded[:, None, :] == truth_rows[:, :, None]  # (D, H, N)
    return np.where(hit.any(-1), hit.argmax(-1), -1)


def to_device(batch: dict[str, torch.Tensor], device: str) -> dict[str, torch.Tensor]:
    return {k: v.to(device) for k, v in batch.items()}


@torch.no_grad()
def embed_cells(
    model: CoarseModel, database: CellDatabase, device: str, batch: int = 256
) -> torch.Tensor:
    """Unit embeddings (C, dim) of every cell of ``database`` (rotation 0, no flips)."""
    model.eval()
    return torch.cat(
        [
            model.encode_cells(
                to_device(
                    cell_batch(database, np.arange(i, min(i + batch, database.num_cells))), device
                )
            ).cpu()
            for i in range(0, database.num_cells, batch)
        ]
    )

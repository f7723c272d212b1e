"""Training data from the prepared dataset and the caches: cells and descriptions of a split
as tensors, padded batches, and the paper's augmentations.

Padded layout of a batch of B cells (N = most instances of a cell in the batch):

    features (B, N, F) | rgb (B, N, 3) | center (B, N, 3) | log_size (B, N, 3)
    log_count (B, N)   | mask (B, N): True for real instances, False for padding

Descriptions: ``tokens`` (B, H, L) word ids for the LSTM encoder, or ``hint_embeddings``
(B, H, 384) cached sentence embeddings for the sentence encoder.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from text2pos.dataset.schema import Scene, read_splits
from text2pos.errors import InputError
from text2pos.models.text import encode_tokens
from text2pos.training.features import scene_features, sentence_embeddings

_SWAPS = {"x": {"east": "west", "west": "east"}, "y": {"north": "south", "south": "north"}}


def flip_words(sentence: str, axis: str) -> str:
    """The hint after mirroring the cell along ``axis`` ("x": east<->west, "y": north<->south)."""
    swap = _SWAPS[axis]
    return re.sub(r"\b(" + "|".join(swap) + r")\b", lambda m: swap[m.group(1)], sentence)


@dataclass
class SplitData:
    """All cells and descriptions of a split.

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
    scenes: list[str]

    @property
    def num_cells(self) -> int:
        return len(self.cell_offsets) - 1

    @property
    def num_descriptions(self) -> int:
        return len(self.desc_cell)


def load_split(
    data: Path, split: str, pointnet: Path, device: str = "cpu", rotations: int | None = None
) -> SplitData:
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
) -> SplitData:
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
        }
        for k, v in rows.items():
            parts.setdefault(k, []).append(v)
        cell_base += len(boxes)
        object_base += len(objects["rgb"])
    out = {k: np.concatenate(v, axis=1 if k == "features" else 0) for k, v in parts.items()}
    out["cell_offsets"] = np.concatenate([[0], out["cell_offsets"]])
    return SplitData(**out, scenes=scenes)


class TextInputs:
    """Turns hint sentences into the text encoder's inputs (tokens or cached embeddings)."""

    def __init__(self, kind: str, vocabulary: list[str], cache: Path | None = None) -> None:
        self.kind, self.vocabulary, self.cache = kind, vocabulary, cache
        self.embeddings: dict[str, np.ndarray] = {}

    def prepare(self, sentences: np.ndarray) -> None:
        """Embed (once) every sentence and its flipped variants, for the sentence encoder."""
        if self.kind != "sentence":
            return
        distinct = set(sentences.ravel().tolist())
        for axis in ("x", "y"):
            distinct |= {flip_words(s, axis) for s in list(distinct)}
        self.embeddings.update(sentence_embeddings(sorted(distinct), self.cache))

    def __call__(self, hints: list[list[str]]) -> dict[str, torch.Tensor]:
        b, h = len(hints), len(hints[0])
        flat = [s for row in hints for s in row]
        if self.kind == "lstm":
            return {"tokens": encode_tokens(flat, self.vocabulary).reshape(b, h, -1)}
        missing = [s for s in flat if s not in self.embeddings]
        if missing:
            self.embeddings.update(sentence_embeddings(missing, self.cache))
        vectors = np.stack([self.embeddings[s] for s in flat]).reshape(b, h, -1)
        return {"hint_embeddings": torch.from_numpy(vectors)}


def cell_batch(
    split: SplitData,
    cells: np.ndarray,
    rotation: np.ndarray | None = None,
    flip_x: np.ndarray | None = None,
    flip_y: np.ndarray | None = None,
) -> dict[str, torch.Tensor]:
    """The padded batch of ``cells`` with all their instances (see module docstring),
    optionally rotated (which cached feature set per cell) and flipped (centres mirrored)."""
    rows = [np.arange(split.cell_offsets[c], split.cell_offsets[c + 1]) for c in cells]
    return object_batch(split, rows, rotation, flip_x, flip_y)


def object_batch(
    split: SplitData,
    rows: list[np.ndarray],
    rotation: np.ndarray | None = None,
    flip_x: np.ndarray | None = None,
    flip_y: np.ndarray | None = None,
) -> dict[str, torch.Tensor]:
    """A padded batch whose b-th cell holds the object rows ``rows[b]``, in that order."""
    counts = np.array([len(r) for r in rows])
    b, n = len(rows), max(int(counts.max(initial=1)), 1)
    index = np.zeros((b, n), np.int64)
    mask = np.arange(n)[None] < counts[:, None]
    if counts.sum():
        index[mask] = np.concatenate(rows)
    r = np.zeros(b, np.int64) if rotation is None else rotation
    features = split.features[r[:, None], index].astype(np.float32)
    center = split.center[index].copy()
    if flip_x is not None:
        center[flip_x, :, 0] = 1.0 - center[flip_x, :, 0]
    if flip_y is not None:
        center[flip_y, :, 1] = 1.0 - center[flip_y, :, 1]
    return {
        "features": torch.from_numpy(features),
        "rgb": torch.from_numpy(split.rgb[index]),
        "center": torch.from_numpy(center),
        "log_size": torch.from_numpy(split.log_size[index]),
        "log_count": torch.from_numpy(split.log_count[index]),
        "mask": torch.from_numpy(mask),
    }


def description_hints(
    split: SplitData,
    descriptions: np.ndarray,
    flip_x: np.ndarray | None = None,
    flip_y: np.ndarray | None = None,
    shuffle: np.random.Generator | None = None,
) -> tuple[list[list[str]], np.ndarray]:
    """The hint sentences of ``descriptions``, flipped and shuffled like their cells; also
    the hint order used (D, H) (for the per-hint ground truth)."""
    out, orders = [], []
    h = split.desc_hints.shape[1]
    for i, d in enumerate(descriptions):
        order = shuffle.permutation(h) if shuffle is not None else np.arange(h)
        row = [str(split.desc_hints[d, j]) for j in order]
        if flip_x is not None and flip_x[i]:
            row = [flip_words(s, "x") for s in row]
        if flip_y is not None and flip_y[i]:
            row = [flip_words(s, "y") for s in row]
        out.append(row)
        orders.append(order)
    return out, np.asarray(orders)


def training_inputs(
    data: Path, pointnet: Path, text_encoder: str, out: Path, device: str, rank: int
) -> tuple[SplitData, SplitData, list[str], TextInputs]:
    """Train and validation splits, the vocabulary of the training hints, and the text
    inputs (sentence embeddings computed by rank 0 first, then read by the others)."""
    from text2pos.models.text import build_vocabulary
    from text2pos.training import distributed

    train = load_split(data, "train", pointnet, device)
    val = load_split(data, "val", pointnet, device)
    vocabulary = build_vocabulary(sorted(set(train.desc_hints.ravel().tolist())))
    text = TextInputs(text_encoder, vocabulary, out / "sentence_embeddings.npz")
    sentences = np.concatenate([train.desc_hints.ravel(), val.desc_hints.ravel()])
    # Rank 0 embeds and writes the cache; the others read it once it is there.
    if rank == 0:
        text.prepare(sentences)
    distributed.barrier()
    if rank != 0:
        text.prepare(sentences)
    return train, val, vocabulary, text


def standardize_sentences(encoder: torch.nn.Module, text: TextInputs, train: SplitData) -> None:
    """Give a sentence-embedding text encoder the statistics of the training hints."""
    if text.kind == "sentence":
        sentences = sorted(set(train.desc_hints.ravel().tolist()))
        encoder.set_statistics(torch.from_numpy(np.stack([text.embeddings[s] for s in sentences])))

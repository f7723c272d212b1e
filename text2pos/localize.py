"""Localize a description in a prepared map: the coarse model ranks the cells (faiss inner
product over unit embeddings), the fine model places the position in each retrieved cell.

>>> localizer = Localizer.load(DATA, "run/coarse.pt", "run/fine.pt")
>>> result = localizer.localize("There's a grey lamp post to my east, I'm on the pavement.")
>>> result.reading.hints    # the description as read: class, colour, relation, span
>>> result[0].xy, result[0].cell_id, result[0].score

The cell embeddings are computed once per (model, dataset) and saved beside the coarse
checkpoint (``RUN/cell_index/``); they are rebuilt when the checkpoint, the PointNet++
checkpoint or a scene's cells change.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from text2pos.config import APPROXIMATE_ABOVE
from text2pos.dataset import schema
from text2pos.errors import InputError
from text2pos.inputs.database import (
    CellDatabase,
    embed_cells,
    inference_rows,
    load_scenes,
    object_batch,
    to_device,
)
from text2pos.inputs.features import file_digest
from text2pos.inputs.text import TextInputs, read_sentence_cache
from text2pos.io import read_json, save_npz
from text2pos.language.reader import Reading, read_description
from text2pos.models.calibration import CONTEXT, Calibration, answer_features, reordered
from text2pos.models.checkpoint import load_model
from text2pos.models.coarse import CoarseModel
from text2pos.models.fine import FineModel
from text2pos.models.text import LSTMTextEncoder, encode_tokens, tokenize

MAX_K = 100
# Below this probability of its best answer lying within the calibration's largest
# distance, a description "fits nowhere well" (a warning with the answers).
FITS_NOWHERE = 0.1


@dataclass(frozen=True)
class Answer:
    """One ranked answer: world position (metres), the cell it lies in, the cell's score
    (cosine similarity of description and cell, in [-1, 1]) and how sure it is. With a
    calibration the answers are ranked by its ranking (the score and the fine matcher's
    matches), so a lower score can come first."""

    rank: int
    x: float
    y: float
    scene: str
    cell_id: str
    cell_index: int
    score: float
    # the probability that the answer lies within d metres of the truth, per d ("5", "10"),
    # from the calibration (``models.calibration``); None without one
    p_within: dict[str, float] | None = None

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)

    def to_dict(self) -> dict:
        return {**asdict(self), "xy": list(self.xy)}


@dataclass(frozen=True)
class Localization:
    """The answers to a description, best first (iterating a ``Localization`` gives its
    answers), the description as read, and warnings about what the models could not use
    (words the training hints never had)."""

    reading: Reading
    answers: list[Answer]
    warnings: list[str]

    def __iter__(self) -> Iterator[Answer]:
        return iter(self.answers)

    def __len__(self) -> int:
        return len(self.answers)

    def __getitem__(self, i: int) -> Answer:
        return self.answers[i]

    def to_dict(self) -> dict:
        reading = self.reading.to_dict()
        return {
            **reading,
            "warnings": reading["warnings"] + self.warnings,
            "answers": [a.to_dict() for a in self.answers],
        }


def _load_model(path: Path, kind: str, device: str):
    """The model of a coarse or fine checkpoint, its text inputs and the checkpoint extras."""
    model, conf, extra = load_model(path, kind, device)
    text = TextInputs(conf.model.text_encoder, extra["vocabulary"])
    if text.kind == "sentence":  # the training run's embeddings of the training hints
        text.embeddings.update(read_sentence_cache(path.parent / "sentence_embeddings.npz"))
    return model, text, extra


def _pointnet_of(checkpoint: Path, extra: dict) -> Path:
    """The PointNet++ checkpoint a coarse/fine run was trained with: as recorded (relative
    to the run folder), else ``pointnet.pt`` beside it."""
    candidates = [checkpoint.parent / extra["pointnet"]] if "pointnet" in extra else []
    candidates.append(checkpoint.parent / "pointnet.pt")
    for path in candidates:
        if path.is_file():
            return path
    raise InputError(
        f"{checkpoint}: its PointNet++ checkpoint is not at "
        + " or ".join(str(c) for c in candidates)
        + "; pass pointnet=..."
    )


class HintStates:
    """The LSTM text encoder's inputs with the word LSTM already applied: each distinct
    hint's state is computed once and kept (up to ``capacity`` hints, least recently used
    dropped). Descriptions reuse a few hundred template hints, and the word LSTM is over a
    third of the text encoder's time on a single query."""

    def __init__(
        self, encoder: LSTMTextEncoder, vocabulary: list[str], device: str, capacity: int = 65536
    ) -> None:
        self.encoder, self.vocabulary, self.device = encoder, vocabulary, device
        self.capacity = capacity
        self.states: OrderedDict[str, torch.Tensor] = OrderedDict()

    @torch.no_grad()
    def __call__(self, hints: list[list[str]]) -> dict[str, torch.Tensor]:
        """``hint_states`` (B, H, 2 * dim) of B descriptions of H hints."""
        b, h = len(hints), len(hints[0])
        flat = [s for row in hints for s in row]
        missing = sorted(set(flat) - self.states.keys())
        if missing:
            tokens = encode_tokens(missing, self.vocabulary).to(self.device)
            self.states.update(zip(missing, self.encoder.encode_hints(tokens)))
        states = torch.stack([self.states[s] for s in flat]).reshape(b, h, -1)
        for s in flat:
            self.states.move_to_end(s)
        while len(self.states) > self.capacity:
            self.states.popitem(last=False)
        return {"hint_states": states}


def cell_search_index(
    embeddings: np.ndarray, approximate_above: int = APPROXIMATE_ABOVE, nprobe: int = 192
):
    """A faiss inner-product index over unit cell embeddings (N, D): exact (``IndexFlatIP``)
    up to ``approximate_above`` cells; above, an inverted file (``IndexIVFFlat``, about
    4 sqrt(N) lists found by k-means on a seeded sample, ``nprobe`` of them searched per
    query; chosen by ``benchmarks/localize.py --cells``, docs/localization.md)."""
    # faiss is imported after torch on purpose: torch loads its OpenMP runtime globally
    # and faiss then shares it. Imported first, faiss keeps its own runtime, whose
    # spinning threads fight torch's for the cores (docs/localization.md).
    import faiss

    embeddings = np.ascontiguousarray(embeddings, dtype=np.float32)
    n, d = embeddings.shape
    if n <= approximate_above:
        index = faiss.IndexFlatIP(d)
    else:
        lists = int(4 * np.sqrt(n))
        # (faiss's wrapper keeps the quantizer alive as long as the index)
        index = faiss.IndexIVFFlat(faiss.IndexFlatIP(d), d, lists, faiss.METRIC_INNER_PRODUCT)
        sample = np.random.default_rng(0).choice(n, min(n, 64 * lists), replace=False)
        index.train(embeddings[np.sort(sample)])
        index.nprobe = nprobe
    index.add(embeddings)
    return index


class Localizer:
    """Coarse retrieval over a cell database and fine refinement inside the retrieved cells.

    Not thread-safe (the models and the hint-state caches): call it from one thread at a
    time, as the service does."""

    def __init__(
        self,
        database: CellDatabase,
        coarse: CoarseModel,
        coarse_text: TextInputs,
        cell_embeddings: np.ndarray,
        cell_ids: np.ndarray,
        fine: FineModel | None = None,
        fine_text: TextInputs | None = None,
        device: str = "cpu",
        approximate_above: int = APPROXIMATE_ABOVE,
        calibration: Calibration | None = None,
        calibration_problem: str | None = None,
    ) -> None:
        self.database, self.device = database, device
        self.cell_spacing_m = database.cell_spacing_m()
        self.calibration = calibration
        # said with every answer: why a calibration beside the checkpoints is not used
        self.calibration_problem = calibration_problem
        self.coarse, self.coarse_text = coarse, coarse_text
        self.fine, self.fine_text = fine, fine_text
        # (a joined description is read whole: there are no hint states to keep)
        if coarse_text.kind == "lstm" and coarse.text.aggregation != "joined":
            self.coarse_text = HintStates(coarse.text, coarse_text.vocabulary, device)
        if fine_text is not None and fine_text.kind == "lstm":
            self.fine_text = HintStates(fine.text, fine_text.vocabulary, device)
        # the words the word LSTM knows (None for a sentence encoder, which knows all)
        self.vocabulary = coarse_text.vocabulary if coarse_text.kind == "lstm" else None
        self.cell_embeddings, self.cell_ids = cell_embeddings, cell_ids
        self.index = cell_search_index(cell_embeddings, approximate_above)
        self.index_cell = np.arange(len(cell_embeddings))  # the database cell of each row

    @classmethod
    def load(
        cls,
        data: Path,
        coarse: Path,
        fine: Path | None = None,
        split: str | None = None,
        device: str = "cpu",
        pointnet: Path | None = None,
        approximate_above: int = APPROXIMATE_ABOVE,
        calibration: Path | None = None,
    ) -> Localizer:
        """Models and the cell database of ``data`` (all scenes, or one split's); the coarse
        search is approximate above ``approximate_above`` cells (``cell_search_index``).
        ``calibration``: the answers' confidence (``text2pos calibrate``); by default
        ``calibration.json`` beside the fine checkpoint, if there is one."""
        data, coarse = Path(data), Path(coarse)
        splits = schema.read_splits(data)
        if split is None:
            scenes = [s for name in ("train", "val", "test") for s in splits.get(name, [])]
        elif split in splits and splits[split]:
            scenes = list(splits[split])
        else:
            raise InputError(f"{data}: no split {split!r}; it has {', '.join(splits)}")
        coarse_model, coarse_text, coarse_extra = _load_model(coarse, "coarse", device)
        pointnet = Path(pointnet) if pointnet else _pointnet_of(coarse, coarse_extra)
        database = load_scenes(data, scenes, pointnet, device, rotations=1)
        fine_model, fine_text = None, None
        if fine is not None:
            fine_model, fine_text, fine_extra = _load_model(Path(fine), "fine", device)
            if fine_extra["feature_dim"] != coarse_extra["feature_dim"]:
                raise InputError(f"{fine}: trained on other PointNet++ features than {coarse}")
        embeddings = cell_index(data, scenes, coarse, pointnet, coarse_model, database, device)
        cell_ids = np.concatenate(
            [schema.load_npz(schema.scene_dir(data, s) / "cells.npz")["cell_id"] for s in scenes]
        )
        return cls(
            database,
            coarse_model,
            coarse_text,
            embeddings,
            cell_ids,
            fine_model,
            fine_text,
            device,
            approximate_above,
            *load_calibration(calibration, coarse, None if fine is None else Path(fine)),
        )

    @property
    def num_cells(self) -> int:
        return self.database.num_cells

    @torch.no_grad()
    def embed_descriptions(self, hints: list[list[str]]) -> np.ndarray:
        """Unit embeddings (Q, D) float32 of Q descriptions (lists of hints)."""
        text = to_device(self.coarse_text(hints), self.device)
        return self.coarse.encode_text(text).cpu().numpy().astype(np.float32)

    def add_index_rows(self, embeddings: np.ndarray, cells: np.ndarray) -> None:
        """Search ``embeddings`` (E, D) unit float32 too, each standing for database cell
        ``cells[e]`` (e.g. embeddings of transformed copies of the cells): a hit on one is
        answered in that cell, so a cell can then appear more than once in a top-k."""
        embeddings = np.ascontiguousarray(embeddings, dtype=np.float32)
        cells = np.asarray(cells, dtype=np.int64)
        if embeddings.shape != (len(cells), self.index.d):
            raise ValueError(f"expected ({len(cells)}, {self.index.d}) embeddings")
        if len(cells) and not 0 <= cells.min() <= cells.max() < self.num_cells:
            raise ValueError(f"cells must lie in 0..{self.num_cells - 1}")
        self.index.add(embeddings)
        self.index_cell = np.concatenate([self.index_cell, cells])

    def retrieve(self, hints: list[list[str]], k: int) -> tuple[np.ndarray, np.ndarray]:
        """Top-k cells (Q, k) and their scores (Q, k) for Q descriptions (lists of hints)."""
        scores, rows = self.index.search(self.embed_descriptions(hints), k)
        return self.index_cell[rows], scores

    def refine_with_features(
        self, hints: list[list[str]], cells: np.ndarray, scores: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World positions (Q, k, 2) of Q descriptions in each of their k cells (Q, k) (the
        fine model's, or the cell centres without one) and the features of each answer
        (Q, k, F) (``models.calibration.answer_features``), from the cells' scores (Q, k)."""
        matched = confidence = None
        if self.fine is None:
            xy = self.database.cell_center_w[cells]
        else:
            out = self.fine_outputs(hints, cells)
            xy = out["xy"]
            if "matches" in out:
                matched = (out["matches"] >= 0).mean(-1)
                confidence = out["confidence"].mean(-1)
        num_hints = np.array([len(h) for h in hints])
        return xy, answer_features(scores, xy, matched, confidence, num_hints)

    def ranked(
        self, cells: np.ndarray, scores: np.ndarray, xy: np.ndarray, features: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The answers (cells and scores (Q, k), positions (Q, k, 2), features (Q, k, F)) in
        the calibration's order (``Calibration.order``); the coarse order without one."""
        if self.calibration is None:
            return cells, scores, xy, features
        order = self.calibration.order(features)
        cells, scores, xy, features = reordered(order, cells, scores, xy, features)
        return cells, scores, xy, features

    @torch.no_grad()
    def fine_outputs(
        self,
        hints: list[list[str]],
        cells: np.ndarray,
        batch: int = 512,
        keep: str | None = None,
    ) -> dict[str, np.ndarray]:
        """The fine model in each of the k cells (Q, k) of Q descriptions of H hints; a cell
        with more instances than the model takes is cut by ``keep`` (``FineModelConfig.keep``;
        None: the model's own rule).

        Returns ``xy`` (Q, k, 2) world positions, ``rows`` (Q, k, N) the object rows it saw
        (-1: padding), and for the matcher ``matches`` (Q, k, H) (positions in ``rows``,
        -1: none), ``confidence`` (Q, k, H) (each hint's best assignment) and
        ``matched_mean_xy`` (Q, k, 2), the mean centre of the matched instances (the cell
        centre when nothing matched), ``translation`` (Q, k, H, 2) each hint's predicted
        offset and ``centers`` (Q, k, N, 2) the rows' centres, both in the cell's frame."""
        db, n = self.database, self.fine.conf.max_instances
        q, k = cells.shape
        h = len(hints[0]) if hints else 0
        xy, mean_xy = np.zeros((q, k, 2)), np.zeros((q, k, 2))
        rows_out = np.full((q, k, n), -1, np.int64)
        matches = np.full((q, k, h), -1, np.int64)
        confidence = np.zeros((q, k, h), np.float32)
        translation = np.zeros((q, k, h, 2), np.float32)
        centers_out = np.zeros((q, k, n, 2), np.float32)
        step = max(1, batch // k)
        for i in range(0, q, step):
            part = slice(i, i + step)
            c = cells[part].reshape(-1)
            hint_rows = [row for row in hints[part] for _ in range(k)]
            rows = inference_rows(db, c, hint_rows, n, keep or self.fine.conf.keep)
            objects = object_batch(db, rows)
            out = self.fine(
                to_device(self.fine_text(hints[part]), self.device),
                to_device(objects, self.device),
                repeats=k,
            )
            xy[part] = db.to_world(c, out["position"].cpu().numpy()).reshape(-1, k, 2)
            for j, r in enumerate(rows):
                rows_out[i + j // k, j % k, : len(r)] = r
            if "matches" in out:
                m = out["matches"].cpu().numpy()
                matches[part] = m.reshape(-1, k, h)
                confidence[part] = out["confidence"].cpu().numpy().reshape(-1, k, h)
                centers = objects["center"][..., :2].numpy()
                translation[part] = out["translation"].cpu().numpy().reshape(-1, k, h, 2)
                width = centers.shape[1]  # the batch's most instances, at most n
                centers_out[part, :, :width] = centers.reshape(-1, k, width, 2)
                mean = placed_position(centers, m, np.zeros((*m.shape, 2), centers.dtype))
                mean_xy[part] = db.to_world(c, mean).reshape(-1, k, 2)
        result = {"xy": xy, "rows": rows_out}
        if self.fine.conf.kind == "matcher":
            result["matches"] = matches
            result["confidence"] = confidence
            result["matched_mean_xy"] = mean_xy
            result["translation"], result["centers"] = translation, centers_out
        return result

    def localize(self, text: str, k: int = 10, heading: str | None = None) -> Localization:
        """The k best answers for a description in any English words, best first, with the
        description as read (``language.reader``). ``heading`` (north/east/south/west):
        the way the speaker faces, for "left", "right", "in front" and "behind"."""
        return self.answer(read_description(text, heading), k)

    def answer(self, reading: Reading, k: int = 10) -> Localization:
        """The k best answers for a description already read: its hints go to the models
        in the template's words."""
        if (
            isinstance(k, bool)
            or not isinstance(k, int)
            or not 1 <= k <= min(MAX_K, self.num_cells)
        ):
            raise InputError(f"k: {k!r} is not a whole number in 1..{min(MAX_K, self.num_cells)}")
        hints = reading.canonical()
        warnings = self._unseen_words(hints)
        if self.calibration_problem:
            warnings.append(f"no confidence: {self.calibration_problem}")
        # the ranking and the confidence of an answer look at the first CONTEXT answers
        context = k if self.calibration is None else max(k, min(CONTEXT, self.num_cells))
        cells, scores = self.retrieve([hints], context)
        positions, features = self.refine_with_features([hints], cells, scores)
        cells, scores, positions, features = self.ranked(cells, scores, positions, features)
        p_within = [None] * k
        if self.calibration is not None:
            warnings += self.calibration.unfitted(len(hints), self.cell_spacing_m)
            probability = {d: p[0, :k] for d, p in self.calibration.probabilities(features).items()}
            p_within = [{d: float(p[r]) for d, p in probability.items()} for r in range(k)]
            farthest = max(probability, key=float)
            if probability[farthest].max() < FITS_NOWHERE:
                warnings.append(
                    f"fits nowhere well: no answer is within {farthest} m with a probability of "
                    f"{FITS_NOWHERE:.0%} or more (best {probability[farthest].max():.0%})"
                )
        answers = [
            Answer(
                rank=r + 1,
                x=float(positions[0, r, 0]),
                y=float(positions[0, r, 1]),
                scene=self.database.scenes[self.database.cell_scene[c]],
                cell_id=str(self.cell_ids[c]),
                cell_index=int(c),
                score=float(scores[0, r]),
                p_within=p_within[r],
            )
            for r, c in enumerate(cells[0, :k])
        ]
        return Localization(reading, answers, warnings)

    def _unseen_words(self, hints: list[str]) -> list[str]:
        """Warnings for the words of the hints that the training hints never had: the
        word models read them as unknown."""
        if self.vocabulary is None:
            return []
        known = set(self.vocabulary)
        unseen = sorted({w for h in hints for w in tokenize(h) if w not in known})
        if not unseen:
            return []
        return [
            "not in the training hints, read by the models as unknown: "
            + ", ".join(repr(w) for w in unseen)
        ]


def checkpoint_digests(coarse: Path, fine: Path | None) -> dict[str, str]:
    """What a calibration holds for: the digests of the checkpoints it was fitted with."""
    out = {"coarse": file_digest(coarse)}
    if fine is not None:
        out["fine"] = file_digest(fine)
    return out


def load_calibration(
    path: Path | None, coarse: Path, fine: Path | None
) -> tuple[Calibration | None, str | None]:
    """The calibration at ``path`` (an error if it is missing, malformed or was fitted for
    other checkpoints), or without ``path`` the one beside ``fine`` if it holds for these
    checkpoints; None otherwise (the answers then carry no confidence), with the reason
    when a calibration beside ``fine`` holds for other checkpoints."""
    explicit = path is not None
    if path is None:
        if fine is None or not (fine.parent / "calibration.json").is_file():
            return None, None
        path = fine.parent / "calibration.json"
    path = Path(path)
    calibration = Calibration.from_dict(read_json(path), str(path))
    if calibration.fitted_for != checkpoint_digests(coarse, fine):
        problem = (
            f"{path}: fitted for other checkpoints than {coarse}"
            + ("" if fine is None else f" and {fine}")
            + "; run text2pos calibrate again"
        )
        if explicit:
            raise InputError(problem)
        return None, problem
    return calibration, None


def cell_index(
    data: Path,
    scenes: list[str],
    coarse: Path,
    pointnet: Path,
    model: CoarseModel,
    database: CellDatabase,
    device: str,
) -> np.ndarray:
    """Unit cell embeddings (C, D) float32 of ``database``, cached beside the checkpoint."""
    digest = hashlib.blake2b(digest_size=16)
    for part in [file_digest(coarse), file_digest(pointnet)] + [
        file_digest(schema.scene_dir(data, s) / "cells.npz") for s in scenes
    ]:
        digest.update(part.encode())
    source = digest.hexdigest()
    name = hashlib.blake2b(
        (os.path.abspath(data) + "\n" + "\n".join(scenes)).encode(), digest_size=8
    ).hexdigest()
    folder = coarse.parent / "cell_index"
    path = folder / f"{name}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as f:
            if str(f["source"]) == source:
                return f["embeddings"]
    embeddings = embed_cells(model, database, device).numpy().astype(np.float32)
    folder.mkdir(exist_ok=True)
    save_npz(path, compressed=False, source=np.asarray(source), embeddings=embeddings)
    return embeddings


def placed_position(centers: np.ndarray, matches: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """A matcher's position in the cell frame (Q, 2), as ``models.fine.place`` makes it:
    the mean over the matched hints of the instance's centre (``centers`` (Q, N, 2)) plus
    the hint's offset (``offsets`` (Q, H, 2)); the cell's centre where no hint is matched
    (``matches`` (Q, H), -1). With zero offsets, the mean of the matched instances."""
    picked = np.take_along_axis(centers, np.maximum(matches, 0)[..., None], axis=1)
    matched = (matches >= 0)[..., None]
    count = matched.sum(1)
    total = ((picked + offsets) * matched).sum(1)
    return np.where(count > 0, total / np.maximum(count, 1), 0.5)

"""``text2pos train fine``: position refinement inside the ground-truth cell.

Each sample is a description and its ground-truth cell, cut to ``max_instances`` instances:
while training the hinted instances first, then random others; for validation the objects
the pipeline would give the model (``inputs.database.inference_rows``: no ground truth). The matcher
learns the hint-to-instance assignment (SuperGlue's loss) and the translation from each
matched instance's centre to the position (MSE); the regressor learns the position (MSE).
Validation: localization error in metres in the ground-truth cell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from text2pos.config import FineConfig
from text2pos.inputs.database import (
    CellDatabase,
    cell_order,
    description_hints,
    hint_positions,
    inference_rows,
    object_batch,
    to_device,
)
from text2pos.inputs.text import TextInputs
from text2pos.metrics import match_precision_recall
from text2pos.models.fine import FineModel
from text2pos.training import augment, distributed
from text2pos.training.loop import (
    fit,
    learning_rate_schedule,
    optimizer_step,
    run_extra,
    standardize_sentences,
    start_run,
)


def fine_samples(
    split: CellDatabase,
    descriptions: np.ndarray,
    max_instances: int,
    rng: np.random.Generator | None,
    truth: np.ndarray | None = None,
    keep: str = "hinted_classes",
) -> tuple[list[np.ndarray], torch.Tensor, torch.Tensor]:
    """Object rows per description in its ground-truth cell, ground-truth matches (B, H) as
    positions in those rows (-1: unmatched), poses in the cell frame (B, 2). ``truth``
    (B, H): the hints' objects in the cell, if not the descriptions' own hints'.

    Training (``rng`` given): the hinted instances first, then the others, in random order
    (``keep="hinted_classes"``) or in the cell's stored order (``"stored_order"``, as the
    published code trains). Validation (``rng`` None): the rows of ``inference_rows`` with
    ``keep``, as the pipeline will see them."""
    cells = split.desc_cell[descriptions]
    if truth is None:
        truth = split.desc_hint_cell_object[descriptions]
    if rng is None:
        hints = description_hints(split, descriptions)
        rows = inference_rows(split, cells, hints, max_instances, keep)
    else:
        rows = []
        for objects, c in zip(truth, cells):
            start, stop = split.cell_offsets[c], split.cell_offsets[c + 1]
            hinted = [int(j) for j in dict.fromkeys(objects) if j >= 0]
            if keep == "stored_order":
                others = [int(j) for j in cell_order(split, c, keep) if j not in hinted]
            else:
                others = rng.permutation([j for j in range(stop - start) if j not in hinted])
                others = others.tolist()
            rows.append(start + np.asarray(hinted + others, np.int64)[:max_instances])
    matches = torch.from_numpy(hint_positions(split, descriptions, rows, truth))
    pose = split.to_cell_frame(cells, split.desc_pose_w[descriptions]).astype(np.float32)
    return rows, matches, torch.from_numpy(pose)


def batch_loss(
    model: FineModel,
    trained: torch.nn.Module,
    text_inputs: dict[str, torch.Tensor],
    cells: dict[str, torch.Tensor],
    matches: torch.Tensor,
    pose: torch.Tensor,
    offsets: torch.Tensor,
) -> torch.Tensor:
    """The model's loss (``FineModel.loss``) on a batch. ``trained``: the model or its DDP
    wrapper; ``cells``: the inputs of ``object_batch``; matches (B, H); pose (B, 2) and
    offsets (B, H, 2) (pose minus matched centre) in the cell frame."""
    outputs = trained(text_inputs, cells)
    return model.loss(outputs, cells["mask"], matches, pose, offsets)


@torch.no_grad()
def evaluate(
    model: FineModel, split: CellDatabase, text: TextInputs, conf: FineConfig, batch: int = 256
) -> dict:
    """Localization error (metres) in the ground-truth cell, and for the matcher the
    precision and recall of its hint-to-instance matches."""
    model.eval()
    errors, predicted, truth = [], [], []
    for i in range(0, split.num_descriptions, batch):
        d = np.arange(i, min(i + batch, split.num_descriptions))
        rows, matches, pose = fine_samples(
            split, d, conf.model.max_instances, None, keep=conf.model.keep
        )
        hints = description_hints(split, d)
        out = model(
            to_device(text(hints), conf.device), to_device(object_batch(split, rows), conf.device)
        )
        size = torch.from_numpy(split.cell_size[split.desc_cell[d]].astype(np.float32))
        errors.append(((out["position"].cpu() - pose).norm(dim=-1) * size).numpy())
        if "matches" in out:
            predicted.append(out["matches"].cpu().numpy())
            truth.append(matches.numpy())
    errors = np.concatenate(errors)
    metrics = {
        "mean_error_m": float(errors.mean()),
        "median_error_m": float(np.median(errors)),
        **{f"within_{e}m": float((errors < e).mean()) for e in (2, 5, 10)},
    }
    if predicted:
        matching = match_precision_recall(np.concatenate(predicted), np.concatenate(truth))
        metrics["match_precision"] = matching["precision"]
        metrics["match_recall"] = matching["recall"]
    return metrics


def main(conf: FineConfig, data: Path, pointnet: Path, out: Path) -> Path:
    """Train and write ``out/fine.pt``; returns its path."""
    out = Path(out)
    run = start_run(conf, data, pointnet, out)
    train, val, text, rng = run.train, run.val, run.text, run.rng
    model = FineModel(conf.model, len(run.vocabulary), train.features.shape[-1]).to(conf.device)
    standardize_sentences(model.text, run)
    trained = distributed.wrap(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    schedule = learning_rate_schedule(optimizer, conf, run.steps_per_epoch)
    rotations = train.features.shape[0]
    people = augment.PeopleDescriptions(train) if conf.people_share > 0 else None

    def epoch_batches(epoch: int) -> list[np.ndarray]:
        order = np.random.default_rng([conf.seed, epoch]).permutation(train.num_descriptions)
        return [order[i : i + conf.batch_size] for i in range(0, len(order), conf.batch_size)]

    def step(d: np.ndarray) -> torch.Tensor:
        # a people_share of the batches in people's words (no draw at 0: presets unchanged)
        by_people = conf.people_share > 0 and rng.random() < conf.people_share
        # (B, H, 2) the (description, hint) each hint comes from: its own, or people's
        slots = (
            people.draw(d, rng)
            if by_people
            else np.stack(np.broadcast_arrays(d[:, None], np.arange(train.desc_hints.shape[1])), -1)
        )
        truth = train.desc_hint_cell_object[slots[..., 0], slots[..., 1]]
        rows, matches, pose = fine_samples(
            train, d, conf.model.max_instances, rng, truth, conf.model.keep
        )
        rotation = rng.integers(rotations, size=len(d)) if conf.augment else None
        hints = people.sentences(slots, rng) if by_people else description_hints(train, d)
        offsets = train.desc_best_offset_center[slots[..., 0], slots[..., 1]]
        if conf.model.published_layers:  # hints without a match: the hinted object's centre
            unmatched = (matches < 0).numpy()
            centre = train.desc_offset_center[slots[..., 0], slots[..., 1]]
            offsets = np.where(unmatched[..., None], centre, offsets)
        offsets = torch.from_numpy(offsets)
        if conf.min_hints:
            keep = augment.hint_subset(rng, len(d), len(hints[0]), conf.min_hints)
            hints = [[row[j] for j in picked] for row, picked in zip(hints, keep)]
            index = torch.from_numpy(keep)
            matches = torch.gather(matches, 1, index)
            offsets = torch.gather(offsets, 1, index[..., None].expand(-1, -1, 2))
        if not by_people:
            hints = augment.omit(hints, rng, conf.omit_color, conf.omit_relation)
        hints = augment.rephrase(hints, rng, conf.phrasing_share)
        loss = batch_loss(
            model,
            trained,
            to_device(text(hints), conf.device),
            to_device(object_batch(train, rows, rotation), conf.device),
            matches.to(conf.device),
            pose.to(conf.device),
            offsets.to(conf.device),
        )
        return optimizer_step(optimizer, loss, schedule)

    return fit(
        "fine",
        conf,
        model,
        epoch_batches,
        step,
        lambda: evaluate(model, val, text, conf),
        score=lambda m: -m["mean_error_m"],
        describe=lambda m: (
            f"error mean {m['mean_error_m']:.2f} m, median "
            f"{m['median_error_m']:.2f} m, within 5 m {m['within_5m']:.3f}"
        ),
        out=out,
        rank=run.rank,
        world=run.world,
        extra=run_extra(run.vocabulary, train, pointnet, out),
    )

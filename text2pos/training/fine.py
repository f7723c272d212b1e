"""``text2pos train fine``: position refinement inside the ground-truth cell.

Each sample is a description and its ground-truth cell, cut to ``max_instances`` instances:
the hinted instances first, then others (random while training, in order for validation).
The matcher learns the hint-to-instance assignment (SuperGlue's loss) and the translation
from each matched instance's centre to the position (MSE); the regressor learns the
position (MSE). Validation: localization error in metres with the ground-truth cell.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from text2pos import config as config_module
from text2pos.config import FineConfig
from text2pos.models.fine import FineModel, matching_loss
from text2pos.training import distributed
from text2pos.training.checkpoint import save_checkpoint
from text2pos.training.coarse import to_device
from text2pos.training.data import (
    SplitData,
    TextInputs,
    description_hints,
    object_batch,
    standardize_sentences,
    training_inputs,
)


def fine_samples(
    split: SplitData, descriptions: np.ndarray, max_instances: int, rng: np.random.Generator | None
):
    """Object rows per description (hinted instances first), ground-truth matches (B, H)
    as positions in those rows (-1: unmatched), poses in the cell frame (B, 2)."""
    rows, matches = [], []
    for d in descriptions:
        c = split.desc_cell[d]
        start, stop = split.cell_offsets[c], split.cell_offsets[c + 1]
        hinted = [int(j) for j in dict.fromkeys(split.desc_hint_cell_object[d].tolist()) if j >= 0]
        others = [j for j in range(stop - start) if j not in hinted]
        if rng is not None:
            others = list(rng.permutation(others))
        chosen = (hinted + others)[:max_instances]
        position = {j: i for i, j in enumerate(chosen)}
        rows.append(start + np.asarray(chosen, dtype=np.int64))
        matches.append(
            [position.get(int(j), -1) if j >= 0 else -1 for j in split.desc_hint_cell_object[d]]
        )
    corner = (
        split.cell_center_w[split.desc_cell[descriptions]]
        - split.cell_size[split.desc_cell[descriptions], None] / 2
    )
    pose = (split.desc_pose_w[descriptions] - corner) / split.cell_size[
        split.desc_cell[descriptions], None
    ]
    return rows, torch.tensor(matches, dtype=torch.long), torch.from_numpy(pose.astype(np.float32))


def fine_loss(
    kind: str,
    out: dict[str, torch.Tensor],
    matches: torch.Tensor,
    pose: torch.Tensor,
    offsets: torch.Tensor,
    object_mask: torch.Tensor,
    offset_weight: float,
) -> torch.Tensor:
    """Regressor: squared error of the position. Matcher: SuperGlue's matching loss plus the
    squared error of the translations of the hints with a ground-truth match.

    matches (B, H); pose (B, 2) and offsets (B, H, 2) (pose minus matched centre) in the
    cell frame; object_mask (B, N)."""
    if kind == "regressor":
        return ((out["position"] - pose) ** 2).sum(-1).mean()
    hint_mask = torch.ones_like(matches, dtype=torch.bool)
    loss = matching_loss(out["log_assignment"], matches, hint_mask, object_mask)
    matched = matches >= 0
    if matched.any():
        loss = loss + offset_weight * ((out["translation"] - offsets) ** 2).sum(-1)[matched].mean()
    return loss


@torch.no_grad()
def evaluate(
    model: FineModel, split: SplitData, text: TextInputs, conf: FineConfig, batch: int = 256
) -> dict:
    """Localization error (metres) in the ground-truth cell, and for the matcher the
    precision and recall of its hint-to-instance matches."""
    model.eval()
    errors, tp, predicted, actual = [], 0, 0, 0
    for i in range(0, split.num_descriptions, batch):
        d = np.arange(i, min(i + batch, split.num_descriptions))
        rows, matches, pose = fine_samples(split, d, conf.model.max_instances, None)
        hints, _ = description_hints(split, d)
        out = model(
            to_device(text(hints), conf.device), to_device(object_batch(split, rows), conf.device)
        )
        size = torch.from_numpy(split.cell_size[split.desc_cell[d]].astype(np.float32))
        errors.append(((out["position"].cpu() - pose).norm(dim=-1) * size).numpy())
        if "matches" in out:
            m = out["matches"].cpu()
            tp += int(((m == matches) & (m >= 0)).sum())
            predicted += int((m >= 0).sum())
            actual += int((matches >= 0).sum())
    errors = np.concatenate(errors)
    metrics = {
        "mean_error_m": float(errors.mean()),
        "median_error_m": float(np.median(errors)),
        **{f"within_{e}m": float((errors < e).mean()) for e in (2, 5, 10)},
    }
    if predicted or actual:
        metrics["match_precision"] = tp / max(predicted, 1)
        metrics["match_recall"] = tp / max(actual, 1)
    return metrics


def main(conf: FineConfig, data: Path, pointnet: Path, out: Path) -> Path:
    """Train and write ``out/fine.pt``; returns its path."""
    data, out = Path(data), Path(out)
    rank, world = distributed.setup(conf.device)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(conf.seed)
    rng = np.random.default_rng([conf.seed, rank])
    train, val, vocabulary, text = training_inputs(
        data, pointnet, conf.model.text_encoder, out, conf.device, rank
    )
    model = FineModel(conf.model, len(vocabulary), train.features.shape[-1]).to(conf.device)
    standardize_sentences(model.text, text, train)
    trained = distributed.wrap(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    rotations = train.features.shape[0]
    best, best_state, history = np.inf, None, []
    start = time.perf_counter()
    for epoch in range(conf.epochs):
        model.train()
        order = np.random.default_rng([conf.seed, epoch]).permutation(train.num_descriptions)
        epoch_batches = [
            order[i : i + conf.batch_size] for i in range(0, len(order), conf.batch_size)
        ]
        epoch_batches = distributed.shard(epoch_batches, rank, world)
        bar = tqdm(
            epoch_batches,
            desc=f"fine epoch {epoch + 1}/{conf.epochs}",
            unit="batch",
            disable=rank != 0,
        )
        losses = []
        for d in bar:
            rows, matches, pose = fine_samples(train, d, conf.model.max_instances, rng)
            rotation = rng.integers(rotations, size=len(d)) if conf.augment else None
            hints, _ = description_hints(train, d)
            cells = object_batch(train, rows, rotation)
            result = trained(to_device(text(hints), conf.device), to_device(cells, conf.device))
            offsets = torch.from_numpy(train.desc_best_offset_center[d]).to(conf.device)
            loss = fine_loss(
                conf.model.kind,
                result,
                matches.to(conf.device),
                pose.to(conf.device),
                offsets,
                cells["mask"].to(conf.device),
                conf.offset_weight,
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
        metrics = evaluate(model, val, text, conf)
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "val": metrics})
        if rank == 0:
            tqdm.write(
                f"epoch {epoch + 1}: loss {np.mean(losses):.4f}, val error mean "
                f"{metrics['mean_error_m']:.2f} m, median {metrics['median_error_m']:.2f} m, "
                f"within 5 m {metrics['within_5m']:.3f}"
            )
        if metrics["mean_error_m"] < best:
            best, best_metrics = metrics["mean_error_m"], metrics
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    metrics = {
        "world_size": world,
        "ranks_identical": distributed.same_weights(model),
        "val": best_metrics,
        "history": history,
        "train_seconds": time.perf_counter() - start,
    }
    path = out / "fine.pt"
    if rank == 0:
        config_module.save(conf, out / "fine_config.json")
        extra = {"vocabulary": vocabulary, "feature_dim": int(train.features.shape[-1])}
        save_checkpoint(
            path, "fine", best_state, config_module.to_dict(conf), extra=extra, metrics=metrics
        )
    distributed.barrier()
    distributed.teardown()
    return path

"""``text2pos train coarse``: the text-to-cell retrieval model.

Each training pair is a description and its ground-truth cell. Batches are random, or, for a
``hard_negatives`` share of them, the descriptions around one random position (so the
batch's cells are neighbours and look alike). Validation: recall@k of the ground-truth cell
among all validation cells; the best epoch by the mean of recall@1/5/10 is kept.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree
from tqdm import tqdm

from text2pos import config as config_module
from text2pos.config import CoarseConfig
from text2pos.models.coarse import CoarseModel, info_nce_loss, ranking_loss
from text2pos.training import distributed
from text2pos.training.checkpoint import save_checkpoint
from text2pos.training.data import (
    SplitData,
    TextInputs,
    cell_batch,
    description_hints,
    standardize_sentences,
    training_inputs,
)

RECALL_AT = (1, 5, 10)


def to_device(batch: dict[str, torch.Tensor], device: str) -> dict[str, torch.Tensor]:
    return {k: v.to(device) for k, v in batch.items()}


def batches(split: SplitData, conf: CoarseConfig, rng: np.random.Generator) -> list[np.ndarray]:
    """Description indices of each batch of one epoch."""
    order = rng.permutation(split.num_descriptions)
    out = [order[i : i + conf.batch_size] for i in range(0, len(order), conf.batch_size)]
    if conf.hard_negatives > 0:
        tree = cKDTree(
            np.column_stack([split.desc_pose_w, split.cell_scene[split.desc_cell] * 1e7])
        )
        for i in range(len(out)):
            if rng.random() < conf.hard_negatives:
                anchor = tree.data[rng.integers(split.num_descriptions)]
                _, near = tree.query(anchor, k=min(conf.batch_size, split.num_descriptions))
                out[i] = np.atleast_1d(near)
    return out


@torch.no_grad()
def embed_split(
    model: CoarseModel, split: SplitData, text: TextInputs, device: str, batch: int = 256
):
    """Unit embeddings of every cell (C, D) and every description (D, D') of a split."""
    model.eval()
    cells = [
        model.encode_cells(
            to_device(cell_batch(split, np.arange(i, min(i + batch, split.num_cells))), device)
        ).cpu()
        for i in range(0, split.num_cells, batch)
    ]
    descriptions = []
    for i in range(0, split.num_descriptions, batch):
        hints, _ = description_hints(split, np.arange(i, min(i + batch, split.num_descriptions)))
        descriptions.append(model.encode_text(to_device(text(hints), device)).cpu())
    return torch.cat(cells), torch.cat(descriptions)


def retrieval_recall(
    cells: torch.Tensor, descriptions: torch.Tensor, truth: np.ndarray
) -> dict[str, float]:
    """Share of descriptions whose ground-truth cell is among the k most similar cells."""
    k = min(max(RECALL_AT), len(cells))
    top = (descriptions @ cells.T).topk(k, dim=-1).indices.numpy()
    hit = top == truth[:, None]
    return {str(r): float(hit[:, :r].any(1).mean()) for r in RECALL_AT}


def main(conf: CoarseConfig, data: Path, pointnet: Path, out: Path) -> Path:
    """Train and write ``out/coarse.pt``; returns its path."""
    data, out = Path(data), Path(out)
    rank, world = distributed.setup(conf.device)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(conf.seed)
    rng = np.random.default_rng([conf.seed, rank])
    train, val, vocabulary, text = training_inputs(
        data, pointnet, conf.model.text_encoder, out, conf.device, rank
    )
    model = CoarseModel(conf.model, len(vocabulary), train.features.shape[-1]).to(conf.device)
    standardize_sentences(model.text, text, train)
    model.log_temperature.requires_grad_(conf.loss == "infonce")  # DDP: no unused parameters
    trained = distributed.wrap(model)
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=conf.lr)
    rotations = train.features.shape[0]
    best, best_state, history = -1.0, None, []
    start = time.perf_counter()
    for epoch in range(conf.epochs):
        model.train()
        epoch_batches = distributed.shard(
            batches(train, conf, np.random.default_rng([conf.seed, epoch])), rank, world
        )
        bar = tqdm(
            epoch_batches,
            desc=f"coarse epoch {epoch + 1}/{conf.epochs}",
            unit="batch",
            disable=rank != 0,
        )
        losses = []
        for descriptions in bar:
            cells = train.desc_cell[descriptions]
            b = len(descriptions)
            flip_x = rng.random(b) < 0.5 if conf.augment else None
            flip_y = rng.random(b) < 0.5 if conf.augment else None
            rotation = rng.integers(rotations, size=b) if conf.augment else None
            hints, _ = description_hints(
                train, descriptions, flip_x, flip_y, rng if conf.augment else None
            )
            cell_inputs = cell_batch(train, cells, rotation, flip_x, flip_y)
            text_emb, cell_emb = trained(
                to_device(text(hints), conf.device), to_device(cell_inputs, conf.device)
            )
            same = torch.from_numpy(cells[:, None] == cells[None, :]).to(conf.device)
            if conf.loss == "ranking":
                loss = ranking_loss(text_emb, cell_emb, same, conf.margin)
            else:
                loss = info_nce_loss(text_emb, cell_emb, same, model.temperature(conf.temperature))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
        cells_emb, desc_emb = embed_split(model, val, text, conf.device)
        recall = retrieval_recall(cells_emb, desc_emb, val.desc_cell)
        score = float(np.mean(list(recall.values())))
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "val_recall": recall})
        if rank == 0:
            tqdm.write(
                f"epoch {epoch + 1}: loss {np.mean(losses):.4f}, val retrieval recall@1/5/10 "
                + "/".join(f"{recall[str(k)]:.3f}" for k in RECALL_AT)
            )
        if score > best:
            best, best_recall = score, recall
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    metrics = {
        "world_size": world,
        "ranks_identical": distributed.same_weights(model),
        "val_recall": best_recall,
        "history": history,
        "train_seconds": time.perf_counter() - start,
        "train_descriptions": train.num_descriptions,
        "val_descriptions": val.num_descriptions,
        "val_cells": val.num_cells,
    }
    path = out / "coarse.pt"
    if rank == 0:
        config_module.save(conf, out / "coarse_config.json")
        save_checkpoint(
            path,
            "coarse",
            best_state,
            config_module.to_dict(conf),
            extra={"vocabulary": vocabulary, "feature_dim": int(train.features.shape[-1])},
            metrics=metrics,
        )
    distributed.barrier()
    distributed.teardown()
    return path

"""``text2pos train pointnet``: pretrain PointNet++ on classifying the dataset's objects.

As in the paper, the training set is every object of every database cell of the training
scenes (the same instance appears once per cell it is in), and accuracy is measured on the
validation scenes' objects. Epochs draw ``max_objects`` class-balanced objects and rotate
them randomly about z. The best epoch on validation accuracy is kept.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from text2pos import config as config_module
from text2pos.config import PretrainConfig
from text2pos.dataset.schema import Scene
from text2pos.errors import InputError
from text2pos.labels import CLASS_NAMES
from text2pos.models.pointnet2 import ObjectClassifier
from text2pos.training.checkpoint import save_checkpoint
from text2pos.training.objects import scene_objects, split_scenes


def rotate_z(points: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate the xyz of points (B, N, 6) about z by angle (B,) radians."""
    c, s = torch.cos(angle)[:, None], torch.sin(angle)[:, None]
    x, y = points[..., 0], points[..., 1]
    return torch.cat([torch.stack([c * x - s * y, s * x + c * y], -1), points[..., 2:]], -1)


def load_split_objects(data: Path, split: str, num_points: int, seed: int) -> dict[str, np.ndarray]:
    scenes = split_scenes(data, split)
    if not scenes:
        raise InputError(f"{data}: the {split} split has no scenes")
    parts = [
        scene_objects(Scene(data, s), num_points, seed)
        for s in tqdm(scenes, desc=f"{split} objects", unit="scene")
    ]
    return {k: np.concatenate([p[k] for p in parts]) for k in ("points", "log_size", "class_index")}


@torch.no_grad()
def accuracy(
    model: ObjectClassifier, objects: dict[str, np.ndarray], device: str, batch: int = 256
) -> dict:
    model.eval()
    predicted = []
    for i in range(0, len(objects["points"]), batch):
        points = torch.from_numpy(objects["points"][i : i + batch]).to(device)
        size = torch.from_numpy(objects["log_size"][i : i + batch]).to(device)
        predicted.append(model(points, size).argmax(-1).cpu().numpy())
    predicted = np.concatenate(predicted)
    truth = objects["class_index"]
    per_class = {
        CLASS_NAMES[c]: float((predicted[truth == c] == c).mean()) for c in np.unique(truth)
    }
    return {
        "accuracy": float((predicted == truth).mean()),
        "mean_class_accuracy": float(np.mean(list(per_class.values()))),
        "per_class": per_class,
    }


def main(conf: PretrainConfig, data: Path, out: Path) -> Path:
    """Pretrain and write ``out/pointnet.pt``; returns its path."""
    data, out = Path(data), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(conf.seed)
    rng = np.random.default_rng(conf.seed)
    train = load_split_objects(data, "train", conf.model.num_points, conf.seed)
    val = load_split_objects(data, "val", conf.model.num_points, conf.seed + 1)
    model = ObjectClassifier(conf.model, len(CLASS_NAMES)).to(conf.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    counts = np.bincount(train["class_index"], minlength=len(CLASS_NAMES)).astype(float)
    weights = np.where(counts > 0, 1.0 / np.maximum(counts, 1), 0.0)[train["class_index"]]
    weights /= weights.sum()
    best, best_state, history = -1.0, None, []
    start = time.perf_counter()
    for epoch in range(conf.epochs):
        model.train()
        picks = rng.choice(len(weights), size=min(conf.max_objects, len(weights)), p=weights)
        bar = tqdm(
            range(0, len(picks), conf.batch_size),
            desc=f"pointnet epoch {epoch + 1}/{conf.epochs}",
            unit="batch",
        )
        losses = []
        for i in bar:
            batch = picks[i : i + conf.batch_size]
            points = torch.from_numpy(train["points"][batch]).to(conf.device)
            points = rotate_z(points, torch.rand(len(batch), device=conf.device) * 2 * np.pi)
            size = torch.from_numpy(train["log_size"][batch]).to(conf.device)
            target = torch.from_numpy(train["class_index"][batch]).to(conf.device)
            loss = torch.nn.functional.cross_entropy(model(points, size), target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
        metrics = accuracy(model, val, conf.device)
        history.append(
            {
                "epoch": epoch + 1,
                "loss": float(np.mean(losses)),
                **{k: metrics[k] for k in ("accuracy", "mean_class_accuracy")},
            }
        )
        tqdm.write(
            f"epoch {epoch + 1}: loss {np.mean(losses):.3f}, val accuracy "
            f"{metrics['accuracy']:.3f}, mean class accuracy {metrics['mean_class_accuracy']:.3f}"
        )
        if metrics["accuracy"] > best:
            best, best_metrics = metrics["accuracy"], metrics
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    resolved = config_module.to_dict(conf)
    config_module.save(conf, out / "pointnet_config.json")
    best_metrics = {
        **best_metrics,
        "history": history,
        "train_seconds": time.perf_counter() - start,
        "train_objects": int(len(weights)),
        "val_objects": int(len(val["class_index"])),
    }
    return save_checkpoint(
        out / "pointnet.pt", "pointnet", best_state, resolved, metrics=best_metrics
    )

"""``text2pos train pointnet``: pretrain PointNet++ on classifying the dataset's objects.

As in the paper, the training set is every object of every database cell of the training
scenes (an instance appears once per cell it is in, each copy sampled on its own), and
accuracy is measured on the distinct objects of the validation scenes' cells. Epochs draw
``max_objects`` class-balanced objects and rotate them randomly about z. The best epoch on
validation accuracy is kept.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from text2pos.config import PretrainConfig
from text2pos.dataset.schema import Scene, read_splits
from text2pos.errors import InputError
from text2pos.inputs.objects import scene_objects
from text2pos.labels import CLASS_NAMES
from text2pos.models.ops import rotate_z
from text2pos.models.pointnet2 import ObjectClassifier
from text2pos.training.loop import fit, optimizer_step, seed_everything


def load_split_objects(
    data: Path, split: str, num_points: int, seed: int, share: bool
) -> dict[str, np.ndarray]:
    """The sampled points (U, num_points, 6), log sizes (U, 3) and classes (U,) of the cell
    objects of a split: each distinct object once (``share``), or each cell's copy."""
    scenes = read_splits(data).get(split, [])
    if not scenes:
        raise InputError(f"{data}: the {split} split has no scenes")
    parts = []
    for s in tqdm(scenes, desc=f"{split} objects", unit="scene"):
        objects = scene_objects(Scene(data, s), num_points, seed, share)
        _, first = np.unique(objects["distinct"], return_index=True)  # a row of each
        parts.append(
            {
                "points": objects["points"],
                "log_size": objects["log_size"][first],
                "class_index": objects["class_index"][first],
            }
        )
    return {k: np.concatenate([p[k] for p in parts]) for k in ("points", "log_size", "class_index")}


@torch.no_grad()
def accuracy(
    model: ObjectClassifier, objects: dict[str, np.ndarray], device: str, batch: int = 64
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
    rng = seed_everything(conf.seed)
    train = load_split_objects(data, "train", conf.model.num_points, conf.seed, share=False)
    val = load_split_objects(data, "val", conf.model.num_points, conf.seed + 1, share=True)
    model = ObjectClassifier(conf.model, len(CLASS_NAMES)).to(conf.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    counts = np.bincount(train["class_index"], minlength=len(CLASS_NAMES)).astype(float)
    weights = np.where(counts > 0, 1.0 / np.maximum(counts, 1), 0.0)[train["class_index"]]
    weights /= weights.sum()

    def epoch_batches(epoch: int) -> list[np.ndarray]:
        """``max_objects`` class-balanced objects."""
        picks = np.random.default_rng([conf.seed, epoch]).choice(
            len(weights), size=min(conf.max_objects, len(weights)), p=weights
        )
        return [picks[i : i + conf.batch_size] for i in range(0, len(picks), conf.batch_size)]

    def step(batch: np.ndarray) -> torch.Tensor:
        points = torch.from_numpy(train["points"][batch])
        points = rotate_z(points, torch.from_numpy(rng.uniform(0, 2 * np.pi, len(batch))).float())
        size = torch.from_numpy(train["log_size"][batch]).to(conf.device)
        target = torch.from_numpy(train["class_index"][batch]).to(conf.device)
        logits = model(points.to(conf.device), size)
        return optimizer_step(optimizer, torch.nn.functional.cross_entropy(logits, target))

    return fit(
        "pointnet",
        conf,
        model,
        epoch_batches,
        step,
        lambda: accuracy(model, val, conf.device),
        score=lambda m: m["accuracy"],
        describe=lambda m: (
            f"accuracy {m['accuracy']:.3f}, mean class accuracy {m['mean_class_accuracy']:.3f}"
        ),
        out=out,
        rank=0,
        world=1,
        extra={"train_objects": int(len(weights)), "val_objects": int(len(val["class_index"]))},
    )

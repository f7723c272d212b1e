"""Training cost per epoch and peak memory of each model and preset.

    python benchmarks/train.py [--descriptions 25463] [--steps 30] [--device cpu]
                               [--out benchmarks/results/train.json]

Each model trains for ``--steps`` steps on random inputs of its real shapes (a PointNet++
batch of objects of 256 points; a coarse batch of 64 descriptions of 6 hints and cells of
16 instances with cached features; a fine batch of 32), through the training code's own loss
functions, in a fresh process, after 3 warm-up steps. Seconds per epoch = seconds per step
x steps per epoch (``max_objects`` objects for PointNet++, all training descriptions for
coarse and fine; the default is the ``full`` synthetic city's train split).
"""

from __future__ import annotations

import argparse
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch
from common import machine, write_results

from text2pos import config
from text2pos.labels import CLASS_NAMES
from text2pos.training.loop import optimizer_step


def _pointnet(preset: str, steps: int, device: str) -> dict:
    from text2pos.models.pointnet2 import ObjectClassifier

    conf = config.PRETRAIN_PRESETS[preset]
    model = ObjectClassifier(conf.model, len(CLASS_NAMES)).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    points = torch.rand(conf.batch_size, conf.model.num_points, 6, device=device)
    size = torch.rand(conf.batch_size, 3, device=device)
    target = torch.randint(len(CLASS_NAMES), (conf.batch_size,), device=device)

    def step():
        loss = torch.nn.functional.cross_entropy(model(points, size), target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    seconds = _time(step, steps, device)
    return {"seconds_per_step": seconds, "steps_per_epoch": conf.max_objects // conf.batch_size}


def _cells(b: int, n: int, device: str) -> dict[str, torch.Tensor]:
    cells = {
        "features": torch.randn(b, n, 256),
        "rgb": torch.rand(b, n, 3),
        "center": torch.rand(b, n, 3),
        "log_size": torch.randn(b, n, 3),
        "log_count": torch.rand(b, n) * 6,
        "mask": torch.ones(b, n, dtype=torch.bool),
    }
    return {k: v.to(device) for k, v in cells.items()}


def _text(text_encoder: str, b: int, sentence_dim: int, device: str) -> dict[str, torch.Tensor]:
    if text_encoder == "lstm":
        return {"tokens": torch.randint(1, 60, (b, 6, 10), device=device)}
    return {"hint_embeddings": torch.randn(b, 6, sentence_dim, device=device)}


def _coarse(preset: str, steps: int, device: str, descriptions: int) -> dict:
    from text2pos.models.coarse import CoarseModel
    from text2pos.training.coarse import batch_loss

    conf = config.COARSE_PRESETS[preset]
    model = CoarseModel(conf.model, 60, 256).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    b = conf.batch_size
    cells, same = _cells(b, 16, device), np.eye(b, dtype=bool)
    text = _text(conf.model.text_encoder, b, conf.model.sentence_dim, device)
    seconds = _time(
        lambda: optimizer_step(optimizer, batch_loss(model, model, text, cells, same)),
        steps,
        device,
    )
    return {"seconds_per_step": seconds, "steps_per_epoch": -(-descriptions // b)}


def _fine(preset: str, steps: int, device: str, descriptions: int) -> dict:
    from text2pos.models.fine import FineModel
    from text2pos.training.fine import batch_loss

    conf = config.FINE_PRESETS[preset]
    model = FineModel(conf.model, 60, 256).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=conf.lr)
    b, n = conf.batch_size, conf.model.max_instances
    cells = _cells(b, n, device)
    text = _text(conf.model.text_encoder, b, conf.model.sentence_dim, device)
    matches = torch.randint(-1, n, (b, 6), device=device)
    pose, offsets = torch.rand(b, 2, device=device), torch.randn(b, 6, 2, device=device) * 0.1
    seconds = _time(
        lambda: optimizer_step(
            optimizer, batch_loss(model, model, text, cells, matches, pose, offsets)
        ),
        steps,
        device,
    )
    return {"seconds_per_step": seconds, "steps_per_epoch": -(-descriptions // b)}


def _time(step, steps: int, device: str) -> float:
    for _ in range(3):
        step()
    if device == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    if device == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - start) / steps


def _run(kind: str, preset: str, steps: int, device: str, descriptions: int) -> dict:
    torch.manual_seed(0)
    if kind == "pointnet":
        result = _pointnet(preset, steps, device)
    elif kind == "coarse":
        result = _coarse(preset, steps, device, descriptions)
    else:
        result = _fine(preset, steps, device, descriptions)
    result["seconds_per_epoch"] = result["seconds_per_step"] * result["steps_per_epoch"]
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--descriptions", type=int, default=25463, help="training descriptions per epoch"
    )
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default="benchmarks/results/train.json")
    args = parser.parse_args()
    results = {
        **machine(args.device),
        "runs": {},
    }
    print("| model | preset | s/step | steps/epoch | s/epoch | peak RSS MB |")
    print("|---|---|---|---|---|---|")
    for kind in ("pointnet", "coarse", "fine"):
        for preset in ("paper", "best"):
            with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                r = pool.submit(
                    _run, kind, preset, args.steps, args.device, args.descriptions
                ).result()
            results["runs"][f"{kind}/{preset}"] = r
            print(
                f"| {kind} | {preset} | {r['seconds_per_step']:.3f} | {r['steps_per_epoch']} "
                f"| {r['seconds_per_epoch']:.0f} | {r['peak_rss_mb']:.0f} |"
            )
    write_results(results, Path(args.out))


if __name__ == "__main__":
    main()

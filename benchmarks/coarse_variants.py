"""The comparison that chose the ``best`` coarse preset: a few epochs of each variant,
validation retrieval recall of the ground-truth cell.

    python benchmarks/coarse_variants.py --data DATA --pointnet RUN/pointnet.pt
        [--epochs 3] [--variants NAME ...] [--out benchmarks/results/coarse_variants]

Each variant is the ``paper`` preset with the changes listed in ``VARIANTS``; runs are
written to ``OUT/<variant>/coarse.pt`` and the table to ``OUT/coarse_variants.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from common import machine, write_results

from text2pos import config
from text2pos.training import coarse

PAPER = config.COARSE_PRESETS["paper"]
INFONCE = {"loss": "infonce", "initial_temperature": 0.2, "temperature_floor": 0.05}
# Overrides of the paper preset (config.replace merges them into its fields).
VARIANTS: dict[str, dict] = {
    "paper": {},
    "infonce": {"model": INFONCE},
    "minilm_size_infonce": {
        "model": {"text_encoder": "sentence", "size_embedding": True, **INFONCE}
    },
    "minilm_size_ranking": {"model": {"text_encoder": "sentence", "size_embedding": True}},
    "size_hard_negatives_ranking": {"model": {"size_embedding": True}, "hard_negatives": 0.25},
    "transformer_size_infonce": {
        "model": {"cell_encoder": "transformer", "size_embedding": True, **INFONCE}
    },
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", required=True)
    parser.add_argument("--pointnet", required=True)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    parser.add_argument("--out", default="benchmarks/results/coarse_variants")
    args = parser.parse_args()
    out = Path(args.out)
    results = {}
    for name in args.variants:
        conf = config.replace(PAPER, epochs=args.epochs, **VARIANTS[name])
        path = coarse.main(conf, Path(args.data), Path(args.pointnet), out / name)
        metrics = torch.load(path, weights_only=True)["metrics"]
        results[name] = {
            "val_recall_last_epoch": metrics["history"][-1]["val"]["recall"],
            "train_seconds": metrics["train_seconds"],
        }
    print(f"| variant ({args.epochs} epochs) | R@1 | R@5 | R@10 | train s |\n|---|---|---|---|---|")
    for name, r in results.items():
        recall = r["val_recall_last_epoch"]
        print(
            f"| {name} | {recall['1']:.3f} | {recall['5']:.3f} | {recall['10']:.3f} "
            f"| {r['train_seconds']:.0f} |"
        )
    write_results({**machine(), "variants": results}, out / "coarse_variants.json")


if __name__ == "__main__":
    main()

"""Time and test recall of the demo chain under other schedules: how the demo's city and
epochs were chosen (README, "Set up").

Each variant: the small city with a training district of the given length (its validation
and test districts do not change), the dataset, PointNet++ pretraining (paper preset, 2
cached rotations), coarse and fine training (best presets) and the evaluation on the test
split. Stage times are wall seconds on this machine; run it with nothing else running.
Synth and prepare run once per city length (the later variants on a city reuse it).

    python benchmarks/demo_schedules.py --out /tmp/demo_schedules
    python benchmarks/demo_schedules.py --variant 1400:3:3000:18:10:0.001
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from common import machine, write_results

from text2pos import config, demo
from text2pos.config import EvaluateConfig
from text2pos.dataset import prepare
from text2pos.evaluation import evaluate
from text2pos.inputs.database import load_split
from text2pos.synth import generate
from text2pos.training import coarse, fine, pretrain

# train_length_m : pretrain epochs : pretrain objects : coarse epochs : fine epochs : coarse lr
VARIANTS = [
    "700:4:4000:40:24:0.001",  # the demo before 2026-12-15
    "700:3:3000:24:16:0.001",
    "1400:4:4000:20:16:0.001",
    "1400:3:3000:14:12:0.001",
    "1400:3:3000:14:12:0.002",
    "1400:3:3000:18:10:0.001",  # the demo now
    "2100:3:3000:12:10:0.001",
]


def run_variant(spec: str, out: Path) -> dict:
    length, p_epochs, p_objects, c_epochs, f_epochs, lr = spec.split(":")
    times: dict[str, float] = {}
    start = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal start
        now = time.perf_counter()
        times[stage] = round(now - start, 1)
        start = now

    base = out / f"city_{length}"
    city_conf = config.replace(config.SYNTH_PRESETS["small"], train_length_m=float(length))
    city = generate.main(city_conf, base / "city")
    lap("synth")
    data = prepare.main(config.PrepareConfig(), city, base / "data", workers=2)
    lap("prepare")
    run = base / f"run_{spec.replace(':', '_')}"
    pretrain_conf = config.replace(
        demo.DEMO_PRETRAIN, epochs=int(p_epochs), max_objects=int(p_objects)
    )
    pointnet = pretrain.main(pretrain_conf, data, run)
    lap("pretrain")
    for split in ("train", "val", "test"):
        load_split(data, split, pointnet)
    lap("features")
    coarse_conf = config.replace(demo.DEMO_COARSE, epochs=int(c_epochs), lr=float(lr))
    coarse_path = coarse.main(coarse_conf, data, pointnet, run)
    lap("coarse")
    fine_path = fine.main(config.replace(demo.DEMO_FINE, epochs=int(f_epochs)), data, pointnet, run)
    lap("fine")
    summaries = evaluate.main(EvaluateConfig(), data, coarse_path, fine_path, "test", run / "eval")
    lap("evaluate")
    recall = json.loads(summaries.read_text())["recall"]["fine"]
    return {
        "seconds": times,
        # synth and prepare depend on the city only, and are skipped once it is there
        "train_evaluate_seconds": round(
            sum(v for k, v in times.items() if k not in ("synth", "prepare")), 1
        ),
        "fine_recall_within_5m": {k: recall[k]["5"] for k in recall},
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="benchmarks/results/demo_schedules")
    parser.add_argument("--variant", action="append", help="LENGTH:PE:PO:CE:FE:LR (repeatable)")
    args = parser.parse_args()
    out = Path(args.out)
    results = {spec: run_variant(spec, out) for spec in args.variant or VARIANTS}
    print("| variant | seconds (pretrain..evaluate) | test recall k=1/5/10 within 5 m |")
    print("|---|---|---|")
    for spec, r in results.items():
        recall = "/".join(f"{r['fine_recall_within_5m'][k]:.2f}" for k in ("1", "5", "10"))
        print(f"| {spec} | {r['train_evaluate_seconds']:.0f} | {recall} |")
    write_results({**machine(), "variants": results}, out / "demo_schedules.json")


if __name__ == "__main__":
    main()

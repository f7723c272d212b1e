"""The paper's inference-time ablations on a text2pos city: the number of hints per description and
the stride of the cell database.

    python benchmarks/ablations.py --city CITY --coarse RUN/coarse.pt --fine RUN/fine.pt
        [--split test] [--hints 4 6 10 12] [--strides 3 5 10 15 20] [--workers 2]
        [--out benchmarks/results/ablations]

For each value the split's scenes are prepared again from the city (everything else as the
default dataset) and the trained models are evaluated on them: the models are not
retrained, as in the paper. Fewer or more hints change only the descriptions (the cell
features are reused); another stride changes the cells. Prints a recall table per ablation
and writes ``OUT/ablations.json`` and ``OUT/ablations.png`` (recall against each value).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from common import machine, write_results

from text2pos import config
from text2pos.dataset import prepare
from text2pos.evaluation import evaluate
from text2pos.evaluation.plots import ablation_curves
from text2pos.evaluation.report import recall_table


def run(city: Path, split: str, overrides: dict, args, name: str) -> dict:
    scenes = json.loads((city / "splits.json").read_text())[split]
    conf = config.replace(config.PrepareConfig(), splits={split: scenes}, **overrides)
    out = Path(args.out) / name
    start = time.perf_counter()
    data = prepare.main(conf, city, out / "data", workers=args.workers)
    summaries = evaluate.main(
        config.EvaluateConfig(), data, Path(args.coarse), Path(args.fine), split, out / "eval"
    )
    result = json.loads(summaries.read_text())
    return {
        "num_queries": result["num_queries"],
        "num_cells": result["num_cells"],
        "fine": result["recall"]["fine"],
        "seconds": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--city", required=True, help="the city folder (KITTI-360 layout)")
    parser.add_argument("--coarse", required=True)
    parser.add_argument("--fine", required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--hints", type=int, nargs="*", default=[4, 6, 10, 12])
    parser.add_argument("--strides", type=float, nargs="*", default=[3.0, 5.0, 10.0, 15.0, 20.0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/results/ablations")
    args = parser.parse_args()
    city = Path(args.city)
    results: dict[str, dict] = {"hints": {}, "stride_m": {}}
    for n in args.hints:
        results["hints"][str(n)] = run(city, args.split, {"num_hints": n}, args, f"hints_{n}")
    for stride in args.strides:
        results["stride_m"][f"{stride:g}"] = run(
            city, args.split, {"cell_stride_m": stride}, args, f"stride_{stride:g}"
        )
    for ablation, rows in results.items():
        if rows:
            print(f"\n## fine recall by {ablation} ({args.split} split)\n")
            print(recall_table({f"{ablation} {k}": v["fine"] for k, v in rows.items()}))
            print("cells: " + ", ".join(f"{k}: {v['num_cells']}" for k, v in rows.items()))
    write_results({**machine(), **results}, Path(args.out) / "ablations.json")
    print(f"wrote {ablation_curves(results, Path(args.out) / 'ablations.png')}")


if __name__ == "__main__":
    main()

"""Which design reads people's words best (issue: descriptions in people's own words).

Designs, each trained on the same city with the demo's schedule (the `best` presets, fewer
epochs) and the same PointNet++:

- ``reader``: the models are trained on the template; at inference the reader turns a
  description into template hints (``Hint.canonical``).
- ``reader+omit``: the same, trained with a fifth of the hints' colours and a tenth of
  their directions left out, as people leave them out (``omit_color=0.2``,
  ``omit_relation=0.1``): the reader's hints then look like training hints.
- ``raw``: the models are trained on descriptions rewritten by the training phrasing
  generator (``phrasing_share=1``) and read the raw sentences (one per hint) at inference.
- ``both``: trained on a half-and-half mix of template and training phrasings, with the
  omissions; evaluated on the reader's hints and on the raw sentences.

Each is evaluated on the split's template descriptions and on the same descriptions
rewritten by the *held-out* generator (never used for training or tuning), given to the
models through the reader or raw. Fine-stage localization recall, the pipeline's answer.

    python benchmarks/phrasing_designs.py --out /tmp/designs            # the small city
    python benchmarks/phrasing_designs.py --data DATA --pointnet RUN/pointnet.pt --out OUT
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from common import machine, write_results

from text2pos import config, demo
from text2pos.config import EvaluateConfig
from text2pos.dataset import prepare
from text2pos.evaluation.evaluate import free_phrasing, held_out_phrasings, predict
from text2pos.localize import Localizer
from text2pos.metrics import recall_at
from text2pos.synth import generate
from text2pos.training import coarse, fine, pretrain

OMIT = {"omit_color": 0.2, "omit_relation": 0.1}  # the `best` presets'
NO_OMIT = {"omit_color": 0.0, "omit_relation": 0.0}
DESIGNS: dict[str, dict] = {
    "reader": NO_OMIT,
    "reader+omit": OMIT,
    "raw": {"phrasing_share": 1.0, **NO_OMIT},
    "both": {"phrasing_share": 0.5, **OMIT},
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="benchmarks/results/phrasing_designs")
    parser.add_argument("--data", help="a prepared dataset (default: the small city, built)")
    parser.add_argument("--pointnet", help="its PointNet++ checkpoint (default: trained)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--coarse-epochs", type=int, default=demo.DEMO_COARSE.epochs)
    parser.add_argument("--fine-epochs", type=int, default=demo.DEMO_FINE.epochs)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--design", action="append", choices=sorted(DESIGNS))
    args = parser.parse_args()
    out = Path(args.out)
    data = Path(args.data) if args.data else None
    if data is None:
        city = generate.main(config.SYNTH_PRESETS["small"], out / "city")
        data = prepare.main(config.PrepareConfig(), city, out / "data", workers=2)
    pointnet = Path(args.pointnet) if args.pointnet else None
    if pointnet is None:
        pointnet = pretrain.main(demo.DEMO_PRETRAIN, data, out / "pointnet")
    conf = EvaluateConfig(seed=args.seed)
    results: dict = {}
    for design in args.design or list(DESIGNS):
        settings = DESIGNS[design]
        run = out / f"run_{design}_seed{args.seed}"
        start = time.perf_counter()
        common = {**settings, "seed": args.seed}
        c = config.replace(demo.DEMO_COARSE, epochs=args.coarse_epochs, **common)
        f = config.replace(demo.DEMO_FINE, epochs=args.fine_epochs, **common)
        coarse_path = coarse.main(c, data, pointnet, run)
        fine_path = fine.main(f, data, pointnet, run)
        seconds = time.perf_counter() - start
        localizer = Localizer.load(data, coarse_path, fine_path, split=args.split)
        inputs = {"template": None}
        phrasings = held_out_phrasings(localizer.database, args.seed)
        reader_hints, _, reader = free_phrasing(phrasings)
        if design != "raw":
            inputs["held-out, reader"] = reader_hints
        if settings.get("phrasing_share"):
            inputs["held-out, raw"] = [p.sentences for p in phrasings]
        rows = {}
        for name, hints in inputs.items():
            errors = predict(localizer, conf, hints)["fine_error_m"]
            rows[name] = recall_at(errors, conf.top_k, conf.thresholds_m)
        results[design] = {
            "settings": settings,
            "train_seconds": round(seconds, 1),
            "recall": rows,
            "reader": reader,
        }
    print(f"Fine recall on the {args.split} split, k=1/5/10 within 5 / 10 / 15 m")
    print("| design | text at inference | within 5 m | within 10 m | within 15 m |")
    print("|---|---|---|---|---|")
    for design, r in results.items():
        for name, recall in r["recall"].items():
            cells = [
                "/".join(f"{recall[k][eps]:.2f}" for k in ("1", "5", "10"))
                for eps in ("5", "10", "15")
            ]
            print(f"| {design} | {name} | " + " | ".join(cells) + " |")
    accuracy = next(iter(results.values()))["reader"]["hint_accuracy"]
    print("reader on the held-out phrasings:", {k: round(v, 3) for k, v in accuracy.items()})
    write_results(
        {**machine(), "split": args.split, "seed": args.seed, "designs": results},
        out / f"phrasing_designs_{args.split}_seed{args.seed}.json",
    )


if __name__ == "__main__":
    main()

"""What each part of a hint is worth to the models: fine recall on a split's template hints
with parts of them left out.

A description held out with some of its colours left out (``evaluate --phrasing free``,
the ``*_free_omitted`` rows) holds less than its template, not only other words for it.
This measures how much less, with no reader in between (the hints as the template's words,
``Hint.canonical``): the first hint (the nearest object) without its colour, without its
direction, or left out; the last hint left out; a seeded share of every colour left out
(as the held-out rewriting does); every colour or every direction left out.

    python benchmarks/hint_parts.py --data data_full --coarse RUN/coarse.pt --fine RUN/fine.pt
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from common import machine, models_parser, write_results

from text2pos.config import EvaluateConfig
from text2pos.evaluation.evaluate import described_hints, predict
from text2pos.language.phrasing import HELD_OUT_OMIT_COLOR, Described, canonical
from text2pos.localize import Localizer
from text2pos.metrics import recall_at


def variants(truth: list[list[Described]], share: float, seed: int) -> dict[str, list]:
    """Each variant's hints of every description, in the template's words."""
    rng = np.random.default_rng(seed)
    some = [[(n, None if rng.random() < share else c, r) for n, c, r in h] for h in truth]
    return {
        "all hints": truth,
        "the first without its colour": [[(h[0][0], None, h[0][2]), *h[1:]] for h in truth],
        "the first without its direction": [[(h[0][0], h[0][1], None), *h[1:]] for h in truth],
        "the first left out": [h[1:] for h in truth],
        "the last left out": [h[:-1] for h in truth],
        f"{share:.0%} of the colours left out": some,
        "every colour left out": [[(n, None, r) for n, _, r in h] for h in truth],
        "every direction left out": [[(n, c, None) for n, c, _ in h] for h in truth],
    }


def main() -> None:
    parser = models_parser(__doc__)
    parser.add_argument("--split", default="test")
    parser.add_argument("--share", type=float, default=HELD_OUT_OMIT_COLOR)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/hint_parts.json")
    args = parser.parse_args()
    localizer = Localizer.load(
        Path(args.data), Path(args.coarse), Path(args.fine), split=args.split
    )
    conf = EvaluateConfig(seed=args.seed)
    truth = described_hints(localizer.database)
    results = {}
    print(f"Fine recall on the {args.split} split within 5/10/15 m")
    print("| template hints | k=1 | k=5 | k=10 |\n|---|---|---|---|")
    for name, hints in variants(truth, args.share, args.seed).items():
        errors = predict(localizer, conf, [canonical(h) for h in hints])["fine_error_m"]
        recall = recall_at(errors, conf.top_k, conf.thresholds_m)
        results[name] = recall
        cells = ["/".join(f"{v:.2f}" for v in by_eps.values()) for by_eps in recall.values()]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    write_results(
        {**machine(), **vars(args), "num_queries": len(truth), "recall": results}, Path(args.out)
    )


if __name__ == "__main__":
    main()

"""Which calibration model: the answers' P(within 5 m / 10 m) fitted four ways on the
validation split (as ``text2pos calibrate`` does: template and training phrasings), scored
by the expected calibration error (ECE) of the best and of all top-10 answers on the test
split, in the template and in the held-out phrasing:
- ``text2pos`` (``models.calibration.Calibration``): a model for the best answers and one
  for the others, on the features and their squares;
- ``one model, squares``: one model for all answers, features and squares;
- ``two models, linear`` and ``one model, linear``: the features only.

    python benchmarks/calibration.py --data DATA --coarse RUN/coarse.pt --fine RUN/fine.pt \\
        --out benchmarks/results/calibration
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from common import machine, write_results
from sklearn.linear_model import LogisticRegression

from text2pos.config import CalibrateConfig, EvaluateConfig
from text2pos.evaluation.calibrate import training_phrasings
from text2pos.evaluation.evaluate import free_phrasing, held_out_phrasings, predict
from text2pos.localize import Localizer
from text2pos.metrics import reliability
from text2pos.models.calibration import Calibration

DISTANCES = ("5", "10")


def answered(predictions: dict, hints: list | None) -> tuple[np.ndarray, np.ndarray]:
    keep = slice(None) if hints is None else np.array([h is not None for h in hints])
    return predictions["answer_features"][keep], predictions["fine_error_m"][keep]


def plain_logistic(squares: bool, groups: bool):
    """A fit function of the simpler variants: (features, errors) -> predict(features)."""

    def expand(x):
        return np.concatenate([x, x**2], -1) if squares else x

    def fit(features, errors):
        x = expand(features)
        mean, scale = x.reshape(-1, x.shape[-1]).mean(0), x.reshape(-1, x.shape[-1]).std(0)
        scale = np.where(scale > 1e-9, scale, 1.0)
        parts = [slice(0, 1), slice(1, None)] if groups else [slice(None)]
        models = {}
        for d in DISTANCES:
            for part in parts:
                z = ((x[:, part] - mean) / scale).reshape(-1, x.shape[-1])
                y = (errors[:, part] < float(d)).reshape(-1)
                models[d, part.start] = LogisticRegression(max_iter=5000).fit(z, y)

        def probabilities(features):
            x = expand(features)
            out = {}
            for d in DISTANCES:
                columns = []
                for part in parts:
                    z = (x[:, part] - mean) / scale
                    p = models[d, part.start].predict_proba(z.reshape(-1, z.shape[-1]))[:, 1]
                    columns.append(p.reshape(z.shape[:2]))
                out[d] = np.concatenate(columns, 1)
            return out

        return probabilities

    return fit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--coarse", required=True, type=Path)
    parser.add_argument("--fine", required=True, type=Path)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/calibration"))
    args = parser.parse_args()

    evaluate = EvaluateConfig(top_k=(10,))
    val = Localizer.load(args.data, args.coarse, args.fine, split="val")
    fit_features, fit_errors = [], []
    for hints in (None, training_phrasings(val, CalibrateConfig())):
        features, errors = answered(predict(val, evaluate, hints), hints)
        fit_features.append(features)
        fit_errors.append(errors)
    features, errors = np.concatenate(fit_features), np.concatenate(fit_errors)

    test = Localizer.load(args.data, args.coarse, args.fine, split="test")
    free_hints, _, _ = free_phrasing(held_out_phrasings(test.database, 0))
    tests = {
        "template": answered(predict(test, evaluate), None),
        "free": answered(predict(test, evaluate, free_hints), free_hints),
    }

    def ours(features, errors):
        within = {d: errors < float(d) for d in DISTANCES}
        return Calibration.fit(features, within).probabilities

    variants = {
        "text2pos (two models, squares)": ours,
        "one model, squares": plain_logistic(True, False),
        "two models, linear": plain_logistic(False, True),
        "one model, linear": plain_logistic(False, False),
    }
    results = {"machine": machine(), "fit_answers": int(errors.size), "variants": {}}
    print("| model | phrasing | ECE best answer 5 / 10 m | ECE all top-10 answers 5 / 10 m |")
    print("|---|---|---|---|")
    for name, fit in variants.items():
        probabilities = fit(features, errors)
        for phrasing, (x, e) in tests.items():
            p = probabilities(x)
            row = {
                d: {
                    "best_answer": reliability(p[d][:, 0], e[:, 0] < float(d))["ece"],
                    "all_answers": reliability(p[d], e < float(d))["ece"],
                }
                for d in DISTANCES
            }
            results["variants"].setdefault(name, {})[phrasing] = row
            best = " / ".join(f"{row[d]['best_answer']:.3f}" for d in DISTANCES)
            every = " / ".join(f"{row[d]['all_answers']:.3f}" for d in DISTANCES)
            print(f"| {name} | {phrasing} | {best} | {every} |")
    write_results(results, args.out / "calibration.json")


if __name__ == "__main__":
    main()

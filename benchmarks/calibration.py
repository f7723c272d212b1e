"""Which ranking and which calibration model, fitted on the validation split as ``text2pos
calibrate`` does (template and training phrasings) and scored on the test split, in the
template and in the held-out phrasing.

Ranking (the order of the top-10 cells), by the fine recall at k=1 and 5:
- ``coarse order``: the cell scores alone;
- ``text2pos`` (``models.calibration.RANKING_FEATURES``): a linear logistic model of
  P(within 5 m) on the cell score, the matcher's share of matched hints and their confidence;
- ``+ squares``, ``+ support``: the same with the squares of those, or with the other
  answers' support within 5/10 m;
- ``all features``: every calibration feature and its square.

Calibration, in the ranking's order, by the expected calibration error (ECE) of the best and
of all top-10 answers:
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
from text2pos.metrics import recall_at, reliability
from text2pos.models.calibration import FEATURES, RANKING_FEATURES, Calibration, reordered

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


def logistic_order(columns: list[str], squares: bool):
    """A ranking variant: (features, errors) of the fit -> order(features), by a logistic
    model of P(within 5 m) on ``columns`` (and their squares) over all answers."""

    def fit(features, errors):
        def expand(x):
            x = x[..., [FEATURES.index(c) for c in columns]]
            return np.concatenate([x, x**2], -1) if squares else x

        x = expand(features).reshape(-1, len(columns) * (1 + squares))
        mean, scale = x.mean(0), np.where(x.std(0) > 1e-9, x.std(0), 1.0)
        model = LogisticRegression(max_iter=5000).fit((x - mean) / scale, errors.reshape(-1) < 5)

        def order(features):
            score = ((expand(features) - mean) / scale) @ model.coef_[0]
            return np.argsort(-score, axis=1, kind="stable")

        return order

    return fit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path)
    parser.add_argument("--coarse", required=True, type=Path)
    parser.add_argument("--fine", required=True, type=Path)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/calibration"))
    args = parser.parse_args()

    evaluate = EvaluateConfig(top_k=(10,))
    # the answers in the coarse order: the variants rank them
    val = Localizer.load(args.data, args.coarse, args.fine, split="val")
    val.calibration = None
    fit_features, fit_errors = [], []
    for hints in (None, training_phrasings(val, CalibrateConfig())):
        features, errors = answered(predict(val, evaluate, hints), hints)
        fit_features.append(features)
        fit_errors.append(errors)
    features, errors = np.concatenate(fit_features), np.concatenate(fit_errors)

    test = Localizer.load(args.data, args.coarse, args.fine, split="test")
    test.calibration = None
    free_hints, _, _ = free_phrasing(held_out_phrasings(test.database, 0))
    tests = {
        "template": answered(predict(test, evaluate), None),
        "free": answered(predict(test, evaluate, free_hints), free_hints),
    }

    results = {"machine": machine(), "fit_answers": int(errors.size), "rankings": {}}
    print("| ranking | phrasing | k=1 within 5/10/15 m | k=5 |")
    print("|---|---|---|---|")

    def ours_order(features, errors):
        return Calibration.fit(features, {"5": errors < 5.0}).order

    rankings = {
        "coarse order": lambda f, e: lambda x: np.tile(np.arange(x.shape[1]), (len(x), 1)),
        "text2pos (score, matched share, confidence)": ours_order,
        "+ squares": logistic_order(list(RANKING_FEATURES), True),
        "+ support": logistic_order([*RANKING_FEATURES, "support_5m", "support_10m"], False),
        "all features": logistic_order(list(FEATURES), True),
    }
    for name, fit in rankings.items():
        order = fit(features, errors)
        for phrasing, (x, e) in tests.items():
            (ranked,) = reordered(order(x), e)
            recall = recall_at(ranked, (1, 5), (5.0, 10.0, 15.0))
            results["rankings"].setdefault(name, {})[phrasing] = recall
            shown = [" / ".join(f"{v:.3f}" for v in recall[k].values()) for k in recall]
            print(f"| {name} | {phrasing} | {shown[0]} | {shown[1]} |")

    # the calibration variants, in the product's order
    order = ours_order(features, errors)
    features, errors = reordered(order(features), features, errors)
    tests = {p: tuple(reordered(order(x), x, e)) for p, (x, e) in tests.items()}

    def ours(features, errors):
        within = {d: errors < float(d) for d in DISTANCES}
        return Calibration.fit(features, within, rank=False).probabilities

    variants = {
        "text2pos (two models, squares)": ours,
        "one model, squares": plain_logistic(True, False),
        "two models, linear": plain_logistic(False, True),
        "one model, linear": plain_logistic(False, False),
    }
    results["variants"] = {}
    print()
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

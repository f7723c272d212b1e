"""``text2pos calibrate``: which answer comes first and how sure each is, fitted on the
validation split.

The pipeline answers every validation description (top ``CONTEXT`` cells and the fine
positions in them); each answer's features (``models.calibration``) and whether it lay
within 5 m and 10 m of the truth fit the ranking of the answers and then, in its order,
the logistic models of each distance. The descriptions come
in the template and rewritten by the training phrasing generator with a random 2..all of
their hints, a fifth of them without their colour; the held-out generator stays for the
evaluation. Writes
``OUT/calibration.json`` (beside ``fine.pt`` by default, where ``Localizer.load`` finds it),
recording the digests of the checkpoints it was fitted for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from text2pos.config import CalibrateConfig, EvaluateConfig
from text2pos.errors import InputError
from text2pos.evaluation.evaluate import described_hints, predict
from text2pos.io import write_json
from text2pos.language.phrasing import training
from text2pos.language.reader import read_description
from text2pos.localize import Localizer, checkpoint_digests
from text2pos.metrics import eps_key, reliability
from text2pos.models.calibration import CONTEXT, Calibration, reordered


def training_phrasings(localizer: Localizer, conf: CalibrateConfig) -> list[list[str] | None]:
    """Each description of the database in the training generator's words, with a random
    ``min_hints``..all of its hints and an ``omit_color`` share of their colours left out,
    read back by the reader (None where it refused)."""
    rng = np.random.default_rng([conf.seed, 3])
    out: list[list[str] | None] = []
    for truth in described_hints(localizer.database):
        count = int(rng.integers(min(conf.min_hints, len(truth)), len(truth) + 1))
        picked = sorted(rng.choice(len(truth), count, replace=False))
        said = [
            (name, None if rng.random() < conf.omit_color else color, relation)
            for name, color, relation in (truth[i] for i in picked)
        ]
        phrased = training(said, rng)
        try:
            out.append(read_description(phrased.text).canonical())
        except InputError:
            out.append(None)
    return out


def main(conf: CalibrateConfig, data: Path, coarse: Path, fine: Path | None, out: Path) -> Path:
    """Fit on the validation split and write ``out/calibration.json``; returns its path."""
    coarse, out = Path(coarse), Path(out)
    fine = None if fine is None else Path(fine)
    localizer = Localizer.load(data, coarse, fine, split="val", device=conf.device)
    localizer.calibration = None  # the answers in the coarse order, whatever lies beside fine.pt
    if localizer.num_cells < 2:
        raise InputError(f"{data}: calibration needs at least 2 validation cells")
    evaluate = EvaluateConfig(
        top_k=(min(CONTEXT, localizer.num_cells),), batch_size=conf.batch_size, device=conf.device
    )
    features, errors = [], []
    for phrasing in conf.phrasings:
        hints = None if phrasing == "template" else training_phrasings(localizer, conf)
        predictions = predict(localizer, evaluate, hints)
        answered = np.array([h is not None for h in hints]) if hints else slice(None)
        features.append(predictions["answer_features"][answered])
        errors.append(predictions["fine_error_m"][answered])
    x, error = np.concatenate(features), np.concatenate(errors)
    within = {eps_key(d): error < d for d in conf.distances_m}
    calibration = Calibration.fit(x, within, conf.seed)
    calibration.fitted_for = checkpoint_digests(coarse, fine)
    calibration.cell_spacing_m = localizer.cell_spacing_m
    coarse_order = within
    x, *labels = reordered(calibration.order(x), x, *within.values())
    within = dict(zip(within, labels))
    fitted = calibration.probabilities(x)
    calibration.metrics = {
        "answers": int(x.shape[0] * x.shape[1]),
        "descriptions": int(localizer.database.num_descriptions),
        "phrasings": list(conf.phrasings),
        "validation_ece": {
            d: {
                "best_answer": reliability(fitted[d][:, 0], within[d][:, 0])["ece"],
                "all_answers": reliability(fitted[d], within[d])["ece"],
            }
            for d in within
        },
        # the share of best answers within each distance, before and after the ranking
        "best_answer_within": {
            d: {
                "coarse_order": float(coarse_order[d][:, 0].mean()),
                "ranked": float(w[:, 0].mean()),
            }
            for d, w in within.items()
        },
        "config": {
            "distances_m": list(conf.distances_m),
            "min_hints": conf.min_hints,
            "omit_color": conf.omit_color,
            "seed": conf.seed,
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    path = out / "calibration.json"
    write_json(path, calibration.to_dict())
    shown = ", ".join(
        f"{d} m {e['best_answer']:.3f}" for d, e in calibration.metrics["validation_ece"].items()
    )
    ranked = ", ".join(
        f"{d} m {b['coarse_order']:.3f} -> {b['ranked']:.3f}"
        for d, b in calibration.metrics["best_answer_within"].items()
    )
    print(
        f"calibration: {calibration.metrics['answers']} validation answers; best answers "
        f"within (coarse order -> ranked) {ranked}; their ECE {shown} -> {path}"
    )
    return path

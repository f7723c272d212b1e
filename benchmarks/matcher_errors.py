"""How the fine stage's matcher errs, in the ground-truth cell of every description of a
split: its precision and recall under each rule for cutting a crowded cell
(``FineModelConfig.keep``), and what each of its mistakes was: a true match given to
another object of the same class and colour name, to an object of another class or colour,
left unmatched, or a hint without a true match given an object. Writes JSON.

    python benchmarks/matcher_errors.py --data DATA --coarse RUN/coarse.pt --fine RUN/fine.pt \\
        --split val --out benchmarks/results/matcher_errors_NAME.json
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from common import machine, models_parser, write_results

from text2pos.inputs.database import description_hints, hint_positions
from text2pos.labels import color_name
from text2pos.localize import Localizer
from text2pos.metrics import match_precision_recall

RULES = ("hinted_classes", "stored_order")
THRESHOLDS_M = (2, 5, 10)


def in_true_cells(localizer: Localizer, keep: str, batch: int = 256) -> dict[str, np.ndarray]:
    """``Localizer.fine_outputs`` of every description in its ground-truth cell."""
    db = localizer.database
    hints = description_hints(db, np.arange(db.num_descriptions))
    parts: dict[str, list] = {}
    for i in range(0, db.num_descriptions, batch):
        cells = db.desc_cell[i : i + batch, None]
        for key, value in localizer.fine_outputs(hints[i : i + batch], cells, keep=keep).items():
            parts.setdefault(key, []).append(value[:, 0])
    return {key: np.concatenate(v) for key, v in parts.items()}


def mistakes(localizer: Localizer, out: dict[str, np.ndarray]) -> dict[str, float]:
    """Each kind of mistake as a share of the true matches the model was shown."""
    db = localizer.database
    rows, predicted = out["rows"], out["matches"]
    truth = hint_positions(db, np.arange(db.num_descriptions), rows)
    wrong = (predicted != truth) & (predicted >= 0) & (truth >= 0)
    true_obj = np.take_along_axis(rows, np.maximum(truth, 0), 1)
    pred_obj = np.take_along_axis(rows, np.maximum(predicted, 0), 1)
    same_class = db.class_index[true_obj] == db.class_index[pred_obj]
    same_colour = color_name(255 * db.rgb[true_obj]) == color_name(255 * db.rgb[pred_obj])
    shown = max(int((truth >= 0).sum()), 1)
    return {
        "same_class_and_colour": float((wrong & same_class & same_colour).sum() / shown),
        "same_class_other_colour": float((wrong & same_class & ~same_colour).sum() / shown),
        "other_class": float((wrong & ~same_class).sum() / shown),
        "left_unmatched": float(((predicted < 0) & (truth >= 0)).sum() / shown),
        "matched_without_true_match": float(((predicted >= 0) & (truth < 0)).sum() / shown),
    }


def main() -> None:
    parser = models_parser(__doc__)
    parser.add_argument("--split", default="val")
    parser.add_argument("--out", required=True, help="the JSON to write")
    args = parser.parse_args()
    localizer = Localizer.load(args.data, args.coarse, args.fine, split=args.split)
    db = localizer.database
    hinted = int((db.desc_hint_cell_object >= 0).sum())
    results: dict = {**machine(), "split": args.split, "fine": args.fine, "rules": {}}
    results["fine_keep"] = localizer.fine.conf.keep
    for keep in RULES:
        out = in_true_cells(localizer, keep)
        truth = hint_positions(db, np.arange(db.num_descriptions), out["rows"])
        error = np.linalg.norm(out["xy"] - db.desc_pose_w, axis=-1)
        results["rules"][keep] = {
            # precision, and recall over the true matches the cut kept (the published code's)
            **match_precision_recall(out["matches"], truth),
            # the share of every hint's true match that the cut kept among the rows
            "true_matches_shown": float((truth >= 0).sum() / max(hinted, 1)),
            "within_m": {str(e): float((error < e).mean()) for e in THRESHOLDS_M},
            "mistakes": mistakes(localizer, out),
        }
        r = results["rules"][keep]
        print(
            f"{keep}: P/R {r['precision']:.3f}/{r['recall']:.3f}, true matches shown "
            f"{r['true_matches_shown']:.3f}, within 2/5/10 m "
            + "/".join(f"{v:.2f}" for v in r["within_m"].values())
        )
        for kind, share in r["mistakes"].items():
            print(f"  {kind}: {share:.3f}")
    write_results(results, Path(args.out))


if __name__ == "__main__":
    main()

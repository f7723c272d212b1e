"""Localization recall (Text2Pos Sec. 5): the share of queries whose best estimate among
the top-k cells lies within eps metres (xy) of the true position."""

from __future__ import annotations

import numpy as np


def errors_m(estimates_xy: np.ndarray, truth_xy: np.ndarray, same_scene: np.ndarray) -> np.ndarray:
    """xy distances (Q, K) of estimates (Q, K, 2) to the truth (Q, 2); ``inf`` where the
    estimate lies in another scene than the query (a miss at every threshold)."""
    distance = np.linalg.norm(estimates_xy - truth_xy[:, None, :], axis=-1)
    return np.where(same_scene, distance, np.inf)


def recall_at(
    errors: np.ndarray, top_k: tuple[int, ...], thresholds_m: tuple[float, ...]
) -> dict[str, dict[str, float]]:
    """``{k: {eps: recall}}`` (keys as strings, e.g. ``"1"`` and ``"5"``) from errors (Q, K),
    ranked best cell first."""
    out = {}
    for k in top_k:
        best = errors[:, :k].min(axis=1)
        out[str(k)] = {eps_key(e): float((best < e).mean()) for e in thresholds_m}
    return out


def eps_key(eps: float) -> str:
    """The JSON key of a threshold: ``5.0`` -> ``"5"``, ``2.5`` -> ``"2.5"``."""
    return str(int(eps)) if float(eps).is_integer() else str(eps)


def match_precision_recall(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Hint-to-instance matching: predicted and true instance per hint (..., H), -1 for
    none. Precision: correct matches over predicted matches; recall: over true matches."""
    correct = ((predicted == truth) & (predicted >= 0)).sum()
    return {
        "precision": float(correct / max((predicted >= 0).sum(), 1)),
        "recall": float(correct / max((truth >= 0).sum(), 1)),
    }


def reliability(
    probability: np.ndarray, outcome: np.ndarray, bins: int = 10
) -> dict[str, float | list]:
    """Calibration of predicted probabilities against what happened (both flattened), in
    ``bins`` equal-width bins of probability: per bin the count, the mean probability and
    the observed share; and the expected calibration error (ECE), the count-weighted mean
    gap between the two."""
    p = np.asarray(probability, np.float64).ravel()
    y = np.asarray(outcome, np.float64).ravel()
    which = np.minimum((p * bins).astype(int), bins - 1)
    count = np.bincount(which, minlength=bins)
    mean_p = np.bincount(which, p, bins) / np.maximum(count, 1)
    share = np.bincount(which, y, bins) / np.maximum(count, 1)
    ece = float((count * np.abs(mean_p - share)).sum() / max(len(p), 1))
    return {
        "ece": ece,
        "count": count.tolist(),
        "mean_probability": mean_p.tolist(),
        "observed": share.tolist(),
    }

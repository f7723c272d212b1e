"""Which answer comes first, and how sure each is: the probability that it lies within 5 m
(10 m) of the truth.

Fitted on the validation split (``evaluation.calibrate``) from what the pipeline knows at
inference, never the truth. The ranking re-orders the top ``CONTEXT`` cells by a linear
logistic model of P(within the nearest distance) on the cell score and the fine matcher's
share of matched hints and their confidence: a cell whose objects the matcher finds all the
hints in is more often the right one than a slightly better-scored cell where it finds few
(docs/evaluation.md). Then a logistic model per distance, on:
- the answer's cell score, its gap to the best and to the next answer's score, the gap
  between the two best scores, the scores' spread, the answer's rank;
- how many of the other answers among the first ``CONTEXT`` lie within 5 m and 10 m of it
  (cells overlap, so a right answer tends to be found by its neighbouring cells too);
- the fine matcher's share of hints matched in the cell and their mean confidence;
- the number of hints.
Each distance has a model for the best answers and one for the others, on the features and
their squares. Saved as plain JSON (feature names, standardization, weights), so it opens anywhere.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from text2pos.errors import InputError

FORMAT = "text2pos-calibration/2"
# version 1 had no ranking: read as the coarse order
READS = (FORMAT, "text2pos-calibration/1")
CONTEXT = 10  # the features of an answer look at the first CONTEXT answers
FEATURES = (
    "score",
    "gap_to_best",
    "gap_to_next",
    "best_gap",
    "score_spread",
    "log_rank",
    "support_5m",
    "support_10m",
    "matched_share",
    "match_confidence",
    "num_hints",
)
RANKING_FEATURES = ("score", "matched_share", "match_confidence")


def answer_features(
    scores: np.ndarray,
    xy: np.ndarray,
    matched_share: np.ndarray | None = None,
    match_confidence: np.ndarray | None = None,
    num_hints: np.ndarray | int = 6,
) -> np.ndarray:
    """The features (Q, K, F) of K ranked answers to each of Q descriptions, in the order of
    ``FEATURES``.

    ``scores`` (Q, K) the cell scores, best first (K >= 2 gives the gaps a meaning);
    ``xy`` (Q, K, 2) the answers' positions in metres; ``matched_share`` and
    ``match_confidence`` (Q, K) from the fine matcher (zeros without one); ``num_hints``
    (Q,) or one number."""
    scores = np.asarray(scores, np.float64)
    q, k = scores.shape
    context = min(CONTEXT, k)
    top = scores[:, :context]
    following = np.concatenate([scores[:, 1:], scores[:, -1:]], axis=1)
    distance = np.linalg.norm(xy[:, :, None, :] - xy[:, None, :context, :], axis=-1)
    # the answer itself is among the first CONTEXT (rank < CONTEXT): not its own support
    itself = np.arange(k)[:, None] == np.arange(context)[None, :]
    others = np.maximum(context - (np.arange(k) < context), 1)
    support = {m: ((distance < m) & ~itself).sum(-1) / others for m in (5.0, 10.0)}  # (Q, K) shares
    zeros = np.zeros((q, k))
    columns = {
        "score": scores,
        "gap_to_best": scores[:, :1] - scores,
        "gap_to_next": scores - following,
        "best_gap": np.broadcast_to(scores[:, :1] - following[:, :1], (q, k)),
        "score_spread": np.broadcast_to(top.std(1, keepdims=True), (q, k)),
        "log_rank": np.broadcast_to(np.log1p(np.arange(k)), (q, k)),
        "support_5m": support[5.0],
        "support_10m": support[10.0],
        "matched_share": zeros if matched_share is None else matched_share,
        "match_confidence": zeros if match_confidence is None else match_confidence,
        "num_hints": np.broadcast_to(np.asarray(num_hints, np.float64).reshape(-1, 1), (q, k)),
    }
    return np.stack([np.asarray(columns[name], np.float64) for name in FEATURES], axis=-1)


def reordered(order: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
    """Each array (Q, K, ...) with its answers in ``order`` (Q, K)."""
    return [
        np.take_along_axis(a, order.reshape(order.shape + (1,) * (a.ndim - 2)), axis=1)
        for a in arrays
    ]


def _expanded(features: np.ndarray) -> np.ndarray:
    """The features and their squares: a logistic model on both fits the curved relation
    of score and support to the outcome (docs/evaluation.md)."""
    return np.concatenate([features, features**2], axis=-1)


# Each distance has one model for the best answers and one for the others: their
# relations to the features differ (one model for all leaves the best answers off by
# twice as much).
GROUPS = ("best", "others")


class Calibration:
    """The ranking of the answers (weights on ``RANKING_FEATURES``; None keeps the coarse
    order) and logistic models of P(answer within d metres) for each distance d, one for the
    best answers and one for the others in that order, on the features and their squares."""

    def __init__(
        self,
        mean: np.ndarray,
        scale: np.ndarray,
        weights: dict[str, dict[str, np.ndarray]],
        bias: dict[str, dict[str, float]],
        fitted_for: dict[str, str] | None = None,
        metrics: dict | None = None,
        ranking: np.ndarray | None = None,
        num_hints: tuple[int, int] | None = None,
        cell_spacing_m: float | None = None,
    ) -> None:
        self.mean, self.scale = np.asarray(mean, np.float64), np.asarray(scale, np.float64)
        self.weights = {
            d: {g: np.asarray(w, np.float64) for g, w in by_group.items()}
            for d, by_group in weights.items()
        }
        self.bias = {d: {g: float(b) for g, b in by_group.items()} for d, by_group in bias.items()}
        self.fitted_for = dict(fitted_for or {})  # the checkpoints' digests
        self.metrics = dict(metrics or {})
        self.ranking = None if ranking is None else np.asarray(ranking, np.float64)
        # the fewest and most hints of the descriptions it was fitted on (None: not known)
        self.num_hints = None if num_hints is None else (int(num_hints[0]), int(num_hints[1]))
        # the spacing of the cells it was fitted on (``CellDatabase.cell_spacing_m``): the
        # support features count neighbouring answers, which depends on it
        self.cell_spacing_m = None if cell_spacing_m is None else float(cell_spacing_m)

    def unfitted(self, num_hints: int, cell_spacing_m: float) -> list[str]:
        """Why the probabilities for a description of ``num_hints`` hints, answered in cells
        ``cell_spacing_m`` apart, are not to be trusted: a hint count or a cell spacing
        (more than a quarter off) unlike those it was fitted on (docs/evaluation.md,
        "Where the calibration holds"). Empty when they are."""
        reasons = []
        if self.num_hints is not None and not self.num_hints[0] <= num_hints <= self.num_hints[1]:
            fewest, most = self.num_hints
            reasons.append(
                f"confidence fitted on descriptions of {fewest} to {most} hints, not "
                f"{num_hints}: the probabilities may be far off"
            )
        fitted = self.cell_spacing_m
        if fitted is not None and np.isfinite(cell_spacing_m):
            if abs(cell_spacing_m / fitted - 1.0) > 0.25:
                reasons.append(
                    f"confidence fitted on cells {fitted:g} m apart, not {cell_spacing_m:g} m: "
                    "the probabilities may be far off"
                )
        return reasons

    def order(self, features: np.ndarray) -> np.ndarray:
        """The order (Q, K) of K answers, best first, from their features (Q, K, F) in the
        coarse order (ties, and a calibration without ranking, keep that order)."""
        return _order(features, self.ranking)

    @property
    def distances(self) -> list[str]:
        return list(self.weights)

    def probabilities(self, features: np.ndarray) -> dict[str, np.ndarray]:
        """``{distance: P(within it)}`` (Q, K) from the features (Q, K, F) of K answers in
        the calibration's ``order`` (the first is the best)."""
        z = (_expanded(features) - self.mean) / self.scale
        out = {}
        for d, by_group in self.weights.items():
            logit = np.concatenate(
                [
                    z[:, :1] @ by_group["best"] + self.bias[d]["best"],
                    z[:, 1:] @ by_group["others"] + self.bias[d]["others"],
                ],
                axis=1,
            )
            out[d] = 1.0 / (1.0 + np.exp(-logit))
        return out

    @classmethod
    def fit(
        cls,
        features: np.ndarray,
        within: dict[str, np.ndarray],
        seed: int = 0,
        rank: bool = True,
    ) -> Calibration:
        """Fit on the features (S, K, F) of S descriptions' K answers in the coarse order
        (K >= 2) and, per distance, whether each answer lay within it (S, K): with ``rank``
        the ranking first (on the nearest distance; none when the matcher's features are
        constant, as without a fine model), then the probabilities in its order."""
        from sklearn.linear_model import LogisticRegression

        if not len(features):
            raise InputError("calibration: no answers to fit on")
        features = np.asarray(features, np.float64)
        ranking = _fit_ranking(features, within[min(within, key=float)], seed) if rank else None
        features, *labels = reordered(_order(features, ranking), features, *within.values())
        within = dict(zip(within, labels))
        x = _expanded(features)
        flat = x.reshape(-1, x.shape[-1])
        mean = flat.mean(0)
        scale = np.where(flat.std(0) > 1e-9, flat.std(0), 1.0)
        z = (x - mean) / scale
        weights: dict = {}
        bias: dict = {}
        for distance, label in within.items():
            label = np.asarray(label, bool)
            for group, rows in zip(GROUPS, (slice(0, 1), slice(1, None))):
                y = label[:, rows].reshape(-1)
                if y.all() or not y.any():
                    # one outcome only (weak models on little data): the smoothed rate
                    rate = (y.sum() + 0.5) / (len(y) + 1.0)
                    coef, intercept = np.zeros(z.shape[-1]), float(np.log(rate / (1 - rate)))
                else:
                    model = LogisticRegression(C=1.0, max_iter=5000, random_state=seed)
                    model.fit(z[:, rows].reshape(-1, z.shape[-1]), y)
                    coef, intercept = model.coef_[0], float(model.intercept_[0])
                weights.setdefault(distance, {})[group] = coef
                bias.setdefault(distance, {})[group] = intercept
        counts = features[..., FEATURES.index("num_hints")]
        fitted_on = (int(np.floor(counts.min())), int(np.ceil(counts.max())))
        return cls(mean, scale, weights, bias, ranking=ranking, num_hints=fitted_on)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "features": list(FEATURES),
            "context": CONTEXT,
            "groups": list(GROUPS),
            "mean": self.mean.tolist(),
            "scale": self.scale.tolist(),
            "weights": {
                d: {g: w.tolist() for g, w in by.items()} for d, by in self.weights.items()
            },
            "bias": self.bias,
            "ranking": None
            if self.ranking is None
            else {"features": list(RANKING_FEATURES), "weights": self.ranking.tolist()},
            "num_hints": None if self.num_hints is None else list(self.num_hints),
            "cell_spacing_m": self.cell_spacing_m,
            "fitted_for": self.fitted_for,
            "metrics": self.metrics,
        }

    @classmethod
    def from_dict(cls, values: Any, source: str = "calibration") -> Calibration:
        """From ``to_dict``'s layout; anything else is a one-line ``InputError``."""
        if not isinstance(values, dict) or values.get("format") not in READS:
            raise InputError(f"{source}: not a text2pos calibration ({FORMAT})")
        if (
            values.get("features") != list(FEATURES)
            or values.get("context") != CONTEXT
            or values.get("groups") != list(GROUPS)
        ):
            raise InputError(f"{source}: fitted on other features; fit it again")
        try:
            n = 2 * len(FEATURES)
            mean, scale = np.asarray(values["mean"], float), np.asarray(values["scale"], float)
            weights = {
                d: {g: np.asarray(by[g], float) for g in GROUPS}
                for d, by in values["weights"].items()
            }
            bias = {d: {g: float(by[g]) for g in GROUPS} for d, by in values["bias"].items()}
            arrays = [mean, scale] + [w for by in weights.values() for w in by.values()]
            if not weights or weights.keys() != bias.keys():
                raise ValueError("weights and bias need the same distances")
            if any(a.shape != (n,) or not np.isfinite(a).all() for a in arrays):
                raise ValueError(f"expected {n} finite numbers per array")
            if not (scale > 0).all():
                raise ValueError("scales must be positive")
            if not all(np.isfinite(b) for by in bias.values() for b in by.values()):
                raise ValueError("biases must be finite")
            [float(d) for d in weights]
            ranking = values.get("ranking")
            if ranking is not None:
                if ranking.get("features") != list(RANKING_FEATURES):
                    raise ValueError("the ranking is on other features")
                ranking = np.asarray(ranking["weights"], float)
                if ranking.shape != (len(RANKING_FEATURES),) or not np.isfinite(ranking).all():
                    raise ValueError(f"expected {len(RANKING_FEATURES)} finite ranking weights")
            num_hints = values.get("num_hints")  # files of before 2026-12-17 lack it
            if num_hints is not None:
                if (
                    not isinstance(num_hints, list)
                    or len(num_hints) != 2
                    or not all(isinstance(n, int) for n in num_hints)
                    or num_hints[0] > num_hints[1]
                ):
                    raise ValueError("num_hints must be [fewest, most], whole numbers")
            spacing = values.get("cell_spacing_m")  # likewise
            if spacing is not None and not (
                isinstance(spacing, (int, float)) and np.isfinite(spacing) and spacing > 0
            ):
                raise ValueError("cell_spacing_m must be a positive number")
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise InputError(f"{source}: malformed calibration ({e})") from None
        return cls(
            mean,
            scale,
            weights,
            bias,
            values.get("fitted_for"),
            values.get("metrics"),
            ranking,
            None if num_hints is None else tuple(num_hints),
            spacing,
        )


def _order(features: np.ndarray, ranking: np.ndarray | None) -> np.ndarray:
    """``Calibration.order`` with the ranking's weights (None: the coarse order)."""
    if ranking is None:
        return np.broadcast_to(np.arange(features.shape[1]), features.shape[:2]).copy()
    columns = [FEATURES.index(name) for name in RANKING_FEATURES]
    return np.argsort(-(features[..., columns] @ ranking), axis=1, kind="stable")


def _fit_ranking(features: np.ndarray, within: np.ndarray, seed: int) -> np.ndarray | None:
    """Weights on ``RANKING_FEATURES`` of a linear logistic model of ``within`` (S, K) over
    all answers; None when the matcher's features do not vary (nothing to re-rank by)."""
    from sklearn.linear_model import LogisticRegression

    x = features[..., [FEATURES.index(name) for name in RANKING_FEATURES]].reshape(
        -1, len(RANKING_FEATURES)
    )
    y = np.asarray(within, bool).reshape(-1)
    scale = x.std(0)
    if (scale[1:] < 1e-9).all() or y.all() or not y.any():
        return None
    scale = np.where(scale > 1e-9, scale, 1.0)
    model = LogisticRegression(C=1.0, max_iter=5000, random_state=seed)
    model.fit((x - x.mean(0)) / scale, y)
    return model.coef_[0] / scale  # on the raw features: the order is all that counts

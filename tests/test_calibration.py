"""Which answer comes first and how sure each is: features against a naive version, the
ranking and the logistic calibration on hand-made scores, the calibrate stage and its use by
the Localizer, evaluate and the CLI."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from text2pos import config
from text2pos.cli import main as cli_main
from text2pos.config import ConfigError
from text2pos.errors import InputError
from text2pos.evaluation import evaluate
from text2pos.localize import Localizer
from text2pos.metrics import reliability
from text2pos.models.calibration import (
    CONTEXT,
    FEATURES,
    RANKING_FEATURES,
    Calibration,
    answer_features,
    reordered,
)


def naive_features(scores, xy, matched, confidence, num_hints):
    q, k = scores.shape
    out = np.zeros((q, k, len(FEATURES)))
    for i in range(q):
        context = list(range(min(CONTEXT, k)))
        for r in range(k):
            others = [j for j in context if j != r]
            near = {
                m: sum(np.hypot(*(xy[i, r] - xy[i, j])) < m for j in others) / max(len(others), 1)
                for m in (5.0, 10.0)
            }
            values = {
                "score": scores[i, r],
                "gap_to_best": scores[i, 0] - scores[i, r],
                "gap_to_next": scores[i, r] - scores[i, min(r + 1, k - 1)],
                "best_gap": scores[i, 0] - scores[i, 1],
                "score_spread": np.std(scores[i, context]),
                "log_rank": np.log(r + 1),
                "support_5m": near[5.0],
                "support_10m": near[10.0],
                "matched_share": matched[i, r],
                "match_confidence": confidence[i, r],
                "num_hints": num_hints[i],
            }
            out[i, r] = [values[name] for name in FEATURES]
    return out


@pytest.mark.parametrize("k", [2, 10, 13])
def test_answer_features_match_a_naive_version(k):
    rng = np.random.default_rng(k)
    scores = -np.sort(-rng.uniform(-1, 1, (5, k)), axis=1)
    xy = rng.uniform(0, 30, (5, k, 2))
    matched, confidence = rng.uniform(size=(5, k)), rng.uniform(size=(5, k))
    hints = rng.integers(2, 7, 5)
    fast = answer_features(scores, xy, matched, confidence, hints)
    np.testing.assert_allclose(fast, naive_features(scores, xy, matched, confidence, hints))


def test_reliability_on_hand_made_probabilities():
    # ten answers said 10 % with one right: calibrated; ten said 90 % with none right: off by 0.9
    p = np.r_[np.full(10, 0.1), np.full(10, 0.9)]
    y = np.r_[np.eye(10)[0], np.zeros(10)]
    r = reliability(p, y, bins=10)
    assert r["ece"] == pytest.approx(0.45)
    assert r["count"][1] == 10 and r["count"][9] == 10
    assert r["observed"][1] == pytest.approx(0.1) and r["observed"][9] == 0.0
    assert reliability(np.r_[0.0, 1.0], np.r_[0, 1])["ece"] == 0.0


def test_calibration_fits_hand_made_scores_and_round_trips():
    """Answers whose truth follows known laws of the score and the support, one for the
    best answers and a curved one for the others: the fit is calibrated on fresh answers of
    those laws and ranks them as the laws do."""
    rng = np.random.default_rng(0)

    def draw(n):
        features = rng.normal(size=(n, 4, len(FEATURES)))
        logit = 3.0 * features[..., 0] + 1.5 * features[..., 6] - 0.5
        logit[:, 1:] = features[:, 1:, 0] ** 2 - 2.0  # the others: a curve
        return features, {"5": rng.uniform(size=(n, 4)) < 1 / (1 + np.exp(-logit))}, logit

    features, within, _ = draw(20000)
    calibration = Calibration.fit(features, within, rank=False)  # the laws are of positions
    assert calibration.ranking is None
    test, truth, logit = draw(20000)
    p = calibration.probabilities(test)["5"]
    assert p.shape == (20000, 4)
    assert reliability(p[:, 0], truth["5"][:, 0])["ece"] < 0.02
    assert reliability(p[:, 1:], truth["5"][:, 1:])["ece"] < 0.02
    assert np.corrcoef(p.ravel(), 1 / (1 + np.exp(-logit.ravel())))[0, 1] > 0.99
    again = Calibration.from_dict(json.loads(json.dumps(calibration.to_dict())))
    np.testing.assert_allclose(again.probabilities(test)["5"], p)


def column(name: str) -> int:
    return FEATURES.index(name)


def test_ranking_puts_the_answers_the_matcher_finds_first():
    """Answers whose truth depends on the matcher's confidence far more than on the cell
    score: the ranking learns that, brings them first and lifts the best answers; the
    probabilities are fitted in its order."""
    rng = np.random.default_rng(3)

    def draw(n):
        features = rng.normal(size=(n, 6, len(FEATURES)))
        features[..., column("score")] = np.sort(rng.normal(size=(n, 6)), axis=1)[:, ::-1]
        logit = (
            0.3 * features[..., column("score")] + 3.0 * features[..., column("match_confidence")]
        )
        return features, {"5": rng.uniform(size=(n, 6)) < 1 / (1 + np.exp(-logit - 1))}

    features, within = draw(5000)
    calibration = Calibration.fit(features, within)
    weights = dict(zip(RANKING_FEATURES, calibration.ranking))
    assert weights["match_confidence"] > 5 * abs(weights["score"]) > 0
    test, truth = draw(5000)
    order = calibration.order(test)
    assert sorted(order[0]) == list(range(6))
    ranked, ranked_truth = reordered(order, test, truth["5"])
    confidence = ranked[..., column("match_confidence")]
    assert (np.diff(confidence, axis=1) < 0).mean() > 0.9  # mostly by the confidence
    assert ranked_truth[:, 0].mean() > truth["5"][:, 0].mean() + 0.2
    p = calibration.probabilities(ranked)["5"]
    assert reliability(p[:, 0], ranked_truth[:, 0])["ece"] < 0.03
    again = Calibration.from_dict(json.loads(json.dumps(calibration.to_dict())))
    np.testing.assert_array_equal(again.order(test), order)


def test_no_ranking_without_the_matchers_features():
    rng = np.random.default_rng(4)
    features = rng.normal(size=(300, 4, len(FEATURES)))
    features[..., column("matched_share")] = 0.0  # no fine model: zeros
    features[..., column("match_confidence")] = 0.0
    calibration = Calibration.fit(features, {"5": features[..., 0] > 0})
    assert calibration.ranking is None
    np.testing.assert_array_equal(calibration.order(features), np.tile(np.arange(4), (300, 1)))


def test_a_calibration_of_format_1_keeps_the_coarse_order():
    rng = np.random.default_rng(5)
    features = rng.normal(size=(300, 4, len(FEATURES)))
    values = Calibration.fit(features, {"5": features[..., 0] > 0}).to_dict()
    assert values["ranking"] is not None
    values["format"] = "text2pos-calibration/1"
    del values["ranking"]
    old = Calibration.from_dict(values)
    assert old.ranking is None
    np.testing.assert_array_equal(old.order(features)[7], np.arange(4))


def test_a_calibration_says_where_it_was_not_fitted():
    rng = np.random.default_rng(6)
    features = rng.normal(size=(300, 4, len(FEATURES)))
    features[..., column("num_hints")] = rng.integers(2, 7, size=(300, 1))  # 2..6 hints
    fitted = Calibration.fit(features, {"5": features[..., 0] > 0})
    fitted.cell_spacing_m = 10.0
    values = fitted.to_dict()
    assert values["num_hints"] == [2, 6]
    calibration = Calibration.from_dict(values)
    assert calibration.cell_spacing_m == 10.0
    hints_off = [bool(calibration.unfitted(n, 10.0)) for n in (1, 2, 6, 7, 10)]
    assert hints_off == [True, False, False, True, True]
    assert calibration.unfitted(10, 10.0) == [
        "confidence fitted on descriptions of 2 to 6 hints, not 10: "
        "the probabilities may be far off"
    ]
    spacing_off = [bool(calibration.unfitted(6, s)) for s in (3.0, 7.4, 8.0, 12.5, 13.0, np.nan)]
    assert spacing_off == [True, True, False, False, True, False]
    assert calibration.unfitted(6, 3.0) == [
        "confidence fitted on cells 10 m apart, not 3 m: the probabilities may be far off"
    ]
    # a file of before these were recorded: nothing to warn about
    del values["num_hints"], values["cell_spacing_m"]
    assert Calibration.from_dict(values).unfitted(10, 3.0) == []


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(format="other"), "not a text2pos calibration"),
        (lambda d: d.update(features=["score"]), "other features"),
        (lambda d: d.update(mean=[0.0]), "malformed"),
        (lambda d: d["weights"]["5"].update(best=[float("nan")] * 2 * len(FEATURES)), "malformed"),
        (lambda d: d.update(scale=[0.0] * 2 * len(FEATURES)), "malformed"),
        (lambda d: d["bias"]["5"].pop("others"), "malformed"),
        (lambda d: d.pop("bias"), "malformed"),
        (lambda d: d["ranking"].update(features=["score"]), "malformed.*other features"),
        (lambda d: d["ranking"].update(weights=[1.0]), "malformed.*ranking weights"),
        (lambda d: d.update(ranking=[1.0, 2.0, 3.0]), "malformed"),
        (lambda d: d.update(num_hints=[6, 2]), "malformed.*num_hints"),
        (lambda d: d.update(num_hints=[2.5, 6]), "malformed.*num_hints"),
        (lambda d: d.update(num_hints=6), "malformed.*num_hints"),
        (lambda d: d.update(cell_spacing_m=-10.0), "malformed.*cell_spacing_m"),
        (lambda d: d.update(cell_spacing_m="10"), "malformed.*cell_spacing_m"),
    ],
)
def test_malformed_calibration_is_refused(change, message):
    rng = np.random.default_rng(1)
    features = rng.normal(size=(200, 3, len(FEATURES)))
    values = Calibration.fit(features, {"5": features[..., 0] > 0}).to_dict()
    change(values)
    with pytest.raises(InputError, match=message):
        Calibration.from_dict(values)


def test_calibration_of_one_outcome_is_its_smoothed_rate():
    features = np.random.default_rng(2).normal(size=(99, 3, len(FEATURES)))
    within = np.zeros((99, 3), bool)
    within[:, 1:] = features[:, 1:, 0] > 0  # the best answers never within, the others both
    p = Calibration.fit(features, {"5": within}, rank=False).probabilities(features)["5"]
    np.testing.assert_allclose(p[:, 0], 0.5 / 100)
    assert p[:, 1:].std() > 0.1
    with pytest.raises(InputError, match="no answers"):
        Calibration.fit(np.zeros((0, 3, len(FEATURES))), {"5": np.zeros((0, 3), bool)})


def test_calibrate_writes_plain_json_the_localizer_uses(tiny_data, tiny_calibrated):
    coarse, fine, path = tiny_calibrated
    values = json.loads(path.read_text())
    assert values["features"] == list(FEATURES)
    assert values["metrics"]["answers"] > 0
    assert set(values["weights"]) == {"5", "10"}
    assert values["num_hints"] == [2, 6]  # min_hints 2 .. the template's 6
    stride = json.loads((tiny_data / "config.json").read_text())["prepare"]["cell_stride_m"]
    assert values["cell_spacing_m"] == pytest.approx(stride)  # the validation cells' grid
    localizer = Localizer.load(tiny_data, coarse, fine, split="test")
    assert localizer.calibration is not None  # found beside fine.pt
    one = localizer.localize("The pose is west of a gray pole.", k=1)
    assert any(
        w.startswith("confidence fitted on descriptions of 2 to 6 hints, not 1")
        for w in one.warnings
    )
    result = localizer.localize("The pose is west of a gray pole. I'm on the pavement.", k=3)
    assert len(result) == 3
    for answer in result:
        assert set(answer.p_within) == {"5", "10"}
        assert 0 <= answer.p_within["5"] <= answer.p_within["10"] + 0.05 <= 1.05
    assert result.to_dict()["answers"][0]["p_within"] == result[0].p_within
    # the coarse model's first CONTEXT answers, in the ranking's order
    text = "The pose is west of a gray pole. The pose is north of a green vegetation."
    context = min(CONTEXT, localizer.num_cells)
    ranked = localizer.localize(text, k=context)
    localizer.calibration = None
    plain = localizer.localize(text, k=context)
    assert plain[0].p_within is None
    cells = np.array([[a.cell_index for a in plain][:context]])
    scores = np.array([[a.score for a in plain][:context]])
    xy, features = localizer.refine_with_features([plain.reading.canonical()], cells, scores)
    order = Calibration.from_dict(values).order(features)[0]
    assert [a.cell_index for a in ranked][:context] == list(cells[0, order])
    assert [a.rank for a in ranked] == list(range(1, len(ranked) + 1))
    assert ranked[0].xy == pytest.approx(tuple(xy[0, order[0]]))
    assert Localizer.load(tiny_data, coarse, None, split="test").calibration is None


def test_calibration_of_other_checkpoints(tiny_data, tiny_calibrated, tmp_path):
    coarse, fine, path = tiny_calibrated
    values = json.loads(path.read_text())
    values["fitted_for"]["coarse"] = "0" * 32  # as if fitted before coarse.pt was retrained
    for name in ("coarse.pt", "fine.pt", "pointnet.pt"):
        shutil.copy(coarse.parent / name, tmp_path / name)
    stale = tmp_path / "calibration.json"
    stale.write_text(json.dumps(values))
    # explicit: a one-line error; beside the checkpoints: not used, and the answers say so
    with pytest.raises(InputError, match="other checkpoints"):
        Localizer.load(tiny_data, tmp_path / "coarse.pt", tmp_path / "fine.pt", calibration=stale)
    localizer = Localizer.load(tiny_data, tmp_path / "coarse.pt", tmp_path / "fine.pt")
    assert localizer.calibration is None
    result = localizer.localize("The pose is west of a gray pole.", k=1)
    assert result[0].p_within is None
    assert any("calibration.json" in w and "other checkpoints" in w for w in result.warnings)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="not JSON"):
        Localizer.load(tiny_data, coarse, fine, calibration=tmp_path / "bad.json")


def test_a_description_that_fits_nowhere_says_so(tiny_data, tiny_calibrated):
    coarse, fine, _ = tiny_calibrated
    localizer = Localizer.load(tiny_data, coarse, fine, split="test")
    c = localizer.calibration
    zero = {d: {g: np.zeros_like(w) for g, w in by.items()} for d, by in c.weights.items()}
    certain = {d: {"best": -5.0, "others": -5.0} for d in c.weights}
    localizer.calibration = Calibration(c.mean, c.scale, zero, certain)
    unsure = localizer.localize("The pose is west of a gray pole.", k=2)
    assert unsure[0].p_within["10"] == pytest.approx(1 / (1 + np.exp(5)))
    assert any(w.startswith("fits nowhere well: no answer is within 10 m") for w in unsure.warnings)
    even = {d: {"best": 0.0, "others": 0.0} for d in c.weights}
    localizer.calibration = Calibration(c.mean, c.scale, zero, even)
    result = localizer.localize("The pose is west of a gray pole.", k=2)
    assert not any("fits nowhere" in w for w in result.warnings)


def test_evaluate_reports_calibration(tiny_data, tiny_calibrated, tmp_path):
    coarse, fine, _ = tiny_calibrated
    conf = config.EvaluateConfig(phrasing="free")
    summaries = json.loads(
        evaluate.main(conf, tiny_data, coarse, fine, "test", tmp_path).read_text()
    )
    table = summaries["calibration"]
    assert set(table) == {"fine", "fine_free", "fine_free_omitted"}
    # the ranked answers and, beside them, the same positions in the coarse order
    recall = summaries["recall"]
    assert {"fine_coarse_order", "fine_free_coarse_order", "fine_free_omitted_coarse_order"} <= set(
        recall
    )
    top = {k: max(by_eps.values()) for k, by_eps in recall["fine"].items()}
    assert top["10"] == max(recall["fine_coarse_order"]["10"].values())  # the same top-10
    for variant in table.values():
        for distance in ("5", "10"):
            best = variant[distance]["best_answer"]
            assert 0 <= best["ece"] <= 1
            assert sum(best["count"]) == summaries["num_queries"]
    assert (tmp_path / "calibration.png").stat().st_size > 10_000
    assert "expected calibration error" in (tmp_path / "report.md").read_text()


def test_localize_cli_shows_confidence(tiny_data, tiny_calibrated, capsys):
    coarse, fine, _ = tiny_calibrated
    args = ["localize", "The pose is west of a gray pole.", "--data", str(tiny_data)]
    args += ["--coarse", str(coarse), "--fine", str(fine), "--k", "2"]
    assert cli_main(args) == 0
    table = capsys.readouterr().out
    assert "within 10 m" in table and "%" in table
    assert cli_main(args + ["--json"]) == 0
    answers = json.loads(capsys.readouterr().out)["answers"]
    assert 0 <= answers[0]["p_within"]["10"] <= 1


def test_calibrate_cli_refuses_bad_input(tiny_data, tiny_calibrated, tmp_path, capsys):
    coarse, fine, _ = tiny_calibrated
    args = ["calibrate", "--data", str(tiny_data), "--coarse", str(coarse), "--fine", str(fine)]
    assert cli_main(args + ["--out", str(tmp_path), "--set", "min_hints=0"]) == 2
    assert "min_hints" in capsys.readouterr().err
    assert cli_main(args + ["--out", str(tmp_path), "--set", "distances=[5]"]) == 2
    assert "unknown key" in capsys.readouterr().err
    assert not (tmp_path / "calibration.json").exists()


def test_calibration_phrasings_leave_colours_out(tiny_data, tiny_calibrated):
    from text2pos.evaluation.calibrate import training_phrasings
    from text2pos.language.reader import read_description

    coarse, fine, _ = tiny_calibrated
    localizer = Localizer.load(tiny_data, coarse, fine, split="val")

    def colour_share(omit: float) -> float:
        conf = config.CalibrateConfig(omit_color=omit)
        hints = [
            h
            for row in training_phrasings(localizer, conf)
            if row is not None
            for sentence in row
            for h in read_description(sentence).hints
        ]
        assert len(hints) > 50
        return float(np.mean([h.color is not None for h in hints]))

    kept, none = colour_share(0.0), colour_share(1.0)  # some hints have no colour to say
    assert kept > 0.5 and none == 0.0
    assert 0.65 * kept < colour_share(0.2) < 0.92 * kept
    with pytest.raises(ConfigError, match="omit_color"):
        config.CalibrateConfig(omit_color=1.5)

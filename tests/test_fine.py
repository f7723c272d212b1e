import pytest
import torch

from text2pos.config import ConfigError
from text2pos.models.fine import (
    HintMatcher,
    HintRegressor,
    PublishedHintMatcher,
    log_sinkhorn,
    matching_loss,
)


def masks(m_valid, n_valid, m, n):
    hint = torch.arange(m)[None] < torch.tensor(m_valid)[:, None]
    obj = torch.arange(n)[None] < torch.tensor(n_valid)[:, None]
    return hint, obj


@pytest.mark.parametrize("grad", [True, False])
def test_sinkhorn_marginals_with_padding(grad):
    torch.manual_seed(0)
    hint_mask, object_mask = masks([6, 4], [16, 9], 6, 16)
    scores = torch.randn(2, 6, 16) * 3
    with torch.set_grad_enabled(grad):
        p = log_sinkhorn(scores, torch.tensor(0.5), hint_mask, object_mask, iterations=200).exp()
    for b, (m, n) in enumerate([(6, 16), (4, 9)]):
        torch.testing.assert_close(p[b, :m].sum(-1), torch.ones(m), atol=1e-4, rtol=0)
        torch.testing.assert_close(p[b, :, :n].sum(-2), torch.ones(n), atol=1e-4, rtol=0)
        assert p[b, -1].sum().item() == pytest.approx(n, abs=1e-3)  # dustbin row
        assert p[b, :, -1].sum().item() == pytest.approx(m, abs=1e-3)  # dustbin column
        assert p[b, m:-1].sum().item() < 1e-6 and p[b, :, n:-1].sum().item() < 1e-6  # padding
    assert torch.isfinite(p).all()


@pytest.mark.parametrize("spread", [1.0, 10.0, 40.0])
def test_sinkhorn_without_gradients_is_the_log_form(spread):
    """Without gradients the iterations run in the scaling form (float64); they must give
    the log form's assignment, padding included, for small and very large scores."""
    torch.manual_seed(1)
    hint_mask, object_mask = masks([6, 3, 6], [16, 9, 1], 6, 16)
    scores = torch.randn(3, 6, 16) * spread
    dustbin = torch.tensor(0.7)
    log_form = log_sinkhorn(scores, dustbin, hint_mask, object_mask)
    with torch.no_grad():
        scaling_form = log_sinkhorn(scores, dustbin, hint_mask, object_mask)
    rows = torch.cat([hint_mask, torch.ones(3, 1, dtype=torch.bool)], 1)
    cols = torch.cat([object_mask, torch.ones(3, 1, dtype=torch.bool)], 1)
    valid = rows[:, :, None] & cols[:, None, :]
    # The log form is float32: a log mass near 0 is a sum of scores and potentials of
    # |scores| (up to ~3 spread) that cancel, so it carries rounding of ~eps |scores|, which
    # exp turns into that much absolute error on a mass near 1: allow 4 eps max |scores|
    # (spread 40: 6.4e-5; 1e-5 for the small spreads).
    atol = max(1e-5, 4 * torch.finfo(torch.float32).eps * scores.abs().max().item())
    torch.testing.assert_close(scaling_form.exp(), log_form.detach().exp(), atol=atol, rtol=0)
    real = valid & (log_form.detach() > -30)  # log values where the mass is not ~0
    torch.testing.assert_close(scaling_form[real], log_form.detach()[real], atol=1e-3, rtol=0)
    assert torch.isfinite(scaling_form).all() and (scaling_form[~valid] < -1e8).all()


def test_sinkhorn_finds_the_obvious_matching():
    scores = torch.full((1, 3, 4), -5.0)
    scores[0, 0, 2] = scores[0, 1, 0] = scores[0, 2, 3] = 5.0
    hint_mask, object_mask = masks([3], [4], 3, 4)
    p = log_sinkhorn(scores, torch.tensor(0.0), hint_mask, object_mask, 100).exp()
    assert p[0, :3, :4].argmax(-1).tolist() == [2, 0, 3]


def test_matching_loss_hand_case():
    # assignment that puts all mass on the ground truth: loss 0
    log_p = torch.full((1, 3, 4), -30.0)
    log_p[0, 0, 1] = 0.0  # hint 0 -> instance 1
    log_p[0, 1, 3] = 0.0  # hint 1 -> dustbin
    log_p[0, 2, 0] = 0.0  # dustbin row: instance 0 unmatched
    log_p[0, 2, 2] = 0.0  # instance 2 unmatched
    hint_mask, object_mask = masks([2], [3], 2, 3)
    gt = torch.tensor([[1, -1]])
    assert matching_loss(log_p, gt, hint_mask, object_mask).item() == pytest.approx(0.0)
    # moving hint 0's truth to instance 0 costs 30 on one of its 4 terms
    assert matching_loss(
        log_p, torch.tensor([[0, -1]]), hint_mask, object_mask
    ).item() == pytest.approx((30 + 0 + 30) / 4)


def fine_inputs(b=2, m=6, n=16, d=32):
    torch.manual_seed(1)
    hint_mask, object_mask = masks([6, 5][:b], [16, 7][:b], m, n)
    return {
        "hints": torch.randn(b, m, d),
        "hint_mask": hint_mask,
        "objects": torch.randn(b, n, d),
        "object_mask": object_mask,
        "centers": torch.rand(b, n, 2),
    }


def assert_loss_reaches_the_dustbin(model, out, data):
    loss = matching_loss(
        out["log_assignment"],
        torch.tensor([[0, 1, -1, 2, 3, 4], [0, -1, 1, 2, 3, -1]]),
        data["hint_mask"],
        data["object_mask"],
    )
    loss.backward()
    assert model.dustbin.grad is not None


def test_matcher_outputs_and_padding():
    model = HintMatcher(32).eval()
    data = fine_inputs()
    out = model(data)
    assert out["log_assignment"].shape == (2, 7, 17)
    assert out["matches"].shape == (2, 6) and out["position"].shape == (2, 2)
    assert (out["matches"][1, 5] == -1).item()  # a padded hint never matches
    assert (out["matches"][1] < 7).all()  # never a padded instance
    padded = {k: v.clone() for k, v in data.items()}
    padded["objects"][1, 7:] = 50.0
    padded["centers"][1, 7:] = -3.0
    torch.testing.assert_close(model(padded)["position"], out["position"], atol=1e-4, rtol=1e-4)
    assert_loss_reaches_the_dustbin(model, out, data)


def test_published_matcher_size_outputs_and_padding():
    # 6 self- and 6 cross-attention layers at 128 dimensions: 1.98 M parameters, as published
    layers = PublishedHintMatcher(128, layers=6).layers
    assert len(layers) == 12 and sum(p.numel() for p in layers.parameters()) == 1_982_976
    torch.manual_seed(0)
    model = PublishedHintMatcher(32, layers=2)
    data = fine_inputs()
    padded = {k: v.clone() for k, v in data.items()}
    padded["objects"][1, 7:] = 50.0
    padded["centers"][1, 7:] = -3.0
    padded["hints"][1, 5] = -20.0
    for mode in (model.train, model.eval):  # BatchNorm's batch statistics skip padding too
        mode()
        out = model(data)
        assert out["log_assignment"].shape == (2, 7, 17) and out["position"].shape == (2, 2)
        assert (out["matches"][1, 5] == -1).item() and (out["matches"][1] < 7).all()
        torch.testing.assert_close(model(padded)["position"], out["position"])
        # a match is mutual: the instance's best hint is the hint
        probability = out["log_assignment"][:, :-1, :-1].exp()
        for b, m in (out["matches"] >= 0).nonzero().tolist():
            n = out["matches"][b, m]
            assert probability[b, :, n].argmax().item() == m
    assert_loss_reaches_the_dustbin(model, out, data)


def test_regressor_outputs_and_padding():
    model = HintRegressor(32).eval()
    data = fine_inputs()
    out = model(data)["position"]
    assert out.shape == (2, 2)
    padded = {k: v.clone() for k, v in data.items()}
    padded["objects"][1, 7:] = 50.0
    padded["hints"][1, 5:] = 50.0
    torch.testing.assert_close(model(padded)["position"], out, atol=1e-4, rtol=1e-4)


def overfit_fine(kind, tiny_data, tiny_pointnet, steps=200):
    import numpy as np

    from text2pos import config
    from text2pos.inputs.database import description_hints, load_split, object_batch
    from text2pos.inputs.text import TextInputs
    from text2pos.models.fine import FineModel
    from text2pos.models.text import build_vocabulary
    from text2pos.training.fine import batch_loss, fine_samples

    split = load_split(tiny_data, "train", tiny_pointnet)
    vocab = build_vocabulary(sorted(set(split.desc_hints.ravel().tolist())))
    text = TextInputs("lstm", vocab)
    torch.manual_seed(0)
    conf = config.FineConfig(model=config.FineModelConfig(kind=kind))
    model = FineModel(conf.model, len(vocab), split.features.shape[-1])
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    d = np.arange(24)
    rows, matches, pose = fine_samples(split, d, 16, None)
    hints = description_hints(split, d)
    cells = object_batch(split, rows)
    offsets = torch.from_numpy(split.desc_best_offset_center[d])
    for _ in range(steps):
        loss = batch_loss(model, model, text(hints), cells, matches, pose, offsets)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        out = model(text(hints), cells)
    centre_error = ((pose - 0.5).norm(dim=-1) * 30).mean().item()
    error = ((out["position"] - pose).norm(dim=-1) * 30).mean().item()
    accuracy = (out["matches"] == matches).float().mean().item() if "matches" in out else None
    return error, centre_error, accuracy


def test_matcher_overfits_tiny_set(tiny_data, tiny_pointnet):
    error, centre_error, accuracy = overfit_fine("matcher", tiny_data, tiny_pointnet)
    assert accuracy >= 0.95  # near-perfect hint-to-instance matching (dustbin included)
    assert error < 0.6 * centre_error


def test_regressor_overfits_tiny_set(tiny_data, tiny_pointnet):
    error, centre_error, _ = overfit_fine("regressor", tiny_data, tiny_pointnet)
    assert error < 1.0 and error < 0.3 * centre_error


@pytest.mark.parametrize(
    "preset, model",
    [("paper", {}), ("best", {}), ("paper", {"published_layers": False, "offset_weight": 1.0})],
)
def test_fine_presets_train_end_to_end(preset, model, tiny_data, tiny_pointnet, tmp_path):
    from text2pos import config
    from text2pos.models.fine import FineModel
    from text2pos.training import fine

    conf = config.replace(config.FINE_PRESETS[preset], epochs=1, warmup_epochs=0.5, model=model)
    path = fine.main(conf, tiny_data, tiny_pointnet, tmp_path / "run")
    payload = torch.load(path, weights_only=True)
    assert payload["kind"] == "fine" and payload["config"] == config.to_dict(conf)
    assert payload["metrics"]["val"]["mean_error_m"] > 0
    model = FineModel(
        conf.model, len(payload["extra"]["vocabulary"]), payload["extra"]["feature_dim"]
    )
    model.load_state_dict(payload["state_dict"])


def test_published_hints_are_the_mean_of_the_lstm_states():
    from text2pos.models.text import LSTMTextEncoder

    torch.manual_seed(0)
    encoder = LSTMTextEncoder(12, 8, describe=False, mean_states=True).eval()
    assert encoder.out is None
    tokens = torch.randint(3, 12, (2, 6, 5))
    hints = encoder({"tokens": tokens})["hints"]
    states = encoder.encode_hints(tokens.reshape(12, 5)).reshape(2, 6, 16)
    torch.testing.assert_close(hints, (states[..., :8] + states[..., 8:]) / 2)
    with pytest.raises(ValueError, match="mean_states"):
        LSTMTextEncoder(12, 8, mean_states=True)


def test_low_warmup_holds_the_warmup_rate_then_the_rate():
    from text2pos import config
    from text2pos.training.loop import learning_rate_schedule

    conf = config.replace(config.FINE_PRESETS["paper"], epochs=5, lr=3e-4)
    assert conf.schedule == "low_warmup" and conf.warmup_epochs == 3.0
    optimizer = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=conf.lr)
    schedule = learning_rate_schedule(optimizer, conf, steps_per_epoch=2)
    rates = []
    for _ in range(10):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        schedule.step()
    assert rates[:6] == pytest.approx([1e-5] * 6) and rates[6:] == pytest.approx([3e-4] * 4)
    with pytest.raises(ConfigError, match="low_warmup"):
        config.replace(config.COARSE_PRESETS["paper"], schedule="low_warmup")


def test_a_crowded_cell_is_cut_by_the_keep_rule(tiny_data, tiny_pointnet):
    import numpy as np

    from text2pos.inputs.database import (
        description_hints,
        hint_positions,
        inference_rows,
        load_split,
    )
    from text2pos.labels import CLASS_NAMES, PUBLISHED_CLASS_ORDER, named_class
    from text2pos.training.fine import fine_samples

    split = load_split(tiny_data, "train", tiny_pointnet)
    d = np.arange(split.num_descriptions)
    hints, cells, n = description_hints(split, d), split.desc_cell[d], 4
    stored = inference_rows(split, cells, hints, n, "stored_order")
    hinted = inference_rows(split, cells, hints, n)
    for c, sentences, kept_stored, kept_hinted in zip(cells, hints, stored, hinted):
        start, stop = split.cell_offsets[c], split.cell_offsets[c + 1]
        classes = [CLASS_NAMES[k] for k in split.class_index[start:stop]]
        # naive reference: the published code's class order, then as stored
        order = sorted(
            range(stop - start), key=lambda j: (PUBLISHED_CLASS_ORDER.index(classes[j]), j)
        )
        assert (kept_stored - start).tolist() == order[:n]
        named = {CLASS_NAMES[named_class(s)] for s in sentences}
        wanted = min(n, sum(k in named for k in classes))
        assert all(classes[j - start] in named for j in kept_hinted[:wanted])
    # the published cut loses hinted objects that the hinted classes' cut keeps
    cut = (hint_positions(split, d, stored) >= 0).sum()
    assert cut < (hint_positions(split, d, hinted) >= 0).sum()
    # training keeps every hinted object first, then the others in the stored order, so
    # the rows do not depend on the random stream
    few = d[:30]
    a, matches, _ = fine_samples(split, few, 8, np.random.default_rng(0), keep="stored_order")
    b, _, _ = fine_samples(split, few, 8, np.random.default_rng(1), keep="stored_order")
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    truth = split.desc_hint_cell_object[few]
    for rows, objects, c, m in zip(a, truth, split.desc_cell[few], matches):
        start = split.cell_offsets[c]
        first = list(dict.fromkeys(int(j) for j in objects if j >= 0))
        assert (rows[: len(first)] - start).tolist() == first[:8]
        assert ((m >= 0) == torch.from_numpy(objects >= 0)).all()


def test_keep_rule_is_checked():
    from text2pos import config

    with pytest.raises(config.ConfigError, match="keep"):
        config.FineModelConfig(keep="nearest")
    assert config.FINE_PRESETS["paper"].model.keep == "stored_order"
    assert config.FINE_PRESETS["best"].model.keep == "hinted_classes"

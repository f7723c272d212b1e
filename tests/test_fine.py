import pytest
import torch

from text2pos.models.fine import HintMatcher, HintRegressor, log_sinkhorn, matching_loss


def masks(m_valid, n_valid, m, n):
    hint = torch.arange(m)[None] < torch.tensor(m_valid)[:, None]
    obj = torch.arange(n)[None] < torch.tensor(n_valid)[:, None]
    return hint, obj


def test_sinkhorn_marginals_with_padding():
    torch.manual_seed(0)
    hint_mask, object_mask = masks([6, 4], [16, 9], 6, 16)
    scores = torch.randn(2, 6, 16) * 3
    p = log_sinkhorn(scores, torch.tensor(0.5), hint_mask, object_mask, iterations=200).exp()
    for b, (m, n) in enumerate([(6, 16), (4, 9)]):
        torch.testing.assert_close(p[b, :m].sum(-1), torch.ones(m), atol=1e-4, rtol=0)
        torch.testing.assert_close(p[b, :, :n].sum(-2), torch.ones(n), atol=1e-4, rtol=0)
        assert p[b, -1].sum().item() == pytest.approx(n, abs=1e-3)  # dustbin row
        assert p[b, :, -1].sum().item() == pytest.approx(m, abs=1e-3)  # dustbin column
        assert p[b, m:-1].sum().item() < 1e-6 and p[b, :, n:-1].sum().item() < 1e-6  # padding
    assert torch.isfinite(p).all()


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
    loss = matching_loss(
        out["log_assignment"],
        torch.tensor([[0, 1, -1, 2, 3, 4], [0, -1, 1, 2, 3, -1]]),
        data["hint_mask"],
        data["object_mask"],
    )
    loss.backward()
    assert model.dustbin.grad is not None


def test_regressor_outputs_and_padding():
    model = HintRegressor(32).eval()
    data = fine_inputs()
    out = model(data)["position"]
    assert out.shape == (2, 2)
    padded = {k: v.clone() for k, v in data.items()}
    padded["objects"][1, 7:] = 50.0
    padded["hints"][1, 5:] = 50.0
    torch.testing.assert_close(model(padded)["position"], out, atol=1e-4, rtol=1e-4)

import numpy as np
import pytest
import torch

from tests.conftest import TINY_PRETRAIN
from text2pos import config
from text2pos.errors import InputError
from text2pos.inputs.objects import normalize_object
from text2pos.labels import CLASS_NAMES
from text2pos.models.checkpoint import load_checkpoint, save_checkpoint
from text2pos.models.ops import rotate_z
from text2pos.models.pointnet2 import ObjectClassifier, PointNet2


def test_pointnet_shapes():
    conf = config.PointNetConfig()
    net = PointNet2(conf)
    out = net(torch.rand(5, conf.num_points, 6))
    assert out.shape == (5, conf.feature_dim)
    logits = ObjectClassifier(conf, len(CLASS_NAMES))(
        torch.rand(5, conf.num_points, 6), torch.zeros(5, 3)
    )
    assert logits.shape == (5, len(CLASS_NAMES))


def test_normalize_object():
    xyz = np.array([[0.0, 0, 0], [2, 0, 0], [0, 4, 0], [2, 4, 1]])
    unit, log_size = normalize_object(xyz)
    assert np.isclose(np.linalg.norm(unit, axis=1).max(), 1.0)
    np.testing.assert_allclose(unit.mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(np.exp(log_size) - 0.05, [2, 4, 1])


def test_rotate_z():
    p = torch.tensor([[[1.0, 0, 0, 0.5, 0.5, 0.5]]])
    r = rotate_z(p, torch.tensor([np.pi / 2]))
    torch.testing.assert_close(r[0, 0, :3], torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(r[..., 3:], p[..., 3:])


@pytest.fixture(scope="module")
def pointnet_run(tiny_pointnet):
    return tiny_pointnet


def test_pretraining_learns(pointnet_run):
    ckpt = torch.load(pointnet_run, weights_only=True)
    metrics = ckpt["metrics"]["val"]
    # well above always answering the most frequent class
    assert metrics["accuracy"] > 0.5 and metrics["mean_class_accuracy"] > 0.4
    assert ckpt["config"] == config.to_dict(TINY_PRETRAIN)
    model = ObjectClassifier(
        config.from_dict(config.PretrainConfig, ckpt["config"]).model, len(CLASS_NAMES)
    )
    model.load_state_dict(ckpt["state_dict"])


def test_checkpoint_errors(pointnet_run, tmp_path):
    with pytest.raises(InputError, match="a pointnet checkpoint, expected coarse"):
        load_checkpoint(pointnet_run, "coarse")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a text2pos checkpoint"):
        load_checkpoint(bad, "pointnet")
    with pytest.raises(InputError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt", "pointnet")
    old = tmp_path / "old.pt"
    save_checkpoint(old, "pointnet", {}, {})
    payload = torch.load(old, weights_only=True)
    payload["format_version"] = 0
    torch.save(payload, old)
    with pytest.raises(InputError, match="format version 0"):
        load_checkpoint(old, "pointnet")

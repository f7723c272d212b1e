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


def test_groupings_serve_every_rotation():
    # Sampling and grouping read distances only: computed on the object as it is, they
    # give the features that the rotated object gives from scratch.
    torch.manual_seed(0)
    net = PointNet2(config.PointNetConfig()).eval()
    points = torch.rand(6, 256, 6) * 2 - 1
    groupings = net.groupings(points[..., :3])
    with torch.no_grad():
        for angle in (0.7, 2.0, -2.9):
            rotated = rotate_z(points, torch.full((6,), angle))
            for (c, g), (c_r, g_r) in zip(groupings, net.groupings(rotated[..., :3])):
                assert torch.equal(c, c_r) and torch.equal(g, g_r)
            torch.testing.assert_close(net(rotated, groupings), net(rotated))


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


def test_cell_objects_share_samples_of_the_same_points(tiny_data, tiny_pointnet):
    """A distinct object (same source, same points) is sampled and encoded once; every row
    of it gets those features, and rows of other point sets get their own."""
    import hashlib

    from text2pos.dataset import schema
    from text2pos.inputs.features import scene_features
    from text2pos.inputs.objects import scene_objects
    from text2pos.models.checkpoint import load_model

    name = schema.read_splits(tiny_data)["val"][0]
    scene = schema.Scene(tiny_data, name)
    objects = scene_objects(scene, 64, seed=0)
    keys = []
    for c in range(scene.num_cells):
        a, b = scene.cells["object_offsets"][c], scene.cells["object_offsets"][c + 1]
        for j, o in enumerate(scene.cells["object_source"][a:b]):
            idx = scene.cell_object_points(c, j)
            keys.append((int(o), hashlib.sha256(idx.tobytes()).hexdigest()))
    distinct = objects["distinct"]
    assert len(distinct) == len(keys) and len(objects["points"]) == len(set(keys))
    assert len(set(keys)) < len(keys)  # overlapping cells do hold the same objects
    first_key_of = {}
    for d, key in zip(distinct, keys):
        assert first_key_of.setdefault(int(d), key) == key  # one distinct object, one point set
    assert len(first_key_of) == len(set(keys))  # and each point set one distinct object
    copies = scene_objects(scene, 64, seed=0, share=False)
    assert len(copies["points"]) == len(keys)
    np.testing.assert_array_equal(copies["center"], objects["center"])

    features = scene_features(tiny_data, name, tiny_pointnet, rotations=1)["features"]
    model, conf, _ = load_model(tiny_pointnet, "pointnet")
    shared = scene_objects(scene, conf.model.num_points, seed=0)  # as the cache samples
    rows = np.flatnonzero(shared["distinct"] == np.bincount(shared["distinct"]).argmax())[:3]
    with torch.no_grad():
        expected = model.backbone(torch.from_numpy(shared["points"][shared["distinct"][rows]]))
    for r, e in zip(rows, expected):
        torch.testing.assert_close(
            torch.from_numpy(features[0, r].astype(np.float32)), e, atol=2e-2, rtol=2e-3
        )
    # the other cached rotations: the object turned about z by 2 pi r / R
    rotated = scene_features(tiny_data, name, tiny_pointnet)["features"]
    assert rotated.shape[0] == conf.rotations > 1
    np.testing.assert_array_equal(rotated[0], features[0])
    points = torch.from_numpy(shared["points"][shared["distinct"][rows]])
    for r in range(1, conf.rotations):
        angle = torch.full((len(rows),), 2 * np.pi * r / conf.rotations)
        with torch.no_grad():
            expected = model.backbone(rotate_z(points, angle))
        torch.testing.assert_close(
            torch.from_numpy(rotated[r, rows].astype(np.float32)), expected, atol=2e-2, rtol=2e-3
        )

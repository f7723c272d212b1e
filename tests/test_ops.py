"""Fast point ops against naive references (pytorch3d's pattern)."""

import numpy as np
import pytest
import torch

from text2pos.models.ops import ball_query, farthest_point_sample, gather, knn


def fps_naive(xyz: np.ndarray, k: int, n_valid: int) -> list[int]:
    picked = [0]
    dist = np.full(n_valid, np.inf)
    for _ in range(k - 1):
        dist = np.minimum(dist, ((xyz[:n_valid] - xyz[picked[-1]]) ** 2).sum(1))
        picked.append(int(dist.argmax()))
    return picked


def ball_naive(xyz, center, radius, k, n_valid):
    inside = [i for i in range(n_valid) if ((xyz[i] - center) ** 2).sum() <= radius**2][:k]
    if not inside:
        return [0] * k
    return inside + [inside[0]] * (k - len(inside))


@pytest.mark.parametrize("seed", range(3))
def test_fps_matches_naive_with_padding(seed):
    g = torch.Generator().manual_seed(seed)
    xyz = torch.rand(4, 50, 3, generator=g)
    lengths = torch.tensor([50, 30, 12, 7])
    idx = farthest_point_sample(xyz, 6, lengths)
    for b in range(4):
        n = int(lengths[b])
        if n >= 6:
            assert idx[b].tolist() == fps_naive(xyz[b].numpy(), 6, n)
        assert (idx[b] < n).all()  # never a padding point


@pytest.mark.parametrize("seed", range(3))
def test_ball_query_matches_naive(seed):
    g = torch.Generator().manual_seed(seed)
    xyz = torch.rand(3, 40, 3, generator=g)
    lengths = torch.tensor([40, 25, 9])
    centers = xyz[:, :5]
    idx = ball_query(xyz, centers, 0.3, 8, lengths)
    for b in range(3):
        for s in range(5):
            expected = ball_naive(xyz[b].numpy(), centers[b, s].numpy(), 0.3, 8, int(lengths[b]))
            assert idx[b, s].tolist() == expected


def test_knn_and_gather():
    x = torch.tensor([[[0.0], [1.0], [5.0], [6.0]]])
    mask = torch.tensor([[True, True, True, False]])
    idx = knn(x, 2, mask)
    assert idx[0].tolist() == [[0, 1], [1, 0], [2, 1], [2, 1]]
    assert gather(x, idx)[0, 2].tolist() == [[5.0], [1.0]]

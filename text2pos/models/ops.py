"""Point-cloud ops in plain torch: farthest point sampling, ball query, k nearest neighbours,
rotation about z.

Dense padded batches: ``xyz`` is (B, N, 3) with ``lengths`` (B,) valid points per row; the
rows past ``lengths[b]`` are padding and never returned. These replace torch_geometric's
``fps``/``radius``/``knn``, which need compiled extensions not available here.
"""

from __future__ import annotations

import torch


def _valid(lengths: torch.Tensor | None, b: int, n: int, device) -> torch.Tensor:
    if lengths is None:
        return torch.ones(b, n, dtype=torch.bool, device=device)
    return torch.arange(n, device=device)[None] < lengths[:, None]


def farthest_point_sample(
    xyz: torch.Tensor, k: int, lengths: torch.Tensor | None = None
) -> torch.Tensor:
    """Indices (B, k) of k points per row, each the farthest from those picked before.

    Starts from the first point of every row (deterministic). Rows with fewer than k valid
    points repeat their picks once every valid point is taken.
    """
    b, n, _ = xyz.shape
    valid = _valid(lengths, b, n, xyz.device)
    picked = torch.zeros(b, k, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device)
    dist = dist.masked_fill(~valid, -1.0)
    last = torch.zeros(b, dtype=torch.long, device=xyz.device)
    rows = torch.arange(b, device=xyz.device)
    for i in range(k):
        picked[:, i] = last
        d = ((xyz - xyz[rows, last][:, None]) ** 2).sum(-1)
        dist = torch.where(valid, torch.minimum(dist, d), dist)
        last = dist.argmax(-1)
    return picked


def ball_query(
    xyz: torch.Tensor,
    centers: torch.Tensor,
    radius: float,
    k: int,
    lengths: torch.Tensor | None = None,
) -> torch.Tensor:
    """For each center, the indices (B, S, k) of the first k points (in index order) within
    ``radius``; missing slots repeat the first neighbour found (the center itself is always
    within radius when centers are points of xyz), as in PointNet++."""
    b, n, _ = xyz.shape
    valid = _valid(lengths, b, n, xyz.device)
    d2 = torch.cdist(centers, xyz) ** 2
    inside = (d2 <= radius**2) & valid[:, None, :]
    order = torch.arange(n, device=xyz.device).expand_as(inside)
    candidates = torch.where(inside, order, torch.full_like(order, n))
    first = candidates.topk(min(k, n), dim=-1, largest=False).values
    if first.shape[-1] < k:
        first = torch.cat([first, first.new_full((*first.shape[:-1], k - n), n)], -1)
    fill = first[..., :1].expand_as(first)
    first = torch.where(first == n, fill, first)
    # A center with no neighbour at all (padding) points at index 0.
    return torch.where(first == n, torch.zeros_like(first), first)


def knn(x: torch.Tensor, k: int, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Indices (B, N, k) of each row's k nearest rows (itself included) in feature space,
    among the valid ones (``mask`` (B, N) True where valid)."""
    d = torch.cdist(x, x)
    if mask is not None:
        d = d.masked_fill(~mask[:, None, :], float("inf"))
    return d.topk(min(k, x.shape[1]), dim=-1, largest=False).indices


def gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points (B, N, C), idx (B, ...) -> (B, ..., C)."""
    b = points.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(points, 1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


def rotate_z(points: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate the xyz of points (B, N, 6) about z by angle (B,) radians."""
    c, s = torch.cos(angle)[:, None], torch.sin(angle)[:, None]
    x, y = points[..., 0], points[..., 1]
    return torch.cat([torch.stack([c * x - s * y, s * x + c * y], -1), points[..., 2:]], -1)

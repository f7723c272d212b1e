"""Instance encoder (Text2Pos Sec. 4.1): semantic, colour and position embeddings fused by a
projection MLP into one embedding per in-cell instance."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from text2pos.models.layers import batchnorm_mlp, mlp, scatter_rows


class InstanceEncoder(nn.Module):
    """Embeds each instance of a padded batch of cells.

    The semantic embedding comes from frozen, cached PointNet++ features; colour and
    position each go through a 3-layer MLP of the same width; the three are concatenated and
    projected by a 3-layer MLP. ``with_size`` adds a 3-layer MLP on the instance's log extent
    and log point count (later methods' point-count embedding).
    """

    def __init__(self, feature_dim: int, dim: int, with_size: bool = False) -> None:
        super().__init__()
        self.semantic = nn.Linear(feature_dim, dim)
        self.color = mlp([3, dim, dim, dim], last_activation=False)
        self.position = mlp([3, dim, dim, dim], last_activation=False)
        self.size = mlp([4, dim, dim, dim], last_activation=False) if with_size else None
        parts = 4 if with_size else 3
        self.project = mlp([parts * dim, dim, dim, dim], last_activation=False)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Inputs (B cells, N instances padded):
            ``features`` (B, N, F) PointNet++ features; ``rgb`` (B, N, 3) mean colour in
            [0, 1]; ``center`` (B, N, 3) mean point in the cell frame; ``log_size`` (B, N, 3);
            ``log_count`` (B, N). Padded rows may hold anything; masks are applied later.
        Returns:
            (B, N, dim) instance embeddings.
        """
        parts = [
            self.semantic(batch["features"]),
            self.color(batch["rgb"]),
            self.position(batch["center"]),
        ]
        if self.size is not None:
            parts.append(
                self.size(torch.cat([batch["log_size"], batch["log_count"][..., None]], -1))
            )
        return self.project(torch.cat(parts, dim=-1))


class PublishedInstanceEncoder(nn.Module):
    """The published Text2Pos code's object encoder: the PointNet++ features through one
    layer, colour and position each through two (64 wide, then ``dim``), every layer
    with BatchNorm and ReLU; each of the three normalised to unit length, concatenated and
    merged by one more such layer. Padding rows stay zero."""

    def __init__(self, feature_dim: int, dim: int) -> None:
        super().__init__()
        self.semantic = batchnorm_mlp([feature_dim, dim])
        self.color = batchnorm_mlp([3, 64, dim])
        self.position = batchnorm_mlp([3, 64, dim])
        self.merge = batchnorm_mlp([3 * dim, dim])

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Inputs as ``InstanceEncoder``'s and ``mask`` (B, N), True for real instances.
        Returns (B, N, dim) instance embeddings (zero on padding rows)."""
        mask = batch["mask"]
        parts = [
            F.normalize(branch(batch[key][mask].float()), dim=-1)
            for branch, key in (
                (self.semantic, "features"),
                (self.color, "rgb"),
                (self.position, "center"),
            )
        ]
        return scatter_rows(self.merge(torch.cat(parts, dim=-1)), mask)

"""PointNet++ (Qi et al., NeurIPS 2017), single-scale grouping, in plain torch.

Text2Pos encodes every instance's points (xyz + rgb) with a PointNet++ backbone pretrained
on object classification. Steps of the backbone:
1. set abstraction levels: farthest point sampling picks centres, a ball query groups their
   neighbours, a shared MLP embeds each neighbour (relative xyz + features), max pooling;
2. a global level: a shared MLP on all remaining centres and max pooling to one vector.
"""

from __future__ import annotations

import torch
from torch import nn

from text2pos.config import PointNetConfig
from text2pos.models.layers import mlp
from text2pos.models.ops import ball_query, farthest_point_sample, gather

Grouping = tuple[torch.Tensor, torch.Tensor]  # centre indices (B, S), neighbours (B, S, K)


class SetAbstraction(nn.Module):
    def __init__(self, centers: int, radius: float, neighbors: int, in_dim: int, widths) -> None:
        super().__init__()
        self.centers, self.radius, self.neighbors = centers, radius, neighbors
        # The last ReLU comes after the max pooling (they commute, ReLU being monotone):
        # on S centres instead of their S x K neighbours.
        self.mlp = mlp([in_dim + 3, *widths], last_activation=False)

    def grouping(self, xyz: torch.Tensor) -> Grouping:
        """Farthest point sampling and the ball query of xyz (B, N, 3): the indices of the
        centres (B, S) and of each centre's neighbours (B, S, K). They depend on distances
        only, so a rotation of the points leaves them as they are."""
        centers = farthest_point_sample(xyz, self.centers)
        return centers, ball_query(xyz, gather(xyz, centers), self.radius, self.neighbors)

    def forward(
        self, xyz: torch.Tensor, features: torch.Tensor, grouping: Grouping | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), features (B, N, C) -> centres (B, S, 3), features (B, S, C');
        ``grouping`` (of ``self.grouping``) is computed here when not given."""
        center_index, group = self.grouping(xyz) if grouping is None else grouping
        centers = gather(xyz, center_index)
        relative = (gather(xyz, group) - centers[:, :, None]) / self.radius
        grouped = torch.cat([relative, gather(features, group)], dim=-1)
        return centers, torch.relu(self.mlp(grouped).max(dim=2).values)


class PointNet2(nn.Module):
    """Object points -> one feature vector.

    ``forward(points, groupings=None)``: points (B, N, 6), xyz in the object's unit sphere
    and rgb in [0, 1], optionally their ``groupings`` -> features (B, feature_dim).
    """

    def __init__(self, conf: PointNetConfig) -> None:
        super().__init__()
        self.conf = conf
        levels, in_dim = [], 3
        for c, r, k, w in zip(conf.centers, conf.radii, conf.neighbors, conf.widths):
            levels.append(SetAbstraction(c, r, k, in_dim, w))
            in_dim = w[-1]
        self.levels = nn.ModuleList(levels)
        self.global_mlp = mlp(
            [in_dim + 3, *conf.global_widths, conf.feature_dim], last_activation=False
        )

    def groupings(self, xyz: torch.Tensor) -> list[Grouping]:
        """Every level's grouping of objects xyz (B, N, 3); the same for any rotation of
        them about z (or any axis), so one serves all rotations of an object."""
        out = []
        for level in self.levels:
            out.append(level.grouping(xyz))
            xyz = gather(xyz, out[-1][0])
        return out

    def forward(
        self, points: torch.Tensor, groupings: list[Grouping] | None = None
    ) -> torch.Tensor:
        xyz, features = points[..., :3], points[..., 3:]
        for i, level in enumerate(self.levels):
            xyz, features = level(xyz, features, None if groupings is None else groupings[i])
        return self.global_mlp(torch.cat([xyz, features], dim=-1)).max(dim=1).values


class ObjectClassifier(nn.Module):
    """PointNet++ with a class head, for pretraining on the dataset's objects.

    ``forward(points, log_size)``: points (B, N, 6), log_size (B, 3) log of the object's
    extent in metres (the unit-sphere normalisation removes size) -> logits (B, classes).
    """

    def __init__(self, conf: PointNetConfig, num_classes: int) -> None:
        super().__init__()
        self.backbone = PointNet2(conf)
        self.head = mlp([conf.feature_dim + 3, 128, num_classes], last_activation=False)

    def forward(self, points: torch.Tensor, log_size: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([torch.relu(self.backbone(points)), log_size], dim=-1))

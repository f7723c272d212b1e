"""Building blocks shared by the models."""

from __future__ import annotations

import torch
from torch import nn


def mlp(dims: list[int], last_activation: bool = True) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last one if asked). The ReLUs
    work in place: a linear layer's backward pass needs its input, not its output, and the
    copy they save is the largest tensor of PointNet++'s grouped points."""
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2 or last_activation:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def transformer(dim: int, layers: int, heads: int = 4) -> nn.TransformerEncoder:
    """Pre-norm self-attention layers (no dropout, feed-forward width 2 * dim) with a final
    LayerNorm; no positional encoding: the sets it reads (hints, instances) have no order."""
    layer = nn.TransformerEncoderLayer(
        dim, heads, 2 * dim, dropout=0.0, batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(dim), enable_nested_tensor=False)


def batchnorm_mlp(dims: list[int]) -> nn.Sequential:
    """The published Text2Pos code's MLP: every linear layer followed by BatchNorm and a
    ReLU, the last one too. Run it on the rows of real objects only (``x[mask]``, then
    ``scatter_rows``): padding rows would enter the batch statistics."""
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers += [nn.Linear(dims[i], dims[i + 1]), nn.BatchNorm1d(dims[i + 1]), nn.ReLU()]
    return nn.Sequential(*layers)


def scatter_rows(rows: torch.Tensor, mask: torch.Tensor, fill: float = 0.0) -> torch.Tensor:
    """The rows (R, C) computed for the True entries of ``mask`` (...), placed back:
    (..., C), ``fill`` where ``mask`` is False."""
    out = rows.new_full((*mask.shape, rows.shape[-1]), fill)
    out[mask] = rows
    return out

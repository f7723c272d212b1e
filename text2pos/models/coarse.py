"""Coarse localization (Text2Pos Sec. 4.1): text-to-cell retrieval.

A description and a cell are embedded into one space; cells are ranked by cosine
similarity. Cell encoders: the paper's EdgeConv over the instance embeddings followed by
max pooling, or a transformer over the instances (optionally with relative positions).
Text: the paper's word and hint LSTMs, the hints optionally through a transformer instead
of the second LSTM, or a head over frozen sentence embeddings. Losses: the paper's
bidirectional pairwise ranking loss (margin 0.35) or symmetric InfoNCE with a temperature.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from text2pos.config import CoarseModelConfig
from text2pos.models.instance import InstanceEncoder, PublishedInstanceEncoder
from text2pos.models.layers import batchnorm_mlp, mlp, scatter_rows, transformer
from text2pos.models.ops import gather, knn
from text2pos.models.text import LSTMTextEncoder, SentenceHintEncoder


class EdgeConvCellEncoder(nn.Module):
    """EdgeConv (Wang et al., TOG 2019): h_i = max_j MLP([x_i, x_j - x_i]) over the k nearest
    instances j in embedding space, then max pooling over the cell's instances. A cell with
    fewer than k instances takes all of them: padding rows are never neighbours, so a cell's
    embedding does not depend on the batch it is in."""

    def __init__(self, dim: int, k: int = 8) -> None:
        super().__init__()
        self.k = k
        self.edge = mlp([2 * dim, dim, dim])
        self.out = nn.Linear(dim, dim)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, center: torch.Tensor | None = None
    ) -> torch.Tensor:
        """x (B, N, D) instance embeddings, mask (B, N) True for real instances -> (B, D)
        (``center``, the positions, is not read: they are in ``x`` already)."""
        idx = knn(x, self.k, mask)  # (B, N, k)
        real = torch.gather(mask, 1, idx.flatten(1)).view_as(idx)  # (B, N, k)
        # The first layer on [x_i, x_j - x_i] is x_i (W_c - W_o)^T + x_j W_o^T + b: computed
        # once per instance and summed per edge, it costs k times less than on the edges.
        first = self.edge[0]
        w_center, w_offset = first.weight.split(x.shape[-1], dim=1)
        own = F.linear(x, w_center - w_offset, first.bias)  # (B, N, D)
        h = own[:, :, None] + gather(F.linear(x, w_offset), idx)  # (B, N, k, D)
        h = self.edge[1:](h)
        h = h.masked_fill(~real[..., None], float("-inf")).max(dim=2).values
        h = h.masked_fill(~mask[..., None], float("-inf")).max(dim=1).values
        return self.out(h)


class PublishedEdgeConvCellEncoder(nn.Module):
    """The published Text2Pos code's cell encoder: one EdgeConv (the k nearest objects in
    embedding space, itself included; max over them) whose MLP on [x_i, x_j - x_i] has
    BatchNorm and ReLU after both layers, max pooling over the cell's objects, then two
    more such layers. BatchNorm sees the edges of real objects only."""

    def __init__(self, dim: int, k: int = 8) -> None:
        super().__init__()
        self.k = k
        self.edge = batchnorm_mlp([2 * dim, dim, dim])
        self.out = batchnorm_mlp([dim, dim, dim])

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, center: torch.Tensor | None = None
    ) -> torch.Tensor:
        """x (B, N, D) instance embeddings, mask (B, N) True for real instances -> (B, D)
        (``center`` is not read)."""
        idx = knn(x, self.k, mask)  # (B, N, k)
        real = torch.gather(mask, 1, idx.flatten(1)).view_as(idx) & mask[..., None]
        own = x[:, :, None].expand(-1, -1, idx.shape[-1], -1)
        edges = torch.cat([own, gather(x, idx) - own], dim=-1)[real]  # (E, 2D)
        h = scatter_rows(self.edge(edges), real, float("-inf")).max(dim=2).values
        h = h.masked_fill(~mask[..., None], float("-inf")).max(dim=1).values
        return self.out(h)


class RelativeAttentionLayer(nn.Module):
    """A pre-norm transformer layer whose attention logits get an additive bias (B, heads,
    N, N). Written out because the no-grad fast path of ``nn.TransformerEncoderLayer``
    (torch 2.13, CPU) returns NaN for any non-zero float mask."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.ff = nn.Sequential(nn.Linear(dim, 2 * dim), nn.ReLU(), nn.Linear(2 * dim, dim))

    def forward(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """x (B, N, D), bias (B, heads, N, N) added to the attention logits -> (B, N, D)."""
        b, n, d = x.shape
        qkv = self.qkv(self.norm1(x)).view(b, n, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)
        attended = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)
        x = x + self.proj(attended.transpose(1, 2).reshape(b, n, d))
        return x + self.ff(self.norm2(x))


class TransformerCellEncoder(nn.Module):
    """Self-attention over the cell's instances (padding masked), then max pooling. With
    ``relative_positions`` each head's attention logit of instance i for instance j gets a
    learned bias of their offset ``center_j - center_i``: how objects lie to each other,
    which the descriptions speak of, whatever the cell's frame."""

    def __init__(
        self, dim: int, layers: int = 2, heads: int = 4, relative_positions: bool = False
    ) -> None:
        super().__init__()
        if relative_positions:
            self.relative = mlp([3, dim // 4, heads], last_activation=False)
            self.layers = nn.ModuleList(RelativeAttentionLayer(dim, heads) for _ in range(layers))
            self.norm = nn.LayerNorm(dim)
        else:
            self.relative = None
            self.transformer = transformer(dim, layers, heads)
        self.out = nn.Linear(dim, dim)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, center: torch.Tensor | None = None
    ) -> torch.Tensor:
        """x (B, N, D) instance embeddings, mask (B, N) True for real instances, center
        (B, N, 3) their positions in the cell frame (read with ``relative_positions``)
        -> (B, D)."""
        if self.relative is None:
            h = self.transformer(x, src_key_padding_mask=~mask)
        else:
            offsets = center[:, None, :, :] - center[:, :, None, :]  # (B, N, N, 3): j - i
            bias = self.relative(offsets).permute(0, 3, 1, 2)  # (B, heads, N, N)
            bias = bias.masked_fill(~mask[:, None, None, :], float("-inf"))
            h = x
            for layer in self.layers:
                h = layer(h, bias)
            h = self.norm(h)
        h = h.masked_fill(~mask[..., None], float("-inf")).max(dim=1).values
        return self.out(h)


class CoarseModel(nn.Module):
    """Text and cell branches of the retrieval model, and its training loss."""

    def __init__(self, conf: CoarseModelConfig, vocabulary_size: int, feature_dim: int) -> None:
        super().__init__()
        self.conf = conf
        if conf.published_layers:
            self.instances = PublishedInstanceEncoder(feature_dim, conf.dim)
            self.cell = PublishedEdgeConvCellEncoder(conf.dim, conf.edgeconv_k)
        else:
            self.instances = InstanceEncoder(feature_dim, conf.dim, with_size=conf.size_embedding)
            if conf.cell_encoder == "edgeconv":
                self.cell = EdgeConvCellEncoder(conf.dim, conf.edgeconv_k)
            else:
                self.cell = TransformerCellEncoder(
                    conf.dim, conf.layers, relative_positions=conf.relative_positions
                )
        if conf.text_encoder == "lstm":
            self.text = LSTMTextEncoder(
                vocabulary_size, conf.dim, conf.hint_aggregation, conf.layers
            )
        else:
            self.text = SentenceHintEncoder(conf.sentence_dim, conf.dim, conf.layers)
        # The InfoNCE temperature is learned from ``initial_temperature`` and kept above
        # ``temperature_floor``: a low fixed temperature from the first step collapses the
        # embeddings of template text. Frozen for the ranking loss (DDP: no unused parameter).
        self.log_temperature = nn.Parameter(
            torch.tensor(math.log(conf.initial_temperature)), requires_grad=conf.loss == "infonce"
        )

    def temperature(self) -> torch.Tensor:
        return self.log_temperature.clamp(min=math.log(self.conf.temperature_floor)).exp()

    def forward(
        self, text: dict[str, torch.Tensor], cells: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """Inputs: ``text``, the inputs of ``encode_text`` for B descriptions; ``cells``, the
        inputs of ``encode_cells`` for their B cells.
        Returns: ``text`` (B, dim) and ``cells`` (B, dim) unit embeddings."""
        return {"text": self.encode_text(text), "cells": self.encode_cells(cells)}

    def encode_cells(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Cells: the inputs of ``InstanceEncoder`` and ``mask`` (B, N) -> (B, dim), unit norm."""
        instances = self.instances(batch)
        if self.conf.published_layers:  # the published code's unit object embeddings
            instances = F.normalize(instances, dim=-1)
        cells = self.cell(instances, batch["mask"], batch["center"])
        return F.normalize(cells, dim=-1)

    def encode_text(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Descriptions: ``tokens`` (B, H, L), ``hint_states`` (B, H, 2 * dim) or
        ``hint_embeddings`` (B, H, S) -> (B, dim), unit norm."""
        return F.normalize(self.text(batch)["description"], dim=-1)

    def loss(self, outputs: dict[str, torch.Tensor], same: torch.Tensor) -> torch.Tensor:
        """The configured loss of ``forward``'s outputs for B matching pairs; ``same`` (B, B)
        is True where cell j is a right answer for description i (those pairs are not negatives)."""
        if self.conf.loss == "ranking":
            return ranking_loss(outputs["text"], outputs["cells"], same, self.conf.margin)
        return info_nce_loss(outputs["text"], outputs["cells"], same, self.temperature())


def ranking_loss(
    text: torch.Tensor, cells: torch.Tensor, same: torch.Tensor, margin: float
) -> torch.Tensor:
    """The paper's bidirectional pairwise ranking loss (Kiros et al.), summed over the
    negatives and averaged over the batch.

    text, cells: (B, D) unit embeddings of matching pairs; same (B, B) True where cell j is
    a right answer for description i (those are not negatives).
    """
    sim = text @ cells.T
    positive = sim.diagonal()
    negatives = ~same
    text_to_cell = (margin - positive[:, None] + sim).clamp(min=0) * negatives
    cell_to_text = (margin - positive[None, :] + sim).clamp(min=0) * negatives
    return (text_to_cell.sum() + cell_to_text.sum()) / len(text)


def info_nce_loss(
    text: torch.Tensor,
    cells: torch.Tensor,
    same: torch.Tensor,
    temperature: float | torch.Tensor,
) -> torch.Tensor:
    """Symmetric InfoNCE: cross-entropy of each description over the batch's cells and of
    each cell over the descriptions; the off-diagonal pairs of ``same`` are left out."""
    logits = (text @ cells.T) / temperature
    off_diagonal_same = same & ~torch.eye(len(text), dtype=torch.bool, device=text.device)
    logits = logits.masked_fill(off_diagonal_same, float("-inf"))
    target = torch.arange(len(text), device=text.device)
    return (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)) / 2

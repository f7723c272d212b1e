"""Fine localization (Text2Pos Sec. 4.2): the position inside a retrieved cell.

Paper's model (``HintMatcher``), after SuperGlue (Sarlin et al., CVPR 2020):
1. hints and the cell's instances are embedded (text and instance encoders);
2. blocks of self-attention (within hints, within instances) and cross-attention (between
   them) exchange context;
3. scores <hint, instance> / sqrt(D), plus a learned dustbin score, go through log-space
   Sinkhorn optimal transport, giving a partial assignment;
4. a hint is matched to its best instance if that assignment exceeds a threshold (0.2);
5. a 3-layer MLP regresses, from each hint's descriptor, the translation from its instance
   centre to the position; the position is the mean over matched hints of centre + translation.

Matching-free model (``HintRegressor``), after Text2Loc: hints cross-attend to the
instances and an MLP regresses the position directly.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from text2pos.config import FineModelConfig
from text2pos.models.instance import InstanceEncoder, PublishedInstanceEncoder
from text2pos.models.layers import mlp, scatter_rows
from text2pos.models.text import LSTMTextEncoder, SentenceHintEncoder

NEG = -1e9  # a finite -inf, so that masked rows and columns give no NaN


def log_sinkhorn(
    scores: torch.Tensor,
    dustbin: torch.Tensor,
    hint_mask: torch.Tensor,
    object_mask: torch.Tensor,
    iterations: int = 50,
) -> torch.Tensor:
    """Log-space Sinkhorn with a dustbin row and column (SuperGlue's optimal transport).

    Args:
        scores: (B, M, N) hint-to-instance scores.
        dustbin: () score of matching to the dustbin.
        hint_mask: (B, M), object_mask: (B, N): True for real hints / instances.
    Returns:
        (B, M+1, N+1) log assignment: each real hint's row (dustbin column included) and
        each real instance's column (dustbin row included) sum to 1; the dustbin row sums
        to n and the dustbin column to m (m, n: the real counts). Padded rows and columns
        carry no mass.
    """
    b, m_max, n_max = scores.shape
    m = hint_mask.sum(-1).to(scores.dtype)
    n = object_mask.sum(-1).to(scores.dtype)
    couplings = torch.full((b, m_max + 1, n_max + 1), 0.0, dtype=scores.dtype, device=scores.device)
    couplings[:, :m_max, :n_max] = scores
    couplings[:, :m_max, n_max] = dustbin
    couplings[:, m_max, :n_max] = dustbin
    couplings[:, m_max, n_max] = dustbin
    rows = torch.cat([hint_mask, torch.ones_like(hint_mask[:, :1])], 1)
    cols = torch.cat([object_mask, torch.ones_like(object_mask[:, :1])], 1)
    valid = rows[:, :, None] & cols[:, None, :]
    couplings = couplings.masked_fill(~valid, NEG)
    norm = -(m + n).log()
    log_mu = torch.where(rows, norm[:, None], torch.full_like(rows, NEG, dtype=scores.dtype))
    log_mu[:, m_max] = n.log() + norm
    log_nu = torch.where(cols, norm[:, None], torch.full_like(cols, NEG, dtype=scores.dtype))
    log_nu[:, n_max] = m.log() + norm
    if not torch.is_grad_enabled():
        return _scaling_sinkhorn(couplings, log_mu, log_nu, iterations) - norm[:, None, None]
    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    for _ in range(iterations):
        u = log_mu - torch.logsumexp(couplings + v[:, None, :], dim=2)
        v = log_nu - torch.logsumexp(couplings + u[:, :, None], dim=1)
    return couplings + u[:, :, None] + v[:, None, :] - norm[:, None, None]


def _scaling_sinkhorn(
    couplings: torch.Tensor, log_mu: torch.Tensor, log_nu: torch.Tensor, iterations: int
) -> torch.Tensor:
    """The same iterations as ``log_sinkhorn``'s, exponentiated (Cuturi's scaling form) in
    float64: two batched products per iteration instead of two log-sum-exps, about 4 times
    faster on a query's ten cells. Used without gradients (inference, validation); the
    log form stays for training, whose backward pass it keeps stable."""
    c = couplings.double()
    shift = c.amax(dim=(1, 2), keepdim=True)
    k = (c - shift).exp()
    mu, nu = log_mu.double().exp()[..., None], log_nu.double().exp()[..., None]
    tiny = torch.finfo(torch.float64).tiny  # padded rows and columns: 0 / 0 would be NaN
    v = torch.ones_like(nu)
    for _ in range(iterations):
        u = mu / torch.bmm(k, v).clamp_min(tiny)
        v = nu / torch.bmm(k.transpose(1, 2), u).clamp_min(tiny)
    log_assignment = c - shift + u.log() + v.log().transpose(1, 2)
    return log_assignment.clamp_min(NEG).to(couplings.dtype)


def place(
    log_assignment: torch.Tensor,
    data: dict[str, torch.Tensor],
    translation: torch.Tensor,
    threshold: float,
    mutual: bool = False,
) -> dict[str, torch.Tensor]:
    """The matches and the position of a matcher's assignment: a real hint is matched to
    its best instance when the assignment exceeds ``threshold`` (and, ``mutual``, the
    instance's best hint is the hint); the position is the mean over the matched hints of
    the instance's centre plus the hint's ``translation`` (B, M, 2), the cell's centre when
    nothing matched. ``data`` holds ``hint_mask`` and ``centers`` (``HintMatcher``'s
    inputs). Returns ``HintMatcher``'s outputs."""
    probability = log_assignment[:, :-1, :-1].exp()
    confidence, best = probability.max(dim=-1)
    matched = (confidence > threshold) & data["hint_mask"]
    if mutual:
        best_hint = probability.max(dim=1).indices  # (B, N)
        hints = torch.arange(best.shape[1], device=best.device)
        matched &= torch.gather(best_hint, 1, best) == hints
    matches = torch.where(matched, best, torch.full_like(best, -1))
    centers = torch.gather(data["centers"], 1, best[..., None].expand(-1, -1, 2))
    estimates = (centers + translation) * matched[..., None]
    count = matched.sum(-1, keepdim=True)
    position = torch.where(
        count > 0, estimates.sum(1) / count.clamp(min=1), torch.full_like(estimates[:, 0], 0.5)
    )
    return {
        "log_assignment": log_assignment,
        "matches": matches,
        "confidence": confidence,
        "translation": translation,
        "position": position,
    }


class AttentionBlock(nn.Module):
    """Self-attention within each set, then cross-attention between the sets (pre-norm)."""

    def __init__(self, dim: int, heads: int = 4) -> None:
        super().__init__()
        self.self_hint = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.self_object = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.cross_hint = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.cross_object = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norms = nn.ModuleList([nn.LayerNorm(dim) for _ in range(4)])

    def forward(self, hints, objects, hint_mask, object_mask):
        h, o = self.norms[0](hints), self.norms[1](objects)
        hints = hints + self.self_hint(h, h, h, key_padding_mask=~hint_mask)[0]
        objects = objects + self.self_object(o, o, o, key_padding_mask=~object_mask)[0]
        h, o = self.norms[2](hints), self.norms[3](objects)
        hints = hints + self.cross_hint(h, o, o, key_padding_mask=~object_mask)[0]
        objects = objects + self.cross_object(o, h, h, key_padding_mask=~hint_mask)[0]
        return hints, objects


class HintMatcher(nn.Module):
    """The paper's fine model: attention, optimal-transport matching, translation regressor."""

    def __init__(
        self, dim: int, blocks: int = 2, sinkhorn_iterations: int = 50, threshold: float = 0.2
    ) -> None:
        super().__init__()
        self.blocks = nn.ModuleList([AttentionBlock(dim) for _ in range(blocks)])
        self.dustbin = nn.Parameter(torch.tensor(1.0))
        self.translation = mlp([dim, dim, dim, 2], last_activation=False)
        self.iterations, self.threshold, self.dim = sinkhorn_iterations, threshold, dim

    def forward(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Inputs:
            ``hints`` (B, M, D) hint embeddings; ``hint_mask`` (B, M);
            ``objects`` (B, N, D) instance embeddings; ``object_mask`` (B, N);
            ``centers`` (B, N, 2) instance centres in the cell frame ([0, 1]).
        Returns:
            ``log_assignment`` (B, M+1, N+1); ``matches`` (B, M) instance index per hint or
            -1; ``confidence`` (B, M); ``translation`` (B, M, 2) centre-to-position per hint;
            ``position`` (B, 2) in the cell frame (the cell centre when nothing matched).
        """
        hints, objects = data["hints"], data["objects"]
        for block in self.blocks:
            hints, objects = block(hints, objects, data["hint_mask"], data["object_mask"])
        scores = torch.einsum("bmd,bnd->bmn", hints, objects) / self.dim**0.5
        log_assignment = log_sinkhorn(
            scores, self.dustbin, data["hint_mask"], data["object_mask"], self.iterations
        )
        translation = self.translation(data["hints"])
        return place(log_assignment, data, translation, self.threshold)


class AttentionalPropagation(nn.Module):
    """SuperGlue's layer, as the published Text2Pos code has it: multi-head attention of
    ``x`` to ``source``, then an MLP (linear, BatchNorm, ReLU, linear) on [x, message]
    whose output is added to ``x``. BatchNorm sees the real rows of ``x`` only."""

    def __init__(self, dim: int, heads: int = 4) -> None:
        super().__init__()
        self.attention = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.mlp = nn.Sequential(
            nn.Linear(2 * dim, 2 * dim), nn.BatchNorm1d(2 * dim), nn.ReLU(), nn.Linear(2 * dim, dim)
        )
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, x, source, x_mask, source_mask):
        """x (B, M, D), source (B, N, D), masks (B, M), (B, N) -> x updated (B, M, D)."""
        message = self.attention(x, source, source, key_padding_mask=~source_mask)[0]
        delta = self.mlp(torch.cat([x, message], dim=-1)[x_mask])
        return x + scatter_rows(delta, x_mask)


class PublishedHintMatcher(nn.Module):
    """The published Text2Pos code's fine model: ``layers`` pairs of SuperGlue layers,
    self-attention then cross-attention, each layer's weights shared by the hints and the
    instances; a final projection; scores through log-space Sinkhorn with a learned
    dustbin; a hint matched to an instance when each is the other's best and the
    assignment exceeds ``threshold``; the translation from an instance's centre to the
    position regressed by a small MLP from the hint's own (normalised) encoding."""

    def __init__(
        self, dim: int, layers: int = 6, sinkhorn_iterations: int = 50, threshold: float = 0.2
    ) -> None:
        super().__init__()
        self.layers = nn.ModuleList([AttentionalPropagation(dim) for _ in range(2 * layers)])
        self.final_projection = nn.Linear(dim, dim)
        self.dustbin = nn.Parameter(torch.tensor(1.0))
        self.translation = mlp([dim, dim // 2, 2], last_activation=False)
        self.iterations, self.threshold, self.dim = sinkhorn_iterations, threshold, dim

    def forward(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Inputs and outputs as ``HintMatcher``'s."""
        hints, objects = data["hints"], data["objects"]
        hint_mask, object_mask = data["hint_mask"], data["object_mask"]
        for i, layer in enumerate(self.layers):
            if i % 2 == 0:  # self-attention
                hints, objects = (
                    layer(hints, hints, hint_mask, hint_mask),
                    layer(objects, objects, object_mask, object_mask),
                )
            else:  # cross-attention
                hints, objects = (
                    layer(hints, objects, hint_mask, object_mask),
                    layer(objects, hints, object_mask, hint_mask),
                )
        hints, objects = self.final_projection(hints), self.final_projection(objects)
        scores = torch.einsum("bmd,bnd->bmn", hints, objects) / self.dim**0.5
        log_assignment = log_sinkhorn(scores, self.dustbin, hint_mask, object_mask, self.iterations)
        translation = self.translation(data["hints"])
        return place(log_assignment, data, translation, self.threshold, mutual=True)


def matching_loss(
    log_assignment: torch.Tensor,
    gt_matches: torch.Tensor,
    hint_mask: torch.Tensor,
    object_mask: torch.Tensor,
) -> torch.Tensor:
    """SuperGlue's loss: the negative log assignment at the ground truth: each real hint at
    its instance or the dustbin (``gt_matches`` (B, M), -1: unmatched), each real instance
    no hint points to at the dustbin row. Averaged over the terms."""
    b, m1, n1 = log_assignment.shape
    m, n = m1 - 1, n1 - 1
    target = torch.where(gt_matches >= 0, gt_matches, torch.full_like(gt_matches, n))
    hint_terms = torch.gather(log_assignment[:, :m], 2, target[..., None])[..., 0]
    hint_loss = -(hint_terms * hint_mask).sum()
    claimed = torch.zeros(b, n + 1, dtype=torch.bool, device=gt_matches.device)
    claimed.scatter_(1, target, hint_mask)
    free_objects = object_mask & ~claimed[:, :n]
    object_loss = -(log_assignment[:, m, :n] * free_objects).sum()
    return (hint_loss + object_loss) / (hint_mask.sum() + free_objects.sum()).clamp(min=1)


class HintRegressor(nn.Module):
    """Matching-free fine model: hints cross-attend to the instances; max pooling; an MLP
    regresses the position."""

    def __init__(self, dim: int, layers: int = 2, heads: int = 4) -> None:
        super().__init__()
        layer = nn.TransformerDecoderLayer(
            dim, heads, 2 * dim, dropout=0.0, batch_first=True, norm_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, layers, norm=nn.LayerNorm(dim))
        self.head = mlp([dim, dim, dim, 2], last_activation=False)

    def forward(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Inputs as ``HintMatcher`` (``centers`` unused: the instance embeddings carry them).
        Returns ``position`` (B, 2) in the cell frame."""
        h = self.decoder(
            data["hints"],
            data["objects"],
            tgt_key_padding_mask=~data["hint_mask"],
            memory_key_padding_mask=~data["object_mask"],
        )
        h = h.masked_fill(~data["hint_mask"][..., None], float("-inf")).max(dim=1).values
        return {"position": self.head(h) + 0.5}


class FineModel(nn.Module):
    """Instance and text encoders with the matcher or the regressor on top."""

    def __init__(self, conf: FineModelConfig, vocabulary_size: int, feature_dim: int) -> None:
        super().__init__()
        self.conf = conf
        if conf.published_layers:
            self.instances = PublishedInstanceEncoder(feature_dim, conf.dim)
        else:
            self.instances = InstanceEncoder(feature_dim, conf.dim, with_size=conf.size_embedding)
        if conf.text_encoder == "lstm":
            self.text = LSTMTextEncoder(
                vocabulary_size, conf.dim, describe=False, mean_states=conf.published_layers
            )
        else:
            self.text = SentenceHintEncoder(conf.sentence_dim, conf.dim, describe=False)
        if conf.published_layers:
            self.head = PublishedHintMatcher(
                conf.dim, conf.blocks, conf.sinkhorn_iterations, conf.threshold
            )
        elif conf.kind == "matcher":
            self.head = HintMatcher(conf.dim, conf.blocks, conf.sinkhorn_iterations, conf.threshold)
        else:
            self.head = HintRegressor(conf.dim, conf.blocks)

    def forward(
        self, text: dict[str, torch.Tensor], cells: dict[str, torch.Tensor], repeats: int = 1
    ) -> dict[str, torch.Tensor]:
        """``text``: the text encoder's inputs for B / ``repeats`` descriptions of H hints;
        ``cells``: a padded batch of B cells (the layout of ``InstanceEncoder`` and ``mask``
        (B, N)), ``repeats`` consecutive cells per description (the top-k cells of a query
        share its text encoding). Returns the head's outputs (``HintMatcher`` or
        ``HintRegressor``) and ``hint_mask`` (B, H), True for the real hints (all of them:
        every description of a batch has H hints)."""
        hints = self.text(text)["hints"].repeat_interleave(repeats, dim=0)
        objects = self.instances(cells)
        if self.conf.published_layers:  # the published code's unit hint and object embeddings
            hints, objects = F.normalize(hints, dim=-1), F.normalize(objects, dim=-1)
        data = {
            "hints": hints,
            "hint_mask": torch.ones(hints.shape[:2], dtype=torch.bool, device=hints.device),
            "objects": objects,
            "object_mask": cells["mask"],
            "centers": cells["center"][..., :2],
        }
        return {**self.head(data), "hint_mask": data["hint_mask"]}

    def loss(
        self,
        outputs: dict[str, torch.Tensor],
        object_mask: torch.Tensor,
        matches: torch.Tensor,
        pose: torch.Tensor,
        offsets: torch.Tensor,
    ) -> torch.Tensor:
        """The training loss of ``forward``'s outputs. Regressor: squared error of the
        position. Matcher: SuperGlue's matching loss plus ``offset_weight`` times the squared
        error of the translations of the hints with a ground-truth match.

        ``object_mask`` (B, N) the cells' real instances; ``matches`` (B, H) each hint's
        instance (-1: unmatched); ``pose`` (B, 2) and ``offsets`` (B, H, 2) (pose minus the
        matched instance's centre; with ``published_layers``, of every hint: minus the hinted
        object's centre for a hint without a match) in the cell frame."""
        if self.conf.kind == "regressor":
            return ((outputs["position"] - pose) ** 2).sum(-1).mean()
        loss = matching_loss(outputs["log_assignment"], matches, outputs["hint_mask"], object_mask)
        if self.conf.published_layers:  # the mean squared error of every hint's translation
            return loss + self.conf.offset_weight * ((outputs["translation"] - offsets) ** 2).mean()
        matched = matches >= 0
        if matched.any():
            translation_error = ((outputs["translation"] - offsets) ** 2).sum(-1)[matched].mean()
            loss = loss + self.conf.offset_weight * translation_error
        return loss

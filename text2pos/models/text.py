"""Text encoders: the paper's word embeddings + bidirectional LSTM, and a small trained head
over frozen sentence embeddings of each hint (MiniLM), as later methods do with T5."""

from __future__ import annotations

import re

import numpy as np
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from text2pos.models.layers import transformer

PAD, UNK, PERIOD = "<pad>", "<unk>", "."
PERIOD_ID = 2  # the vocabulary's third word, after PAD and UNK


def tokenize(text: str) -> list[str]:
    """Lower-case words and full stops: ``"The pose is on-top of a gray pole."`` ->
    ``["the", "pose", "is", "on-top", "of", "a", "gray", "pole", "."]``."""
    return re.findall(r"[a-z0-9]+(?:-[a-z0-9]+)*|\.", text.lower())


def build_vocabulary(sentences: list[str]) -> list[str]:
    """``[PAD, UNK, PERIOD, words...]``, words sorted, so the same hints give the same
    vocabulary (the full stop sorts before every word, so it was third before it was fixed
    there)."""
    words = sorted({w for s in sentences for w in tokenize(s)} - {PERIOD})
    return [PAD, UNK, PERIOD, *words]


def encode_tokens(sentences: list[str], vocabulary: list[str], length: int = 16) -> torch.Tensor:
    """(S, length) token ids; unknown words map to UNK, short hints are padded with PAD."""
    index = {w: i for i, w in enumerate(vocabulary)}
    # filled in numpy, one tensor at the end: a batch of training hints is some 400 rows
    out = np.zeros((len(sentences), length), np.int64)
    for i, s in enumerate(sentences):
        ids = [index.get(w, 1) for w in tokenize(s)][:length]
        out[i, : len(ids)] = ids
    return torch.from_numpy(out)


class LSTMTextEncoder(nn.Module):
    """Word embeddings and bidirectional LSTMs. ``aggregation`` says how a description is
    made of its hints:
    - ``"joined"`` (the published Text2Pos code): the hints' words joined into one
      sequence (full stops left out) through one bidirectional LSTM; the description is
      the mean of its last forward and backward states;
    - ``"lstm"``: each hint's words through the word LSTM, then the hints through a second
      bidirectional LSTM and a linear layer;
    - ``"transformer"``: the word LSTM's hints through self-attention and max pooling, as
      later methods do (Text2Loc's hierarchical transformer).
    Without ``describe`` (the fine model's, which reads each hint on its own) there is no
    description, nor the layers that make it; ``mean_states`` then gives each hint as the
    mean of its last forward and backward states (the published fine model) instead of
    through a linear layer."""

    def __init__(
        self,
        vocabulary_size: int,
        dim: int,
        aggregation: str = "lstm",
        layers: int = 2,
        describe: bool = True,
        mean_states: bool = False,
    ) -> None:
        super().__init__()
        self.embed = nn.Embedding(vocabulary_size, dim, padding_idx=0)
        self.word_lstm = nn.LSTM(dim, dim, batch_first=True, bidirectional=True)
        self.aggregation = aggregation if describe else None
        if self.aggregation == "joined":
            self.out = None
            return
        if self.aggregation == "lstm":
            self.hint_lstm = nn.LSTM(2 * dim, dim, batch_first=True, bidirectional=True)
        elif self.aggregation == "transformer":
            self.hint_inp = nn.Linear(2 * dim, dim)
            self.hint_transformer = transformer(dim, layers)
        if mean_states and describe:
            raise ValueError("mean_states: for hints read on their own (describe=False)")
        # the hints as the mean of the word LSTM's last states (the published fine model),
        # or through a linear layer
        if mean_states:
            self.out = None
        elif self.aggregation == "transformer":
            self.out = nn.Linear(dim, dim)
        else:
            self.out = nn.Linear(2 * dim, dim)

    def encode_hints(self, tokens: torch.Tensor) -> torch.Tensor:
        """The word LSTM's final states (S, 2 * dim) of S hints, ``tokens`` (S, L)."""
        lengths = (tokens > 0).sum(-1).clamp(min=1)
        if not torch.is_grad_enabled():
            # Without gradients one packed sequence is the fastest on CPU: for the 3 new
            # hints of a query, 1.8 ms against 10.9 ms one length at a time (1 thread).
            packed = pack_padded_sequence(
                self.embed(tokens), lengths.cpu(), batch_first=True, enforce_sorted=False
            )
            _, (state, _) = self.word_lstm(packed)
            return torch.cat([state[0], state[1]], dim=-1)
        # In training, hints of each length run as one dense batch, without padding: a
        # few lengths per batch, and a faster backward pass than a packed sequence's.
        rows, states = [], []
        for length in lengths.unique().tolist():
            same = (lengths == length).nonzero()[:, 0]
            _, (state, _) = self.word_lstm(self.embed(tokens[same, :length]))
            rows.append(same)
            states.append(torch.cat([state[0], state[1]], dim=-1))
        return torch.cat(states)[torch.cat(rows).argsort()]

    def encode_joined(self, tokens: torch.Tensor) -> torch.Tensor:
        """Descriptions (B, dim) of ``tokens`` (B, H, L): the words of all H hints in order,
        without padding or full stops, through the word LSTM; the mean of its last forward
        and backward states."""
        b, h, length = tokens.shape
        words = tokens.reshape(b, h * length)
        keep = (words != 0) & (words != PERIOD_ID)
        lengths = keep.sum(-1).clamp(min=1)
        # the kept words of each row moved to its front, in order (a stable sort of ~keep)
        order = torch.sort((~keep).to(torch.int8), dim=-1, stable=True).indices
        joined = torch.gather(words * keep, 1, order)[:, : int(lengths.max())]
        packed = pack_padded_sequence(
            self.embed(joined), lengths.cpu(), batch_first=True, enforce_sorted=False
        )
        _, (state, _) = self.word_lstm(packed)
        return state.mean(dim=0)

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Inputs: ``tokens`` (B, H, L) word ids (0 = padding), or (not for ``"joined"``)
        ``hint_states`` (B, H, 2 * dim), the hints already through ``encode_hints``.
        Returns: ``hints`` (B, H, dim) (not for ``"joined"``) and, with ``describe``,
        ``description`` (B, dim)."""
        if self.aggregation == "joined":
            return {"description": self.encode_joined(batch["tokens"])}
        if "hint_states" in batch:
            hint = batch["hint_states"]
        else:
            # Descriptions share most of their hints (templates, a few hundred distinct):
            # the word LSTM runs once per distinct hint of the batch.
            b, h, length = batch["tokens"].shape
            distinct, inverse = torch.unique(
                batch["tokens"].reshape(b * h, length), dim=0, return_inverse=True
            )
            hint = self.encode_hints(distinct)[inverse].reshape(b, h, -1)
        if self.aggregation is None:
            if self.out is None:
                return {"hints": hint.unflatten(-1, (2, -1)).mean(dim=-2)}
            return {"hints": self.out(hint)}
        if self.aggregation == "transformer":
            hints = self.hint_transformer(self.hint_inp(hint))
            return {"description": self.out(hints.max(dim=1).values), "hints": hints}
        _, (state, _) = self.hint_lstm(hint)
        description = self.out(torch.cat([state[0], state[1]], dim=-1))
        return {"description": description, "hints": self.out(hint)}


class SentenceHintEncoder(nn.Module):
    """A trained head over frozen per-hint sentence embeddings: a linear map, a transformer
    over the hints of a description (no positional encoding: hint order carries nothing),
    and max pooling (without ``describe``, the fine model's, no pooling: the hints only)."""

    def __init__(
        self, sentence_dim: int, dim: int, layers: int = 2, heads: int = 4, describe: bool = True
    ) -> None:
        super().__init__()
        # Template hints are close together in the sentence space; standardising the frozen
        # embeddings (statistics of the training hints, set by ``set_statistics``) spreads
        # them out so that the head can tell them apart from the first step.
        self.register_buffer("mean", torch.zeros(sentence_dim))
        self.register_buffer("std", torch.ones(sentence_dim))
        self.inp = nn.Sequential(nn.Linear(sentence_dim, dim), nn.ReLU(), nn.Linear(dim, dim))
        self.transformer = transformer(dim, layers, heads)
        self.out = nn.Linear(dim, dim) if describe else None

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Inputs: ``hint_embeddings`` (B, H, sentence_dim).
        Returns: ``hints`` (B, H, dim) and, with ``describe``, ``description`` (B, dim)."""
        standard = (batch["hint_embeddings"] - self.mean) / self.std
        hints = self.transformer(self.inp(standard))
        if self.out is None:
            return {"hints": hints}
        return {"description": self.out(hints.max(dim=1).values), "hints": hints}

    @torch.no_grad()
    def set_statistics(self, embeddings: torch.Tensor) -> None:
        """Standardise with the mean and std (S, sentence_dim) of the training hints."""
        self.mean.copy_(embeddings.mean(0))
        self.std.copy_(embeddings.std(0).clamp(min=1e-4))

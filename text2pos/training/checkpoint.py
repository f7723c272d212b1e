"""Checkpoints: ``state_dict``, the resolved config, extras (e.g. a vocabulary), metrics and
a format version, saved so that ``torch.load(path, weights_only=True)`` loads them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from text2pos.errors import InputError

FORMAT_VERSION = 1
KINDS = ("pointnet", "coarse", "fine")


def save_checkpoint(
    path: Path,
    kind: str,
    state_dict: dict[str, torch.Tensor],
    config: dict[str, Any],
    extra: dict[str, Any] | None = None,
    metrics: dict[str, Any] | None = None,
) -> Path:
    if kind not in KINDS:
        raise ValueError(f"unknown checkpoint kind {kind!r}")
    payload = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()},
        "config": config,
        "extra": extra or {},
        "metrics": metrics or {},
    }
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(path: Path, kind: str) -> dict[str, Any]:
    """Load a checkpoint of ``kind``; a missing, foreign, wrong-kind or wrong-version file
    gets an ``InputError`` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a file that is not its own
        raise InputError(f"{path}: not a text2pos checkpoint ({type(error).__name__})") from None
    if not isinstance(payload, dict) or "format_version" not in payload or "kind" not in payload:
        raise InputError(f"{path}: not a text2pos checkpoint")
    if payload["kind"] != kind:
        raise InputError(f"{path}: a {payload['kind']} checkpoint, expected {kind}")
    if payload["format_version"] != FORMAT_VERSION:
        raise InputError(
            f"{path}: checkpoint format version {payload['format_version']}, "
            f"this text2pos reads version {FORMAT_VERSION}"
        )
    return payload

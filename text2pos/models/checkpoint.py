"""Checkpoints: ``state_dict``, the resolved config, extras (e.g. a vocabulary), metrics and
a format version, saved so that ``torch.load(path, weights_only=True)`` loads them.

Older format versions are upgraded on load, so a checkpoint keeps loading in later
versions of text2pos: version 1 kept the coarse loss and temperatures and the fine
translation weight in the training config; version 2 keeps them in the model's config
(the model owns its loss); version 3's fine model has no layers that make a description
of the hints (version 2's made one and never used it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from text2pos import config as config_module
from text2pos.errors import InputError
from text2pos.io import atomic_path
from text2pos.labels import CLASS_NAMES
from text2pos.models.coarse import CoarseModel
from text2pos.models.fine import FineModel
from text2pos.models.pointnet2 import ObjectClassifier

FORMAT_VERSION = 3
# Version 1 fields that moved into the model config, and their names there.
_V1_MODEL_FIELDS = {
    "coarse": {
        "loss": "loss",
        "margin": "margin",
        "initial_temperature": "initial_temperature",
        "temperature": "temperature_floor",
    },
    "fine": {"offset_weight": "offset_weight"},
}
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
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def _upgrade_1(payload: dict[str, Any]) -> dict[str, Any]:
    """A version 1 payload in the layout of version 2."""
    config = dict(payload.get("config") or {})
    model = dict(config.get("model") or {})
    for old, new in _V1_MODEL_FIELDS.get(payload["kind"], {}).items():
        if old in config:
            model[new] = config.pop(old)
    if "model" in config or model:
        config["model"] = model
    return {**payload, "config": config, "format_version": 2}


def _upgrade_2(payload: dict[str, Any]) -> dict[str, Any]:
    """A version 2 payload in the layout of version 3: a fine model's text encoder loses
    the weights that made the unused description."""
    state = payload["state_dict"]
    if payload["kind"] == "fine" and isinstance(state, dict):
        model = (payload.get("config") or {}).get("model") or {}
        unused = ("text.hint_lstm.",)
        if model.get("text_encoder") == "sentence":
            unused = ("text.out.",)
        state = {k: v for k, v in state.items() if not k.startswith(unused)}
    return {**payload, "state_dict": state, "format_version": 3}


_UPGRADES = {1: _upgrade_1, 2: _upgrade_2}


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
    while isinstance(payload["format_version"], int) and payload["format_version"] in _UPGRADES:
        payload = _UPGRADES[payload["format_version"]](payload)
    if payload["format_version"] != FORMAT_VERSION:
        raise InputError(
            f"{path}: checkpoint format version {payload['format_version']}, "
            f"this text2pos reads version {FORMAT_VERSION}"
        )
    return payload


def load_model(path: Path, kind: str, device: str = "cpu") -> tuple[torch.nn.Module, Any, dict]:
    """The model of a checkpoint of ``kind``, rebuilt from its config and extras, in eval
    mode on ``device``; also its resolved config and its extras. A checkpoint whose config
    or weights do not fit gets an ``InputError``."""
    payload = load_checkpoint(path, kind)
    extra = payload["extra"] if isinstance(payload["extra"], dict) else {}
    try:
        if kind == "pointnet":
            conf = config_module.from_dict(config_module.PretrainConfig, payload["config"])
            model = ObjectClassifier(conf.model, len(CLASS_NAMES))
        else:
            cls = config_module.CoarseConfig if kind == "coarse" else config_module.FineConfig
            conf = config_module.from_dict(cls, payload["config"])
            build = CoarseModel if kind == "coarse" else FineModel
            model = build(conf.model, len(extra["vocabulary"]), int(extra["feature_dim"]))
        model.load_state_dict(payload["state_dict"])
    except InputError as error:
        raise InputError(f"{path}: its config does not fit this text2pos ({error})") from None
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise InputError(f"{path}: weights or extras do not fit its config ({reason})") from None
    return model.to(device).eval(), conf, extra

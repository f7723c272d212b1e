"""Atomic writes: every file text2pos writes appears whole or not at all.

A file is written under a temporary name beside its target and renamed over it, so a run
that is killed half-way leaves the previous file (or none), never half of a new one.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from text2pos.errors import InputError


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; renamed to ``path`` on success and
    removed on failure. ``suffix`` ends the temporary name (numpy's ``savez`` appends
    ``.npz`` to names that lack it)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: Path, text: str) -> Path:
    return write_bytes(path, text.encode())


def read_json(path: Path) -> Any:
    """A JSON file's value; a missing or malformed file is a one-line ``InputError``."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: not JSON ({error})") from None


def write_json(path: Path, value: Any, sort_keys: bool = True) -> Path:
    """``value`` as indented JSON (keys sorted unless ``sort_keys`` is False)."""
    return write_text(path, json.dumps(value, indent=2, sort_keys=sort_keys) + "\n")


def save_npz(path: Path, compressed: bool = True, **arrays: np.ndarray) -> Path:
    """Arrays as an ``.npz`` that loads with ``allow_pickle=False``."""
    with atomic_path(path, ".npz") as tmp:
        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)
    return Path(path)

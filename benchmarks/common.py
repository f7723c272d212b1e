"""What every benchmark records about the machine, and how it writes its results."""

from __future__ import annotations

import argparse
import datetime
import os
import platform
from pathlib import Path

import numpy as np
import torch

from text2pos.io import write_json


def machine(device: str = "cpu") -> dict:
    """Where a figure was measured: date, device, processor, cores and torch threads."""
    return {
        "date": datetime.date.today().isoformat(),
        "device": device,
        "machine": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }


def percentiles(ms: list[float]) -> dict[str, float]:
    """The p50 and p99 of latencies in milliseconds."""
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99))}


def write_results(results: dict, path: Path) -> Path:
    """``results`` as indented JSON at ``path`` (through a temporary name); prints the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, results, sort_keys=False)
    print(f"wrote {path}")
    return path


def models_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments of a benchmark of trained models: ``--data``, ``--coarse``, ``--fine``;
    ``doc`` (the script's docstring) is its ``--help``."""
    parser = argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", required=True)
    parser.add_argument("--coarse", required=True)
    parser.add_argument("--fine", required=True)
    return parser

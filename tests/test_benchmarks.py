import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if p.name != "common.py")


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_benchmark_scripts_start(script):
    # a benchmark is run rarely and by hand: its imports and arguments at least must hold
    result = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout and "--out" in result.stdout


def test_results_are_written_whole(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from common import machine, percentiles, write_results

    path = write_results({**machine(), "value": 1.5}, tmp_path / "deep" / "r.json")
    assert percentiles(list(range(101))) == {"p50_ms": 50.0, "p99_ms": 99.0}
    written = json.loads(path.read_text())
    assert written["value"] == 1.5 and written["threads"] >= 1 and written["device"] == "cpu"
    assert [p.name for p in path.parent.iterdir()] == ["r.json"]

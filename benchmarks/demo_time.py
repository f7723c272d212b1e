"""How long `make demo` takes from a clean clone, the install from the lock included, as a
newcomer runs it: clone this checkout's HEAD into a temporary folder, `time make demo`,
and keep the wall time, the seconds of each stage the demo prints and its test recall.

Each call adds its runs to ``benchmarks/results/demo_time.json`` (``--fresh`` starts
anew), so that runs at other hours of the day make one table: the machine's speed varies
from hour to hour. Run it with nothing else running.

    python benchmarks/demo_time.py               # one run
    python benchmarks/demo_time.py --runs 2
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from common import machine, write_results

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "demo_time.json"


def parse(output: str) -> dict:
    """The seconds per stage and the test recall that the demo prints at its end."""
    stages = re.search(r"seconds per stage: (.*)", output)
    if stages is None:
        raise SystemExit("the demo printed no 'seconds per stage' line:\n" + output[-2000:])
    seconds = {
        name: float(value)
        for name, value in (item.rsplit(" ", 1) for item in stages.group(1).split(", "))
    }
    recall = {
        k: float(value) for value, k in re.findall(r"(\d\.\d+) at k=(\d+) within 5 m", output)
    }
    return {"stages_s": seconds, "recall_within_5m": recall, "inside": "OUTSIDE" not in output}


def one_run() -> dict:
    folder = Path(tempfile.mkdtemp(prefix="text2pos_demo_time_"))
    try:
        subprocess.run(["git", "clone", "-q", str(ROOT), str(folder)], check=True)
        started = datetime.datetime.now(datetime.UTC)
        start = time.perf_counter()
        run = subprocess.run(["make", "demo"], cwd=folder, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if run.returncode:
            raise SystemExit(f"make demo failed ({run.returncode}):\n{run.stderr[-2000:]}")
        result = parse(run.stdout)
        result["started_utc"] = started.strftime("%Y-%m-%d %H:%M")
        clone_head = ["git", "rev-parse", "--short", "HEAD"]
        result["commit"] = subprocess.run(
            clone_head, cwd=folder, capture_output=True, text=True, check=True
        ).stdout.strip()
        result["wall_s"] = round(wall, 1)
        # the install, the imports and the picture at the end: what the stages leave
        result["besides_stages_s"] = round(wall - sum(result["stages_s"].values()), 1)
        print(f"make demo: {wall:.0f} s, {result['recall_within_5m']}")
        return result
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS), help="the JSON to add the runs to")
    parser.add_argument("--fresh", action="store_true", help="forget the runs in --out")
    args = parser.parse_args()
    out = Path(args.out)
    earlier = [] if args.fresh or not out.exists() else json.loads(out.read_text())["runs"]
    runs = earlier + [one_run() for _ in range(args.runs)]
    walls = [r["wall_s"] for r in runs]
    results = {
        **machine(),
        "runs": runs,
        "wall_s": {"min": min(walls), "max": max(walls)},
    }
    write_results(results, out)


if __name__ == "__main__":
    main()

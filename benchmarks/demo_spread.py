"""The spread of the demo's test recall over seeds, CPU kernels and thread counts: the
range that ``text2pos demo`` prints beside its figure (``demo.EXPECTED_RECALL``).

The small city and its dataset are made once (they do not depend on the seed); each run
then trains PointNet++, coarse and fine models with one seed, calibrates and evaluates on
the test split, in a process of its own with ``ATEN_CPU_CAPABILITY`` (the CPU kernels of
another machine: ``default`` is plain C++, ``avx2``, ``avx512`` where the CPU has it) and
the thread count set. Runs that use 1 thread go side by side, as many as there are cores;
their recall does not depend on the load, only their seconds do. A run whose result is
there already is not run again, so a cut-off sweep resumes where it stopped, and the
results are of every run in ``--out``: sweeps of other combinations into the same folder
add to one table (use one folder per schedule).

    python benchmarks/demo_spread.py --out /tmp/demo_spread
    python benchmarks/demo_spread.py --out /tmp/cosine --set coarse.schedule=cosine \\
        --set coarse.warmup_epochs=1 --name cosine
    python benchmarks/demo_spread.py --out /tmp/no_crowns --city-set street_tree_crown_m=0 \\
        --seeds 0 1 --kernels avx2 --threads 2 --name no_street_tree_crown_m

``--city-set`` changes the demo's city (``demo.DEMO_CITY``, a field of ``SynthConfig``):
the same schedule on a city with one realism option left out is that option's ablation row
(docs/dataset.md).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from common import machine, write_results

from text2pos import config, demo

RESULTS = Path(__file__).parent / "results" / "demo_spread.json"


def one_run(data: Path, run: Path, seed: int, threads: int, overrides: list[str]) -> dict:
    """Train, calibrate and evaluate one seed in this process; writes ``run/result.json``."""
    torch.set_num_threads(threads)
    schedule = config.replace(demo.DemoSchedule(), **config.parse_overrides(overrides))
    timed = demo.StageSeconds()
    coarse_path, fine_path = demo.train(data, run, seed=seed, timed=timed, schedule=schedule)
    summaries = timed(
        "evaluate", lambda: demo.evaluate_test(data, coarse_path, fine_path, run / "eval")
    )
    result = {
        "seed": seed,
        "kernel": os.environ.get("ATEN_CPU_CAPABILITY", "native"),
        "kernel_used": torch.backends.cpu.get_cpu_capability(),
        "threads": torch.get_num_threads(),
        "recall_within_5m": demo.demo_recall(summaries),
        "seconds": dict(timed),
    }
    write_results(result, run / "result.json")
    return result


def sweep(
    out: Path,
    seeds: list[int],
    kernels: list[str],
    threads: list[int],
    overrides: list[str],
    cores: int,
    city_conf: config.SynthConfig,
) -> None:
    """Every (seed, kernel, threads) run not yet done: the runs of one thread count side by
    side, as many as ``cores`` holds, the 2-thread runs first (alone on the machine, their
    seconds are the demo's)."""
    data = demo.make_data(out, city_conf=city_conf)

    def run_one(job: tuple[int, str, int]) -> None:
        seed, kernel, n = job
        run = out / f"seed{seed}_{kernel}_t{n}"
        run.mkdir(parents=True, exist_ok=True)
        env = {
            **os.environ,
            "ATEN_CPU_CAPABILITY": kernel,
            "OMP_NUM_THREADS": str(n),
            "MKL_NUM_THREADS": str(n),
            "NUMBA_NUM_THREADS": str(n),
        }
        command = [sys.executable, __file__, "--one", "--data", str(data), "--run", str(run)]
        command += ["--seed", str(seed), "--threads", str(n)]
        command += [f"--set={item}" for item in overrides]
        print(f"started seed {seed}, kernel {kernel}, {n} thread(s): {run}", flush=True)
        with open(run / "log.txt", "w") as log:
            if subprocess.run(command, env=env, stdout=log, stderr=log).returncode:
                raise SystemExit(f"a run failed; see {run / 'log.txt'}")

    jobs = [
        job
        for job in itertools.product(seeds, kernels, threads)
        if not (out / "seed{}_{}_t{}".format(*job) / "result.json").exists()
    ]
    for n in sorted(set(threads), reverse=True):
        with ThreadPoolExecutor(max(1, cores // n)) as pool:
            list(pool.map(run_one, [job for job in jobs if job[2] == n]))


def collected(out: Path) -> list[dict]:
    """Every finished run under ``out``, by seed, kernels and threads: a sweep of some
    combinations and a later one of others make one table."""
    runs = [json.loads(p.read_text()) for p in out.glob("seed*_t*/result.json")]
    return sorted(runs, key=lambda r: (r["seed"], r["kernel"], r["threads"]))


def summarize(runs: list[dict]) -> dict:
    """Mean, min and max of the recall at each k, over all runs."""
    summary = {}
    for k in ("1", "5", "10"):
        values = np.array([r["recall_within_5m"][k] for r in runs])
        summary[k] = {
            "mean": round(float(values.mean()), 4),
            "min": round(float(values.min()), 4),
            "max": round(float(values.max()), 4),
        }
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="/tmp/text2pos_demo_spread", help="work folder")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--kernels", nargs="+", default=["default", "avx2"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--cores", type=int, default=os.cpu_count(), help="threads at once")
    parser.add_argument("--set", action="append", default=[], help="schedule override")
    parser.add_argument(
        "--city-set", action="append", default=[], help="override of the city's SynthConfig"
    )
    parser.add_argument(
        "--name", help="write OUT/NAME.json instead of benchmarks/results/demo_spread.json"
    )
    parser.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--data", help=argparse.SUPPRESS)
    parser.add_argument("--run", help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        one_run(Path(args.data), Path(args.run), args.seed, args.threads[0], args.set)
        return
    if (args.set or args.city_set) and not args.name:
        parser.error("--set and --city-set change the demo: give --name, so its results stay")
    out = Path(args.out)
    city_conf = config.replace(
        config.SYNTH_PRESETS[demo.DEMO_CITY], **config.parse_overrides(args.city_set)
    )
    sweep(out, args.seeds, args.kernels, args.threads, args.set, args.cores, city_conf)
    runs = collected(out)
    schedule = config.replace(demo.DemoSchedule(), **config.parse_overrides(args.set))
    results = {
        **machine(),
        "city": config.to_dict(city_conf),
        "schedule": config.to_dict(schedule),
        "runs": runs,
        "recall_within_5m": summarize(runs),
    }
    print("| seed | kernel | threads | recall k=1/5/10 within 5 m | train+evaluate s |")
    print("|---|---|---|---|---|")
    for r in runs:
        recall = "/".join(f"{r['recall_within_5m'][k]:.2f}" for k in ("1", "5", "10"))
        total = sum(r["seconds"].values())
        print(f"| {r['seed']} | {r['kernel']} | {r['threads']} | {recall} | {total:.0f} |")
    for k, s in results["recall_within_5m"].items():
        print(f"k={k}: mean {s['mean']:.3f}, min {s['min']:.3f}, max {s['max']:.3f}")
    write_results(results, out / f"{args.name}.json" if args.name else RESULTS)


if __name__ == "__main__":
    main()

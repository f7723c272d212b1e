"""``text2pos demo``: the whole chain on the embedded default, in minutes on 2 CPU cores.

small synthetic city (with the realism of the ``kitti360`` presets: ``kitti360-small``)
-> dataset -> PointNet++ pretraining -> coarse and fine training
(``best`` presets, fewer epochs) -> the answers' calibration on the validation split ->
evaluation on the test split -> a picture of one query
with its top-3 cells -> how to call ``localize`` on the result.
"""

from __future__ import annotations

import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from text2pos import config
from text2pos.config import EvaluateConfig
from text2pos.dataset import prepare
from text2pos.evaluation import calibrate, evaluate, plots
from text2pos.io import read_json
from text2pos.localize import Localizer
from text2pos.synth import generate
from text2pos.training import coarse, fine, pretrain

# The small city with the real causes of difficulty that the headline figures' city has
# (docs/dataset.md, "A city as hard as KITTI-360"); until 2026-12-18 the demo used `small`.
DEMO_CITY = "kitti360-small"
# Reduced schedules: the point is a first result in minutes (docs/training.md, "The demo's
# schedule"); docs/results.md gives the full city's figures.
DEMO_PRETRAIN = config.replace(
    config.PRETRAIN_PRESETS["paper"], epochs=3, max_objects=3000, rotations=2
)
# best's warm-up epoch and cosine decay: at the constant rate some seeds learn slowly in
# their first epochs and end far below the floor (seed 0 with the default CPU kernels:
# test recall at k=1/5/10 within 5 m 0.03/0.10/0.16, against 0.10/0.27/0.39 with the
# schedule). Half best's width: on the small city's 1 454 training descriptions 128
# dimensions learn as well as 256 or better (seeds 0-2, AVX2, 2 threads: worst run
# 0.13/0.29/0.37 against 0.12/0.28/0.34) in 2.5 times less time (4 s an epoch against 10 s);
# 12 epochs instead of 18 dropped seed 2 to 0.10/0.24/0.32 (benchmarks/demo_spread.py).
DEMO_COARSE = config.replace(config.COARSE_PRESETS["best"], epochs=18, model={"dim": 128})
# A higher rate than best's 3e-4: in 6 epochs of the small city (273 steps) the matcher at
# 3e-4 may not yet leave its first answer, the cell's centre (seed 1 with the default CPU
# kernels: k=1/5/10 within 5 m 0.07/0.23/0.34, the same as the centres at k=10; at 1e-3
# 0.15/0.33/0.44 with the same coarse model; 12 epochs at 3e-4 0.11/0.32/0.44).
DEMO_FINE = config.replace(config.FINE_PRESETS["best"], epochs=6, lr=1e-3)


@dataclass(frozen=True)
class DemoSchedule:
    """The three trainings of the demo (``--set coarse.epochs=14`` style overrides reach
    into them through ``config.replace``)."""

    pretrain: config.PretrainConfig = DEMO_PRETRAIN
    coarse: config.CoarseConfig = DEMO_COARSE
    fine: config.FineConfig = DEMO_FINE


# Test recall within 5 m at k=1/5/10 that runs of this schedule give: the min and max over
# seeds, CPU kernels and thread counts of benchmarks/results/demo_spread.json
# (benchmarks/demo_spread.py; tests/test_docs.py checks the two agree).
EXPECTED_RECALL: dict[str, tuple[float, float]] = {
    "1": (0.14, 0.22),
    "5": (0.37, 0.50),
    "10": (0.44, 0.58),
}


class StageSeconds(dict):
    """The wall seconds of each stage of a run: call it with a stage's name and its work."""

    def __call__(self, stage: str, work: Callable[[], Path]) -> Path:
        start = time.perf_counter()
        result = work()
        self[stage] = round(time.perf_counter() - start, 1)
        return result


def make_data(
    out: Path,
    workers: int = 2,
    timed: StageSeconds | None = None,
    city_conf: config.SynthConfig = config.SYNTH_PRESETS[DEMO_CITY],
) -> Path:
    """The small city (``city_conf``) into ``out/city`` and its dataset into ``out/data``
    (both idempotent); returns the dataset."""
    out, timed = Path(out), StageSeconds() if timed is None else timed
    city = timed("synth", lambda: generate.main(city_conf, out / "city"))
    return timed(
        "prepare",
        lambda: prepare.main(config.PrepareConfig(), city, out / "data", workers=workers),
    )


def train(
    data: Path,
    run: Path,
    seed: int = 0,
    device: str = "cpu",
    timed: StageSeconds | None = None,
    schedule: DemoSchedule = DemoSchedule(),
) -> tuple[Path, Path]:
    """PointNet++, coarse and fine training and the calibration of the answers into ``run``,
    every stage with ``seed``; returns the coarse and fine checkpoints."""

    def conf(stage_conf):
        return config.replace(stage_conf, seed=seed, device=device)

    timed = StageSeconds() if timed is None else timed
    pointnet = timed("pointnet", lambda: pretrain.main(conf(schedule.pretrain), data, run))
    coarse_path = timed("coarse", lambda: coarse.main(conf(schedule.coarse), data, pointnet, run))
    fine_path = timed("fine", lambda: fine.main(conf(schedule.fine), data, pointnet, run))
    calibration = config.CalibrateConfig(device=device)
    timed("calibrate", lambda: calibrate.main(calibration, data, coarse_path, fine_path, run))
    return coarse_path, fine_path


def evaluate_test(data: Path, coarse: Path, fine: Path, out: Path, device: str = "cpu") -> Path:
    """The evaluation of the test split into ``out``; returns its ``summaries.json``."""
    conf = config.replace(EvaluateConfig(), device=device)
    return evaluate.main(conf, data, coarse, fine, "test", out)


def demo_recall(summaries: Path) -> dict[str, float]:
    """The demo's figure from ``summaries.json``: fine recall within 5 m at k=1, 5, 10."""
    recall = read_json(Path(summaries))["recall"]["fine"]
    return {k: float(recall[k]["5"]) for k in ("1", "5", "10")}


def judge(recall: dict[str, float]) -> str:
    """The demo's figure beside the range its runs give, and whether it lies inside."""
    lines = []
    for k in ("1", "5", "10"):
        low, high = EXPECTED_RECALL[k]
        verdict = "" if low <= recall[k] <= high else "  <- OUTSIDE the expected range"
        lines.append(
            f"  {recall[k]:.2f} at k={k} within 5 m; runs of this demo give {low:.2f}-{high:.2f}"
            + verdict
        )
    inside = all(EXPECTED_RECALL[k][0] <= recall[k] <= EXPECTED_RECALL[k][1] for k in recall)
    lines.append(
        "  inside the range measured over seeds, CPU kernels and thread counts (docs/results.md)"
        if inside
        else "  this run fell outside the measured range: please report it with the output of "
        "`python -c 'import torch; print(torch.__config__.show())'`"
    )
    return "\n".join(lines)


def main(out: Path, workers: int = 2, device: str = "cpu", seed: int = 0) -> Path:
    """Run the chain into ``out``; returns ``out/eval/summaries.json``."""
    out = Path(out)
    timed = StageSeconds()
    data = make_data(out, workers, timed)
    run = out / "run"
    coarse_path, fine_path = train(data, run, seed=seed, device=device, timed=timed)
    summaries = timed(
        "evaluate", lambda: evaluate_test(data, coarse_path, fine_path, out / "eval", device)
    )
    localizer = Localizer.load(data, coarse_path, fine_path, split="test", device=device)
    with np.load(summaries.parent / "predictions.npz", allow_pickle=False) as f:
        predictions = {k: f[k] for k in f.files}
    query = plots.pick_examples(predictions, 1, seed=0)[0]  # a success when there is one
    picture = plots.top3_figure(data, localizer, predictions, [query], out / "query.png")
    text = " ".join(str(h) for h in localizer.database.desc_hints[query])
    command = (
        f"text2pos localize --data {shlex.quote(str(data))} --coarse "
        f"{shlex.quote(str(coarse_path))} --fine {shlex.quote(str(fine_path))} --k 3 "
        f"{shlex.quote(text)}"
    )
    print(
        f"\ncity (KITTI-360 layout): {out / 'city'}\ndataset: {data}\nmodels: {run}\n"
        f"evaluation: {summaries.parent}\none query with its top-3 cells: {picture}\n\n"
        f"localize a description:\n  {command}\n\nseconds per stage: "
        + ", ".join(f"{stage} {t:.0f}" for stage, t in timed.items())
        + "\n\ntest recall (the answers of the test split, ranked by the calibration):\n"
        + judge(demo_recall(summaries))
    )
    return summaries

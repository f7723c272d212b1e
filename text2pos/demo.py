"""``text2pos demo``: the whole chain on the embedded default, in minutes on 2 CPU cores.

small synthetic city -> dataset -> PointNet++ pretraining -> coarse and fine training
(``best`` presets, fewer epochs) -> the answers' calibration on the validation split ->
evaluation on the test split -> a picture of one query
with its top-3 cells -> how to call ``localize`` on the result.
"""

from __future__ import annotations

import shlex
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from text2pos import config
from text2pos.config import EvaluateConfig
from text2pos.dataset import prepare
from text2pos.evaluation import calibrate, evaluate, plots
from text2pos.localize import Localizer
from text2pos.synth import generate
from text2pos.training import coarse, fine, pretrain

# Reduced schedules, chosen by measured demo time and test recall (README, "Set up"): the
# point is a first result in minutes; the README gives the full-city figures.
DEMO_PRETRAIN = config.replace(
    config.PRETRAIN_PRESETS["paper"], epochs=3, max_objects=3000, rotations=2
)
# The constant rate: on the small city the full city's warm-up and cosine lost (18 epochs:
# test recall at k=1/5/10 within 5 m 0.05/0.19/0.33 against 0.07/0.22/0.37).
DEMO_COARSE = config.replace(
    config.COARSE_PRESETS["best"], epochs=18, schedule="constant", warmup_epochs=0.0
)
DEMO_FINE = config.replace(config.FINE_PRESETS["best"], epochs=6)


def main(out: Path, workers: int = 2, device: str = "cpu") -> Path:
    """Run the chain into ``out``; returns ``out/eval/summaries.json``."""
    out = Path(out)
    seconds: dict[str, float] = {}

    def timed(stage: str, run: Callable[[], Path]) -> Path:
        start = time.perf_counter()
        result = run()
        seconds[stage] = time.perf_counter() - start
        return result

    city = timed("synth", lambda: generate.main(config.SYNTH_PRESETS["small"], out / "city"))
    data = timed(
        "prepare", lambda: prepare.main(config.PrepareConfig(), city, out / "data", workers=workers)
    )
    run = out / "run"
    pointnet = timed(
        "pointnet", lambda: pretrain.main(config.replace(DEMO_PRETRAIN, device=device), data, run)
    )
    coarse_path = timed(
        "coarse",
        lambda: coarse.main(config.replace(DEMO_COARSE, device=device), data, pointnet, run),
    )
    fine_path = timed(
        "fine", lambda: fine.main(config.replace(DEMO_FINE, device=device), data, pointnet, run)
    )
    timed(
        "calibrate",
        lambda: calibrate.main(
            config.CalibrateConfig(device=device), data, coarse_path, fine_path, run
        ),
    )
    summaries = timed(
        "evaluate",
        lambda: evaluate.main(
            config.replace(EvaluateConfig(), device=device),
            data,
            coarse_path,
            fine_path,
            "test",
            out / "eval",
        ),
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
        f"\ncity (KITTI-360 layout): {city}\ndataset: {data}\nmodels: {run}\n"
        f"evaluation: {summaries.parent}\none query with its top-3 cells: {picture}\n\n"
        f"localize a description:\n  {command}\n\nseconds per stage: "
        + ", ".join(f"{stage} {t:.0f}" for stage, t in seconds.items())
    )
    return summaries

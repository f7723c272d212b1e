import json

from text2pos import config, demo
from text2pos.io import read_json


def test_demo_trains_and_judges_its_recall(tiny_data, tmp_path):
    # the demo's chain with every stage cut to one epoch: the seed reaches every stage, the
    # schedule's overrides keep the demo's other choices, and the figure is judged
    schedule = config.replace(
        demo.DemoSchedule(),
        pretrain={"epochs": 1, "max_objects": 200},
        coarse={"epochs": 1},
        fine={"epochs": 1},
    )
    timed = demo.StageSeconds()
    coarse, fine = demo.train(tiny_data, tmp_path / "run", seed=3, timed=timed, schedule=schedule)
    assert list(timed) == ["pointnet", "coarse", "fine", "calibrate"]
    assert all(seconds > 0 for seconds in timed.values())
    for name in ("pointnet", "coarse", "fine"):
        saved = json.loads((tmp_path / "run" / f"{name}_config.json").read_text())
        assert saved["seed"] == 3 and saved["epochs"] == 1
    assert read_json(tmp_path / "run" / "fine_config.json")["lr"] == demo.DEMO_FINE.lr
    assert (tmp_path / "run" / "calibration.json").exists()
    summaries = demo.evaluate_test(tiny_data, coarse, fine, tmp_path / "eval")
    recall = demo.demo_recall(summaries)
    assert list(recall) == ["1", "5", "10"]
    assert 0.0 <= recall["1"] <= recall["5"] <= recall["10"] <= 1.0
    verdict = demo.judge(recall)
    inside = all(lo <= recall[k] <= hi for k, (lo, hi) in demo.EXPECTED_RECALL.items())
    assert ("OUTSIDE" in verdict) != inside
    assert verdict.count("runs of this demo give") == 3


def test_judge_says_when_a_run_falls_outside():
    low = {k: lo for k, (lo, _) in demo.EXPECTED_RECALL.items()}
    assert "OUTSIDE" not in demo.judge(low)
    below = {**low, "1": low["1"] - 0.01}
    verdict = demo.judge(below)
    assert verdict.splitlines()[0].endswith("<- OUTSIDE the expected range")
    assert "fell outside the measured range" in verdict

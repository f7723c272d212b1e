import json
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    assert "usage:" in result.stdout
    # every benchmark writes JSON somewhere; the renderer writes the docs in place
    assert "--out" in result.stdout or script.name == "render_docs.py"


def test_results_are_written_whole(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from common import machine, percentiles, write_results

    path = write_results({**machine(), "value": 1.5}, tmp_path / "deep" / "r.json")
    assert percentiles(list(range(101))) == {"p50_ms": 50.0, "p99_ms": 99.0}
    written = json.loads(path.read_text())
    assert written["value"] == 1.5 and written["threads"] >= 1 and written["device"] == "cpu"
    assert [p.name for p in path.parent.iterdir()] == ["r.json"]


@pytest.mark.parametrize(
    "name, size", [("handwritten_full_dev.jsonl", 300), ("handwritten_full_test.jsonl", 60)]
)
def test_hand_written_sets_are_well_formed(name, size, monkeypatch):
    """Every annotated hint names its span in the description, a known class and colour and
    a relation; the scoring gives a reading that agrees with the annotation full marks."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from handwritten import load, score_reading

    from text2pos.labels import CLASS_NAMES, COLOR_NAMES
    from text2pos.language.reader import Hint

    items = load(BENCHMARKS / "data" / name)
    assert len(items) == size
    assert len({(i["scene"], i["pose_index"]) for i in items}) == size
    for item in items:
        assert item["scene"].startswith("synth_drive_") and len(item["pose_xy"]) == 2
        assert item["heading"] in (None, "north", "east", "south", "west")
        for h in item["hints"]:
            a, b = h["span"]
            assert item["description"][a:b] == h["text"]
            assert h["class"] in CLASS_NAMES and h["color"] in (None, *COLOR_NAMES)
            assert h["relation"] in (None, "north", "east", "south", "west", "on-top")
        perfect = [
            Hint(*h["span"], h["text"], h["class"], h["color"], h["relation"])
            for h in item["hints"]
        ]
        counts = score_reading(item, perfect)
        assert counts["all"] == counts["hints"] == len(item["hints"])
        assert score_reading(item, [])["all"] == 0


def test_a_read_hint_is_scored_against_one_annotated_hint(monkeypatch):
    """A mention of two objects, annotated twice on one span, counts twice only when the
    reader gives two hints for it, in either order."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from handwritten import score_reading

    from text2pos.language.reader import Hint

    text = "Trees to the north and south."
    truth = [
        {"span": [0, 5], "class": "vegetation", "color": None, "relation": relation}
        for relation in ("south", "north")
    ]
    item = {"description": text, "hints": truth}

    def hint(relation: str) -> Hint:
        return Hint(0, 5, "Trees", "vegetation", None, relation)

    assert score_reading(item, [hint("south")])["all"] == 1
    assert score_reading(item, [hint("north")])["all"] == 1
    assert score_reading(item, [hint("north"), hint("south")])["all"] == 2
    assert score_reading(item, [hint("south"), hint("south")])["all"] == 1


def test_hand_written_test_positions_are_not_in_dev(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from handwritten import load

    dev, test = (
        {(i["scene"], i["pose_index"]) for i in load(BENCHMARKS / "data" / name)}
        for name in ("handwritten_full_dev.jsonl", "handwritten_full_test.jsonl")
    )
    assert not dev & test


def test_hint_parts_leave_out_what_they_name(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from hint_parts import variants

    from text2pos.language.phrasing import canonical

    truth = [[("pole", "gray", "west"), ("lamp", "black", "on-top"), ("road", "gray", "north")]]
    truth = truth * 400
    v = variants(truth, 0.15, seed=0)
    assert v["all hints"] == truth
    assert v["the first without its colour"][0] == [("pole", None, "west"), *truth[0][1:]]
    assert v["the first without its direction"][0][0] == ("pole", "gray", None)
    assert v["the first left out"][0] == truth[0][1:]
    assert v["the last left out"][0] == truth[0][:-1]
    said = [c is not None for h in v["15% of the colours left out"] for _, c, _ in h]
    assert 0.8 < np.mean(said) < 0.9
    assert all(c is None for h in v["every colour left out"] for _, c, _ in h)
    assert all(r is None for h in v["every direction left out"] for _, _, r in h)
    assert canonical(v["the first without its colour"][0])[:2] == [
        "The pose is west of a pole.",
        "The pose is on-top of a black lamp.",
    ]
    assert canonical([("pole", "gray", None)]) == ["The pose is near a gray pole."]


def test_realism_means_and_differences(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import realism

    runs = [
        {"test": {"1": [0.1, 0.2, 0.3]}, "val_matching": {"precision": 0.7, "recall": 0.8}},
        {"test": {"1": [0.3, 0.4, 0.5]}, "val_matching": {"precision": 0.9, "recall": 0.6}},
    ]
    for run, accuracy in zip(runs, (0.8, 0.9)):
        run["pointnet_val_accuracy"] = accuracy
    mean = realism.mean_of(runs)
    assert mean["test"]["1"] == pytest.approx([0.2, 0.3, 0.4])
    assert mean["val_matching"] == pytest.approx({"precision": 0.8, "recall": 0.7})
    assert mean["pointnet_val_accuracy"] == pytest.approx(0.85)
    diff = realism.differences(mean)
    assert diff["test"]["1"] == pytest.approx([0.2 - 0.13, 0.3 - 0.21, 0.4 - 0.25])
    assert diff["matching"] == pytest.approx({"precision": 0.02, "recall": -0.06})


def test_writers_sheet_and_collect(tiny_data, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import writers

    from text2pos.errors import InputError

    out = writers.sheet(tiny_data, "test", 3, 0, tmp_path / "sheet")
    sheet = json.loads((out / "sheet.json").read_text())["positions"]
    key = json.loads((out / "key.json").read_text())["positions"]
    assert len(sheet) == 3 and [p["id"] for p in sheet] == [p["id"] for p in key]
    # what a writer gets: the brief and a part of the sheet, each position with its style
    assert (out / "BRIEF.md").read_text() == (BENCHMARKS / "writers" / "BRIEF.md").read_text()
    part = [json.loads(line) for line in (out / "sheet_w1.jsonl").read_text().splitlines()]
    assert [p["style"] for p in part] == list(writers.STYLES[:3])
    assert [{k: v for k, v in p.items() if k != "style"} for p in part] == sheet
    first = sheet[0]["objects"]
    assert first and all(o["nearest_part"]["distance_m"] <= writers.REACH_M for o in first)
    # the writer sees plain words and colours, never the dataset's class or colour names
    assert {"class", "rgb", "key"}.isdisjoint(first[0])
    assert writers.compass(np.array([1.0, 1.0])) == ("north-east", 45)
    assert writers.compass(np.array([0.0, -2.0])) == ("south", 180)
    target = key[0]["objects"][0]
    answer = {
        "id": "P001",
        "style": "text message",
        "description": "im standing by a greyish green thing, a red car parked north",
        "mentions": [
            {
                "words": "greyish green thing",
                "object": target["id"],
                "colour_words": "greyish green",
                "direction": "north-east",
            },
            {"words": "red car", "object": None, "colour_words": "red", "direction": "north"},
        ],
    }
    answers = tmp_path / "answers.jsonl"
    answers.write_text(json.dumps(answer) + "\n")
    items = [
        json.loads(line)
        for line in writers.collect(out, answers, tmp_path / "a.jsonl").read_text().splitlines()
    ]
    (hint,) = items[0]["hints"]
    assert hint["class"] == target["class"] and hint["relation"] == "south"
    assert hint["color"] == "gray-green"  # as the reader names it (people.color_name)
    assert hint["span"] == [17, 36]
    assert items[0]["not_in_map"] == [{"span": [40, 47], "text": "red car"}]
    # what the writer saw, named or not, for the model of which objects people name
    assert [o["object"] for o in items[0]["perceived"]] == [o["id"] for o in first]
    assert items[0]["perceived"][0]["nearest_m"] == first[0]["nearest_part"]["distance_m"]
    assert items[0]["perceived"][0]["rgb"] == target["rgb"]  # as the camera recorded it
    assert hint["direction_said"] == "north-east"
    directions = writers.describe(items)["directions"]
    assert directions["said"] == 1 and directions["diagonal"] == 1.0
    assert directions["nearest_part"] == float(
        first[0]["nearest_part"]["direction"] == "north-east"
    )
    for broken, message in (
        ({**answer, "id": "P999"}, "unknown position"),
        ({**answer, "mentions": [{**answer["mentions"][0], "words": "a tree"}]}, "not in"),
        ({**answer, "mentions": [{**answer["mentions"][0], "object": 999}]}, "not on the sheet"),
        ({**answer, "mentions": [{**answer["mentions"][0], "direction": "up"}]}, "direction"),
    ):
        answers.write_text(json.dumps(broken) + "\n")
        with pytest.raises(InputError, match=message):
            writers.collect(out, answers, tmp_path / "b.jsonl")
        assert not (tmp_path / "b.jsonl").exists()


def test_writers_batches_are_consistent():
    from text2pos.labels import CLASS_NAMES, COLOR_NAMES

    batches = sorted((BENCHMARKS / "data" / "writers").glob("*_b[0-9].jsonl"))
    assert batches
    for path in batches:
        for line in path.read_text().splitlines():
            item = json.loads(line)
            text = item["description"]
            for hint in item["hints"]:
                a, b = hint["span"]
                assert text[a:b] == hint["text"], (path.name, text)
                assert hint["class"] in CLASS_NAMES and hint["color"] in (None, *COLOR_NAMES)
                assert hint["relation"] in (None, "on-top", "north", "east", "south", "west")
                assert hint["object"] in {o["object"] for o in item["perceived"]}


def test_trained_with_compares_the_saved_config(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from common import trained_with

    from text2pos import config

    conf = config.replace(config.FINE_PRESETS["paper"], seed=3)
    checkpoint = tmp_path / "fine.pt"
    assert not trained_with(checkpoint, conf)
    config.save(conf, tmp_path / "fine_config.json")
    assert not trained_with(checkpoint, conf)  # a config without its checkpoint
    checkpoint.write_bytes(b"weights")
    assert trained_with(checkpoint, conf)
    assert not trained_with(checkpoint, config.replace(conf, seed=4))
    # a config saved before a key was added reads it as its default; an unknown key retrains
    saved = json.loads((tmp_path / "fine_config.json").read_text())
    del saved["people_share"]
    (tmp_path / "fine_config.json").write_text(json.dumps(saved))
    assert trained_with(checkpoint, conf)
    assert not trained_with(checkpoint, config.replace(conf, people_share=0.5))
    (tmp_path / "fine_config.json").write_text(json.dumps({**saved, "typo": 1}))
    assert not trained_with(checkpoint, conf)


def test_train_or_reuse_trains_only_what_changed(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import common

    from text2pos import config

    calls = []

    def stage(kind):
        def main(conf, data, *rest):
            run = rest[-1]
            calls.append(kind)
            (run / f"{kind}.pt").write_bytes(b"weights")
            config.save(conf, run / f"{kind}_config.json")
            return run / f"{kind}.pt"

        return main

    for kind, module in (
        ("pointnet", common.pretrain),
        ("coarse", common.coarse),
        ("fine", common.fine),
    ):
        monkeypatch.setattr(module, "main", stage(kind))
    confs = {
        "pointnet": config.replace(config.PRETRAIN_PRESETS["paper"], seed=0),
        "coarse": config.replace(config.COARSE_PRESETS["paper"], seed=0),
        "fine": config.replace(config.FINE_PRESETS["paper"], seed=0),
    }
    paths, trained = common.train_or_reuse(tmp_path, tmp_path, confs)
    assert trained and calls == ["pointnet", "coarse", "fine"]
    assert paths == {kind: tmp_path / f"{kind}.pt" for kind in confs}
    calls.clear()
    assert common.train_or_reuse(tmp_path, tmp_path, confs)[1] is False and calls == []
    common.train_or_reuse(
        tmp_path, tmp_path, {**confs, "fine": config.replace(confs["fine"], seed=1)}
    )
    assert calls == ["fine"]
    calls.clear()
    new_pointnet = {**confs, "pointnet": config.replace(confs["pointnet"], seed=1)}
    common.train_or_reuse(tmp_path, tmp_path, new_pointnet, ("pointnet", "coarse"))
    assert calls == ["pointnet", "coarse"]  # the stages on top of a new PointNet++


def test_handwritten_reports_batches_and_styles(tiny_data, tiny_models, tmp_path):
    """Descriptions that are the template's own sentences: the three texts localize alike,
    the reader gets every hint, and each batch and style is reported."""
    from text2pos.dataset.descriptions import DIRECTIONS
    from text2pos.dataset.schema import Scene, read_splits
    from text2pos.labels import CLASS_NAMES, COLOR_NAMES

    scene_name = read_splits(tiny_data)["val"][0]
    q = Scene(tiny_data, scene_name).queries
    items = []
    for d in range(min(6, len(q["desc_pose"]))):
        p = int(q["desc_pose"][d])
        if any(i["pose_index"] == p for i in items):
            continue
        text, hints = "", []
        for h, sentence in enumerate(q["hint_text"][d]):
            start = len(text) + sentence.index(" a ") + 3
            hints.append(
                {
                    "span": [start, len(text) + len(sentence) - 1],
                    "text": sentence[start - len(text) : -1],
                    "class": CLASS_NAMES[q["hint_class"][d, h]],
                    "color": COLOR_NAMES[q["hint_color"][d, h]],
                    "relation": DIRECTIONS[q["hint_direction"][d, h]],
                }
            )
            text += sentence + " "
        items.append(
            {
                "scene": scene_name,
                "pose_index": p,
                "pose_xy": q["pose_xy"][p].tolist(),
                "heading": None,
                "description": text,
                "style": "the template" if len(items) % 2 else "the template again",
                "hints": hints,
            }
        )
    files = []
    for k in (1, 2):
        path = tmp_path / f"batch{k}.jsonl"
        path.write_text("".join(json.dumps(i) + "\n" for i in items[k - 1 :: 2]))
        files.append(str(path))
    out = tmp_path / "hw.json"
    coarse, fine = tiny_models
    result = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "handwritten.py"),
            "--data",
            str(tiny_data),
            "--coarse",
            str(coarse),
            "--fine",
            str(fine),
            "--split",
            "val",
            "--files",
            *files,
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    r = json.loads(out.read_text())
    assert set(r["per_batch"]) == {"batch1", "batch2"}
    assert set(r["per_style"]) == {"the template", "the template again"}
    assert r["all"]["descriptions"] == len(items) and r["all"]["refused"] == 0
    assert r["all"]["hint_accuracy"]["all"] == 1.0
    recall = r["all"]["recall"]
    assert recall["as written, read"] == recall["as written, a perfect reader"]
    assert recall["as written, a perfect reader"] == recall["template, same positions"]

"""The README and docs/ speak to users, and their figures come from the JSON that made them."""

import json
import math
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
MARKDOWN = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.fixture()
def render_docs(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import render_docs

    return render_docs


def test_tables_match_their_json(render_docs):
    assert render_docs.differing() == [], "run python benchmarks/render_docs.py"


def test_every_table_of_figures_is_rendered(render_docs):
    # a table row with a decimal figure outside a rendered block was typed by hand
    for path in render_docs.DOCUMENTS:
        text = render_docs.BLOCK.sub("", path.read_text())
        typed = [
            line
            for line in text.splitlines()
            if line.startswith("|") and re.search(r"\d\.\d", line)
        ]
        assert typed == [], f"{path.name}: figures outside a rendered table: {typed[:2]}"


def test_a_changed_figure_is_caught(render_docs):
    # the check can fail: a rendered figure edited by hand differs from its rendering
    readme = (ROOT / "README.md").read_text()
    block = render_docs.BLOCK.search(readme)
    edited = readme.replace(block["body"], block["body"].replace("0.", "0.9", 1))
    assert edited != readme and render_docs.render(edited) == readme


def test_demo_prints_the_measured_range():
    from text2pos import config, demo

    spread = json.loads((BENCHMARKS / "results" / "demo_spread.json").read_text())
    # the runs are of the schedule the demo trains with (fields added since take their
    # defaults, which leave the training as it was)
    assert config.from_dict(demo.DemoSchedule, spread["schedule"]) == demo.DemoSchedule()
    # and of the demo's city
    assert (
        config.from_dict(config.SynthConfig, spread["city"])
        == (config.SYNTH_PRESETS[demo.DEMO_CITY])
    )
    for k, s in spread["recall_within_5m"].items():
        low, high = demo.EXPECTED_RECALL[k]
        assert low == math.floor(s["min"] * 100) / 100, k
        assert high == math.ceil(s["max"] * 100) / 100, k
    # the floor that the demo's worst run clears (issue: the same result on every machine)
    assert all(
        spread["recall_within_5m"][k]["min"] >= floor
        for k, floor in (("1", 0.07), ("5", 0.19), ("10", 0.30))
    )
    assert demo.judge({"1": 0.0, "5": 0.5, "10": 0.5}).count("OUTSIDE") >= 1


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def tracked_text_files() -> list[Path]:
    files = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    keep = (
        ".py",
        ".md",
        ".toml",
        ".txt",
        ".js",
        ".html",
        ".css",
        ".json",
        ".jsonl",
        "Makefile",
        "run",
    )
    return [ROOT / f for f in files if f.endswith(keep) and (ROOT / f).is_file()]


def test_no_session_labels_anywhere():
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    label = re.compile(r"\bsessions? \d+", re.I)
    found = [
        str(p.relative_to(ROOT))
        for p in tracked_text_files()
        if p.name != "test_docs.py" and label.search(p.read_text(errors="replace"))
    ]
    assert found == []


def test_docs_do_not_speak_in_the_first_person():
    # quotes and code are what people say and type ("I'm on the pavement"); the prose is not
    pattern = re.compile(r"\b(I|I'm|I've|me|my|mine|we|our|ours|us)\b")
    for path in MARKDOWN:
        text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
        text = re.sub(r"`[^`]*`|\"[^\"]*\"|“[^”]*”|\([^()]*\"[^()]*\)", "", text)
        hits = [line for line in text.splitlines() if pattern.search(line)]
        assert hits == [], f"{path.name}: {hits[:3]}"


def test_realistic_city_and_writers_test_render(render_docs, tmp_path, monkeypatch):
    """The renderers of `best` on the realistic city and of the writers' test batches, on
    results shaped as benchmarks/full_city.py and benchmarks/handwritten.py write them."""
    for name in ("published.json", render_docs.REALISTIC_PAPER):
        (tmp_path / name).write_text((render_docs.RESULTS / name).read_text())
    stamp = {"date": "2026-12-18", "commit": "abc1234", "machine": "CPU", "command": "cmd"}

    def recall(v):
        return {k: {e: v for e in ("5", "10", "15")} for k in ("1", "5", "10")}

    best = {"best seed 0": {"fine": recall(0.6)}, "best seed 1": {"fine": recall(0.5)}}
    (tmp_path / "kitti360_city.json").write_text(json.dumps({**stamp, "runs": best}))
    group = {
        "descriptions": 100,
        "refused": 0,
        "hint_accuracy": {"all": 0.9, "class": 0.98, "color": 0.95, "relation": 0.92},
        "recall": {
            "as written, read": recall(0.4),
            "as written, a perfect reader": recall(0.5),
            "template, same positions": recall(0.7),
        },
    }
    writers = {**stamp, "all": group, "per_batch": {"b1": group}, "per_style": {"chatty": group}}
    (tmp_path / "writers_test_kitti360.json").write_text(json.dumps(writers))
    monkeypatch.setattr(render_docs, "RESULTS", tmp_path)
    paper = json.loads((tmp_path / render_docs.REALISTIC_PAPER).read_text())
    paper_k1 = sum(r["test"]["1"][0] for r in paper["runs"].values()) / len(paper["runs"])
    city = "\n".join(render_docs.realistic_city())
    assert f"{0.5 / paper_k1:.1f}x for the worst of 2 seeds" in city
    assert "| `best`, seed 0 | 0.60/0.60/0.60 |" in city and "MNCL (AAAI 2025) 3.8x" in city
    lines = "\n".join(render_docs.writers_test())
    assert "| both batches (100) | as written, read | 0.40/0.40/0.40 |" in lines
    assert "| chatty | 100 | 0.40 | 0.80 | 0.80 |" in lines

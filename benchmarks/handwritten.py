"""Localization from descriptions written by hand, and the reader's accuracy on them.

``benchmarks/data/handwritten_full_test.jsonl``: 60 positions of the ``full`` city's test
split (seed 0), each described as a person standing there would (written from the objects
around the position: their classes, colours and where they lie, not by rewording the
template hints), with the hints a perfect reader would take from each description: the
span of each mention, its class, colour (None when not said) and the relation of the
position to it (None when the sentence gives no direction). Conventions: "on", "in",
"at", "right at", "at the edge of" and "under" a tree are on-top (within reach, as the
dataset's on-top is anything within 1.5 m); "next to", "beside", "by" and "near" give no
direction; a diagonal ("north-east of me") is its first compass point.

``benchmarks/data/handwritten_full_dev.jsonl``: 300 more, written the same way: a first
120, then three rounds of 60, each the test set until the next was written (measured
once, then joined to this development set, which the reader's rules were tuned on). The
test set is the fourth round of 60, written after the last change of rules.

Printed and written to JSON: the reader's per-hint accuracy (a hint is paired, one to one,
with a read hint whose span overlaps its own; none: wrong), refusals, and fine-stage
localization recall at k=1/5/10 within 5/10/15 m for three texts at the same positions:
the hand-written descriptions through the reader, the same hints as annotated (a perfect
reader), and the dataset's template description of the position.

Batches by independent writers (``benchmarks/writers.py``; ``--files`` several) are reported
each alone, per writing style and all together.

    python benchmarks/handwritten.py --data data_full --coarse RUN/coarse.pt --fine RUN/fine.pt
    python benchmarks/handwritten.py --data DATA --coarse RUN/coarse.pt --fine RUN/fine.pt \\
        --files benchmarks/data/writers/kitti360_test_b1.jsonl --out OUT.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from common import machine, models_parser, write_results

from text2pos.dataset.schema import Scene
from text2pos.errors import InputError
from text2pos.language.reader import Hint, read_description
from text2pos.localize import Localizer
from text2pos.metrics import recall_at

HERE = Path(__file__).parent
TOP_K = (1, 5, 10)
THRESHOLDS_M = (5.0, 10.0, 15.0)


def load(path: Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def pair_reading(item: dict, hints: list[Hint]) -> list[tuple[dict, Hint, tuple[bool, ...]]]:
    """The annotated hints of ``item`` paired with read hints: (annotated, read, hits of
    class, colour and relation); an annotated hint without a pair is left out.

    Annotated and read hints whose spans overlap are paired one to one: a mention of
    several objects ("trees to the north-west and south-west", "two lamps") is annotated
    once per object on the same span and is right only as far as the reader gives a hint
    for each. Pairs are taken best first (all three right, then the most parts right, then
    in reading order), so the order in which the reader lists them does not matter."""
    candidates = []
    for i, truth in enumerate(item["hints"]):
        a, b = truth["span"]
        for j, read in enumerate(hints):
            if read.start < b and a < read.end:
                hits = (
                    read.class_name == truth["class"],
                    read.color == truth["color"],
                    read.relation == truth["relation"],
                )
                candidates.append((-all(hits), -sum(hits), i, j, hits))
    pairs, taken_truth, taken_read = [], set(), set()
    for *_, i, j, hits in sorted(candidates):
        if i in taken_truth or j in taken_read:
            continue
        taken_truth.add(i)
        taken_read.add(j)
        pairs.append((item["hints"][i], hints[j], hits))
    return pairs


def score_reading(
    item: dict, hints: list[Hint], pairs: list[tuple[dict, Hint, tuple[bool, ...]]] | None = None
) -> dict[str, int]:
    """Class, colour, relation and all-three hits of a reading against the annotation
    (``pairs``: ``pair_reading``'s, made here if not given); ``hints`` in the result: the
    number of annotated hints."""
    right = {"class": 0, "color": 0, "relation": 0, "all": 0, "hints": len(item["hints"])}
    for _, _, hits in pair_reading(item, hints) if pairs is None else pairs:
        for key, hit in zip(("class", "color", "relation"), hits):
            right[key] += hit
        right["all"] += all(hits)
    return right


def errors(localizer: Localizer, items: list[dict], texts: list[list[str] | None]) -> np.ndarray:
    """Distances (N, 10) of the top-10 fine estimates to the truth, in the Localizer's order;
    inf for another scene or a refused description."""
    out = np.full((len(items), max(TOP_K)), np.inf)
    for i, (item, hints) in enumerate(zip(items, texts)):
        if not hints:
            continue
        cells, scores = localizer.retrieve([hints], max(TOP_K))
        xy, features = localizer.refine_with_features([hints], cells, scores)
        cells, _, xy, _ = localizer.ranked(cells, scores, xy, features)  # as localize answers
        xy = xy[0]
        scenes = np.asarray(localizer.database.scenes)[localizer.database.cell_scene[cells[0]]]
        distance = np.linalg.norm(xy - np.asarray(item["pose_xy"]), axis=-1)
        out[i] = np.where(scenes == item["scene"], distance, np.inf)
    return out


def report(localizer: Localizer, data: Path, items: list[dict]) -> dict:
    """The reader's accuracy and the recall of the three texts (as read, as annotated, the
    template of the same positions) on ``items``."""
    right = {"class": 0, "color": 0, "relation": 0, "all": 0, "hints": 0}
    read_texts: list[list[str] | None] = []
    refused, extra, wrong = 0, 0, []
    for item in items:
        try:
            reading = read_description(item["description"], item["heading"])
        except InputError:
            refused += 1
            read_texts.append(None)
            right["hints"] += len(item["hints"])
            continue
        read_texts.append(reading.canonical())
        counts = score_reading(item, reading.hints)
        for key, value in counts.items():
            right[key] += value
        if counts["all"] < counts["hints"]:
            wrong.append(item["description"])
        extra += max(len(reading.hints) - len(item["hints"]), 0)
    annotated = [
        [
            Hint(0, 0, h["text"], h["class"], h["color"], h["relation"]).canonical()
            for h in item["hints"]
        ]
        for item in items
    ]
    scenes: dict[str, Scene] = {}
    template = []
    for item in items:
        scene = scenes.setdefault(item["scene"], Scene(data, item["scene"]))
        d = int(np.flatnonzero(scene.queries["desc_pose"] == item["pose_index"])[0])
        template.append([str(t) for t in scene.queries["hint_text"][d]])
    rows = {
        "as written, read": errors(localizer, items, read_texts),
        "as written, a perfect reader": errors(localizer, items, annotated),
        "template, same positions": errors(localizer, items, template),
    }
    recall = {name: recall_at(e, TOP_K, THRESHOLDS_M) for name, e in rows.items()}
    total = right.pop("hints")
    return {
        "descriptions": len(items),
        "hints": total,
        "refused": refused,
        "extra_hints": extra,
        "hint_accuracy": {key: value / max(total, 1) for key, value in right.items()},
        "recall": recall,
        "not_read_right": wrong,
    }


def _show(name: str, r: dict) -> None:
    a = r["hint_accuracy"]
    print(
        f"{name}: {r['descriptions']} descriptions, {r['hints']} hints, refused "
        f"{r['refused']}; reader all three right {a['all']:.3f} (class {a['class']:.3f}, "
        f"colour {a['color']:.3f}, relation {a['relation']:.3f})"
    )
    print("| text | within 5 m | within 10 m | within 15 m |")
    print("|---|---|---|---|")
    for text, rec in r["recall"].items():
        cells = ["/".join(f"{rec[str(k)][f'{e:g}']:.2f}" for k in TOP_K) for e in THRESHOLDS_M]
        print(f"| {text} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = models_parser(__doc__)
    parser.add_argument(
        "--files",
        nargs="+",
        default=[str(HERE / "data" / "handwritten_full_test.jsonl")],
        help="batches of descriptions; each is reported alone, by style, and all together",
    )
    parser.add_argument("--split", default="test", help="the split the positions are in")
    parser.add_argument("--out", default="benchmarks/results/handwritten.json")
    args = parser.parse_args()
    data = Path(args.data)
    batches = {Path(f).stem: load(Path(f)) for f in args.files}
    localizer = Localizer.load(data, Path(args.coarse), Path(args.fine), split=args.split)
    everything = [item for items in batches.values() for item in items]
    results = {"all": report(localizer, data, everything)}
    if len(batches) > 1:
        results["per_batch"] = {
            name: report(localizer, data, items) for name, items in batches.items()
        }
    styles = sorted({str(i["style"]) for i in everything if i.get("style")})
    if styles:
        results["per_style"] = {
            style: report(localizer, data, [i for i in everything if i.get("style") == style])
            for style in styles
        }
    _show("all", results["all"])
    for group in ("per_batch", "per_style"):
        for name, r in results.get(group, {}).items():
            _show(name, r)
    write_results(
        {**machine(), "files": [str(f) for f in args.files], "split": args.split, **results},
        Path(args.out),
    )


if __name__ == "__main__":
    main()

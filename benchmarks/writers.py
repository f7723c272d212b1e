"""Descriptions written by independent writers: the sheets they write from, and their
answers turned into annotated descriptions for ``handwritten.py``.

A writer gets ``benchmarks/writers/BRIEF.md`` and a sheet: for each position, what a
person standing there perceives (every object of the position's cell within 15 m: what it
is in plain words, its colour as the scanner's camera saw it, where it lies and how far,
its size). Nothing else: not the reader, its lexicon, the phrasing generators, the
dataset's template or earlier descriptions. The writer answers with one JSON line per
position: the description and, for each thing it names, the words, the object of the
sheet (or null for something not on it), the colour words and the direction as meant.

``collect`` checks the answers against the sheet and writes ``handwritten.py``'s format
with what the writer saw (``perceived``: every object of the sheet, its class, the distance
and direction of its nearest part, the direction of its middle) and the direction said:
the hints a perfect reader would take (the named object's class; the colour words named
as the reader names them, ``people.color_name``: by how people use them on the scanner's
colours;
the position's relation to the object, the inverse of the direction said), plus what the
writer named that is not in the map.

    python benchmarks/writers.py sheet --data DATA --split test --count 100 --seed 1 \\
        --out benchmarks/writers/test_b1
    python benchmarks/writers.py collect --sheet benchmarks/writers/test_b1 \\
        --answers ANSWERS.jsonl --out benchmarks/data/writers_test_b1.jsonl
    python benchmarks/writers.py stats --files benchmarks/data/writers/kitti360_dev_b*.jsonl \\
        --out benchmarks/results/writers_dev.json
    python benchmarks/writers.py model --files benchmarks/data/writers/kitti360_dev_b*.jsonl
    python benchmarks/writers.py recolour --files $(ls benchmarks/data/writers/kitti360_*.jsonl \\
        | grep -v answers)

``stats``: how the writers describe (objects named per description, how often a colour is
said and for which classes, directions, distances, things not in the map, words) and the
reader's per-hint accuracy at reading them, overall and per style. ``model``: the
description model that training draws hints from (``text2pos.language.people``), fitted on
development batches only and written into the package (``text2pos/language/people.json``).
``recolour``: after ``model``, the perfect reader's colour names of every collected batch
again, as the refitted model names their colour words.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from common import machine, write_results
from handwritten import load, pair_reading, score_reading
from matplotlib import colors as mcolors

from text2pos.dataset.schema import Scene, read_splits
from text2pos.errors import InputError
from text2pos.io import read_json, write_json, write_text
from text2pos.labels import color_name
from text2pos.language import people
from text2pos.language.lexicon import color_of, split_color_phrase
from text2pos.language.reader import OPPOSITE, read_description

HERE = Path(__file__).parent
REACH_M = 15.0  # KITTI360Pose describes objects whose closest point is this near
ON_TOP_M = 1.5  # the dataset's on-top radius

# The styles the parts of a sheet are written in (benchmarks/writers/PROMPT.md): position i
# of part k gets STYLES[(i + 3 k) % 10].
STYLES = (
    "a text message to a friend who is coming to meet you",
    "a quick note to a delivery driver",
    "a phone call to emergency services, spoken and a bit stressed",
    "a careful, precise report for a surveyor",
    "a child of about ten explaining where they are",
    "a non-native English speaker: simple words, small grammar slips",
    "hurried typing on a phone: lowercase, typos, abbreviations",
    "a very short message, as few words as possible",
    "a chatty, rambling description",
    "directions for a taxi pickup",
)
PART_SIZE = 25  # positions per writer

# What each class is, in plain words, as a passer-by would recognise it.
PLAIN = {
    "building": "a building (its facade)",
    "pole": "a pole or post",
    "traffic light": "a traffic light",
    "traffic sign": "a traffic sign",
    "garage": "a garage",
    "stop": "a bus or tram stop shelter",
    "smallpole": "a short post or bollard",
    "lamp": "a street lamp",
    "trash bin": "a rubbish bin",
    "vending machine": "a vending machine",
    "box": "a utility box (a metal cabinet by the street)",
    "sidewalk": "a stretch of pavement (sidewalk)",
    "road": "a stretch of road",
    "parking": "a parking area",
    "wall": "a wall",
    "fence": "a fence",
    "guard rail": "a guard rail",
    "bridge": "a bridge",
    "tunnel": "a tunnel",
    "vegetation": "vegetation (trees, bushes or a hedge)",
    "terrain": "a patch of grass or bare ground",
}
COMPASS = ("north", "north-east", "east", "south-east", "south", "south-west", "west", "north-west")
DIRECTIONS_SAID = (*COMPASS, "here")
# The position's relation to an object said to lie in a direction from the speaker; a
# diagonal counts as its first compass point (north-east of me: the object is north).
RELATION_OF_SAID = {
    "north": "south",
    "south": "north",
    "east": "west",
    "west": "east",
    "here": "on-top",
}


def compass(vector: np.ndarray) -> tuple[str, int]:
    """The 8-point compass name and bearing (degrees clockwise from north) of an xy
    vector (x east, y north)."""
    bearing = float(np.degrees(np.arctan2(vector[0], vector[1]))) % 360.0
    return COMPASS[int((bearing + 22.5) // 45) % 8], int(round(bearing)) % 360


def perceived(scene: Scene, pose_index: int) -> list[dict]:
    """What a person at the position perceives: the objects of its cell whose nearest
    point lies within ``REACH_M``, nearest first, with ``key`` (the cell object index)."""
    pose = scene.queries["pose_xy"][pose_index].astype(np.float64)
    c = int(scene.queries["pose_cell"][pose_index])
    cell = scene.cell(c)
    box, (z0, _) = cell["box"], scene.cells["z_range"][c]
    size = box[2] - box[0]
    out = []
    for j, obj in enumerate(cell["objects"]):
        xyz = obj["xyz"] * size + [box[0], box[1], z0]
        d = xyz[:, :2] - pose
        distance = np.linalg.norm(d, axis=1)
        nearest = int(distance.argmin())
        if distance[nearest] > REACH_M:
            continue
        middle = xyz[:, :2].mean(0) - pose
        spread = xyz[:, :2] - xyz[:, :2].mean(0)
        _, axes = np.linalg.eigh(spread.T @ spread)
        extent = np.ptp(spread @ axes, axis=0)[::-1]
        rgb = obj["rgb"].astype(np.float64).mean(0)
        near_name, near_bearing = compass(d[nearest])
        mid_name, mid_bearing = compass(middle)
        out.append(
            {
                "key": j,
                "class": obj["class_name"],
                "rgb": rgb.round(1).tolist(),
                "what": PLAIN[obj["class_name"]],
                "colour": mcolors.to_hex(rgb / 255.0),
                "nearest_part": {
                    "distance_m": round(float(distance[nearest]), 1),
                    "direction": near_name,
                    "bearing_deg": near_bearing,
                },
                "middle": {
                    "distance_m": round(float(np.linalg.norm(middle)), 1),
                    "direction": mid_name,
                    "bearing_deg": mid_bearing,
                },
                "size_m": [round(float(e), 1) for e in extent],
                "height_m": round(float(np.ptp(xyz[:, 2])), 1),
                "you_stand_on_or_under_it": bool(distance[nearest] < ON_TOP_M),
            }
        )
    return sorted(out, key=lambda o: o["nearest_part"]["distance_m"])


def sheet(data: Path, split: str, count: int, seed: int, out: Path) -> Path:
    """Write ``out/sheet.json`` and ``out/key.json`` (scene, pose and object keys, for
    ``collect``) for ``count`` positions drawn evenly over the split's scenes, and what
    each writer gets: ``out/BRIEF.md`` and the parts ``out/sheet_w{k}.jsonl`` of
    ``PART_SIZE`` positions, one JSON line each with its style."""
    scenes = [Scene(data, name) for name in read_splits(data)[split]]
    rng = np.random.default_rng(seed)
    orders = [rng.permutation(len(s.queries["pose_xy"])) for s in scenes]
    positions, keys = [], []
    for i in range(count):
        s = i % len(scenes)
        pose_index = int(orders[s][i // len(scenes)])
        objects = perceived(scenes[s], pose_index)
        name = f"P{i + 1:03d}"
        positions.append(
            {
                "id": name,
                "objects": [
                    {"id": k + 1, **{f: o[f] for f in o if f not in ("key", "class", "rgb")}}
                    for k, o in enumerate(objects)
                ],
            }
        )
        keys.append(
            {
                "id": name,
                "scene": scenes[s].name,
                "pose_index": pose_index,
                "pose_xy": scenes[s].queries["pose_xy"][pose_index].tolist(),
                "objects": [
                    {"id": k + 1, "key": o["key"], "class": o["class"], "rgb": o["rgb"]}
                    for k, o in enumerate(objects)
                ],
            }
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sheet.json", {"positions": positions})
    write_json(out / "key.json", {"data": str(data), "split": split, "positions": keys})
    write_text(out / "BRIEF.md", (HERE / "writers" / "BRIEF.md").read_text())
    for k in range(0, len(positions), PART_SIZE):
        part = positions[k : k + PART_SIZE]
        w = k // PART_SIZE
        lines = [
            json.dumps({"id": p["id"], "style": STYLES[(i + 3 * w) % len(STYLES)], **p})
            for i, p in enumerate(part)
        ]
        write_text(out / f"sheet_w{w + 1}.jsonl", "\n".join(lines) + "\n")
    return out


def collect(sheet_dir: Path, answers: Path, out: Path) -> Path:
    """Check a writer's answers against the sheet's key and write the annotated
    descriptions (``handwritten.py``'s format, one JSON line each)."""
    key = {p["id"]: p for p in read_json(Path(sheet_dir) / "key.json")["positions"]}
    sheet = {p["id"]: p for p in read_json(Path(sheet_dir) / "sheet.json")["positions"]}
    lines = []
    unknown_colours = []
    for number, line in enumerate(Path(answers).read_text().splitlines(), 1):
        if not line.strip():
            continue
        where = f"{answers}:{number}"
        try:
            answer = json.loads(line)
        except json.JSONDecodeError as error:
            raise InputError(f"{where}: not JSON ({error.msg})") from None
        if answer.get("id") not in key:
            raise InputError(f"{where}: unknown position id {answer.get('id')!r}")
        position, text = key[answer["id"]], answer["description"]
        objects = {o["id"]: o for o in position["objects"]}
        hints, extras, cursor = [], [], 0
        for mention in answer["mentions"]:
            words = mention["words"]
            start = text.find(words, cursor)
            start = text.find(words) if start < 0 else start
            if start < 0:
                raise InputError(f"{where}: {words!r} is not in the description")
            cursor = start + len(words)
            said = mention.get("direction")
            if said is not None and said not in DIRECTIONS_SAID:
                raise InputError(f"{where}: direction {said!r} is not one of {DIRECTIONS_SAID}")
            if mention.get("object") is None:
                extras.append({"span": [start, start + len(words)], "text": words})
                continue
            if mention["object"] not in objects:
                raise InputError(f"{where}: object {mention['object']!r} is not on the sheet")
            colour = perfect_colour(mention.get("colour_words"))
            if mention.get("colour_words") and colour is None:
                unknown_colours.append(mention["colour_words"])
            relation = RELATION_OF_SAID.get(said.split("-")[0]) if said else None
            hints.append(
                {
                    "span": [start, start + len(words)],
                    "text": words,
                    "class": objects[mention["object"]]["class"],
                    "color": colour,
                    "relation": relation,
                    "object": mention["object"],
                    "colour_words": mention.get("colour_words"),
                    "distance_m": mention.get("distance_m"),
                    "direction_said": said,
                }
            )
        lines.append(
            {
                "scene": position["scene"],
                "pose_index": position["pose_index"],
                "pose_xy": position["pose_xy"],
                "heading": None,
                "description": text,
                "style": answer.get("style"),
                "hints": hints,
                "not_in_map": extras,
                # everything the writer saw, named or not: which objects people choose
                "perceived": [
                    {
                        "object": o["id"],
                        "class": objects[o["id"]]["class"],
                        "nearest_m": o["nearest_part"]["distance_m"],
                        "nearest_direction": o["nearest_part"]["direction"],
                        "middle_direction": o["middle"]["direction"],
                        "rgb": objects[o["id"]]["rgb"],
                    }
                    for o in sheet[answer["id"]]["objects"]
                ],
            }
        )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_batch(out, lines)
    if unknown_colours:
        print(f"colour words the reader cannot name (kept as no colour): {unknown_colours}")
    print(f"{len(lines)} descriptions, {sum(len(i['hints']) for i in lines)} hints -> {out}")
    return out


def describe(items: list[dict]) -> dict:
    """How the descriptions describe: per description the objects named, things not in the
    map and words; per named object the shares with a colour, a direction, a distance;
    the colour share per class and the relations' shares."""
    hints = [h for item in items for h in item["hints"]]
    by_class: dict[str, list[bool]] = {}
    for h in hints:
        by_class.setdefault(h["class"], []).append(h["color"] is not None)
    relations: dict[str, int] = {}
    for h in hints:
        relations[str(h["relation"])] = relations.get(str(h["relation"]), 0) + 1
    # the compass directions said (not "here"), and whether each is the direction of the
    # object's nearest part or of its middle as the sheet gave them
    said = []
    for item in items:
        seen = {o["object"]: o for o in item.get("perceived", [])}
        for h in item["hints"]:
            if h.get("direction_said") not in (None, "here") and h["object"] in seen:
                said.append((h["direction_said"], seen[h["object"]]))
    directions = {
        "said": len(said),
        "diagonal": float(np.mean(["-" in d for d, _ in said])) if said else None,
        "nearest_part": float(np.mean([d == o["nearest_direction"] for d, o in said]))
        if said
        else None,
        "middle": float(np.mean([d == o["middle_direction"] for d, o in said])) if said else None,
    }
    return {
        "descriptions": len(items),
        "directions": directions,
        "objects_named": float(np.mean([len(i["hints"]) for i in items])),
        "not_in_map": float(np.mean([len(i["not_in_map"]) for i in items])),
        "words_median": float(np.median([len(i["description"].split()) for i in items])),
        "colour_said": float(np.mean([h["color"] is not None for h in hints])),
        "direction_said": float(np.mean([h["relation"] is not None for h in hints])),
        "distance_said": float(np.mean([h.get("distance_m") is not None for h in hints])),
        "relations": {k: v / len(hints) for k, v in sorted(relations.items())},
        "colour_said_per_class": {
            k: {"named": len(v), "colour_said": float(np.mean(v))}
            for k, v in sorted(by_class.items(), key=lambda kv: -len(kv[1]))
        },
    }


def reading(items: list[dict]) -> dict:
    """The reader's per-hint accuracy (class, colour, relation, all three) and refusals;
    and of the hints the writer gave no direction, the share the reader gave one
    (``no_direction_read_as_one``, of all hints) and how often that is where the object
    lies, its nearest part or middle within a neighbouring compass point
    (``of_those_where_it_lies``)."""
    right = {"class": 0, "color": 0, "relation": 0, "all": 0, "hints": 0}
    refused, inferred, inferred_true = 0, 0, 0
    for item in items:
        try:
            hints = read_description(item["description"], item.get("heading")).hints
        except InputError:
            refused += 1
            right["hints"] += len(item["hints"])
            continue
        pairs = pair_reading(item, hints)
        for key, value in score_reading(item, hints, pairs).items():
            right[key] += value
        seen = {o["object"]: o for o in item.get("perceived", [])}
        for truth, read, _ in pairs:
            if truth["relation"] is None and read.relation in OPPOSITE:
                inferred += 1
                lies = OPPOSITE[read.relation]  # where the object is from the speaker
                o = seen.get(truth["object"], {})
                ways = (o.get("nearest_direction") or "", o.get("middle_direction") or "")
                inferred_true += any(lies in way.split("-") for way in ways)
    total = max(right.pop("hints"), 1)
    return {
        "refused": refused,
        **{k: v / total for k, v in right.items()},
        "no_direction_read_as_one": inferred / total,
        "of_those_where_it_lies": inferred_true / inferred if inferred else None,
    }


def colour_agreement(batches: dict[str, list[dict]]) -> dict:
    """How often a colour said comes to the named object's own colour name (from its
    recorded RGB): by the tables alone (``lexicon.color_of``), and by the description
    model fitted on the other batches (each batch held out in turn)."""
    right = {"tables": 0, "model": 0, "said": 0}
    for held in batches:
        rest = [i for name, items in batches.items() if name != held for i in items]
        model = people.fit(rest)
        for item in batches[held]:
            seen = {o["object"]: o for o in item["perceived"]}
            for h in item["hints"]:
                phrase = split_color_phrase(h["colour_words"]) if h["colour_words"] else None
                if phrase is None or "rgb" not in seen.get(h["object"], {}):
                    continue
                own = str(color_name(np.asarray(seen[h["object"]]["rgb"], dtype=float)))
                right["said"] += 1
                right["tables"] += color_of(*phrase) == own
                right["model"] += model.color_name(*phrase) == own
    said = max(right["said"], 1)
    return {"said": right["said"], "tables": right["tables"] / said, "model": right["model"] / said}


def stats(files: list[Path], out: Path) -> dict:
    items = [dict(item, batch=Path(f).stem) for f in files for item in load(Path(f))]
    batches = {Path(f).stem: [i for i in items if i["batch"] == Path(f).stem] for f in files}
    styles = sorted({str(i.get("style")) for i in items})
    results = {
        **machine(),
        "files": [str(f) for f in files],
        "descriptions": describe(items),
        "colour_agreement": colour_agreement(batches) if len(batches) > 1 else None,
        "reader": reading(items),
        "reader_per_style": {
            s: reading([i for i in items if str(i.get("style")) == s]) for s in styles
        },
    }
    write_results(results, out)
    d, r = results["descriptions"], results["reader"]
    print(
        f"{d['descriptions']} descriptions: {d['objects_named']:.2f} objects named, colour said "
        f"for {d['colour_said']:.2f}, a direction for {d['direction_said']:.2f}, a distance for "
        f"{d['distance_said']:.2f}; reader right on all three for {r['all']:.3f} of the hints "
        f"(class {r['class']:.3f}, colour {r['color']:.3f}, relation {r['relation']:.3f})"
    )
    return results


def write_batch(path: Path, items: list[dict]) -> None:
    """A collected batch: one annotated description per JSON line (``handwritten.load``)."""
    write_text(path, "".join(json.dumps(item) + "\n" for item in items))


def perfect_colour(colour_words: str | None) -> str | None:
    """The colour name a perfect reader takes from a mention's colour words: the words
    named as the reader names them (``people.color_name``), None for none or for words
    it cannot name."""
    phrase = split_color_phrase(colour_words) if colour_words else None
    return people.color_name(*phrase) if phrase else None


def recolour(files: list[Path]) -> list[Path]:
    """Name the colour words of collected batches again with the shipped description model
    (after ``model`` refits it, the names a perfect reader takes change with the reader's);
    each file is rewritten whole, and only where a name changed."""
    for f in files:
        items = load(Path(f))
        changed = 0
        for item in items:
            for h in item["hints"]:
                colour = perfect_colour(h.get("colour_words"))
                changed += colour != h["color"]
                h["color"] = colour
        if changed:
            write_batch(Path(f), items)
        print(f"{f}: {changed} colour names changed")
    return files


def model(files: list[Path], out: Path) -> Path:
    """The description model of the development batches ``files``, written to ``out``."""
    fitted = people.fit([item for f in files for item in load(Path(f))], [str(f) for f in files])
    write_json(out, fitted.to_dict())
    shares = ", ".join(
        f"{c} {fitted.colour_said[c]:.2f}"
        for c in sorted(fitted.named, key=lambda c: -fitted.named[c])[:6]
    )
    print(
        f"{fitted.descriptions} descriptions: a colour for {fitted.colour_said_overall:.2f} "
        f"of the named objects ({shares}), a direction for "
        f"{fitted.direction_said_overall:.2f} -> {out}"
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    make = commands.add_parser("sheet", help="the sheets writers write from")
    make.add_argument("--data", required=True)
    make.add_argument("--split", default="test")
    make.add_argument("--count", type=int, default=100)
    make.add_argument("--seed", type=int, default=1)
    make.add_argument("--out", required=True)
    take = commands.add_parser("collect", help="answers to annotated descriptions")
    take.add_argument("--sheet", required=True)
    take.add_argument("--answers", required=True)
    take.add_argument("--out", required=True)
    count = commands.add_parser("stats", help="how they describe; the reader on them")
    count.add_argument("--files", nargs="+", required=True)
    count.add_argument("--out", required=True)
    fit = commands.add_parser("model", help="the description model training draws from")
    fit.add_argument("--files", nargs="+", required=True, help="development batches only")
    fit.add_argument("--out", default=str(people.MODEL_PATH))
    again = commands.add_parser("recolour", help="colour names again, after model")
    again.add_argument("--files", nargs="+", required=True)
    args = parser.parse_args()
    try:
        if args.command == "sheet":
            print(sheet(Path(args.data), args.split, args.count, args.seed, Path(args.out)))
        elif args.command == "collect":
            collect(Path(args.sheet), Path(args.answers), Path(args.out))
        elif args.command == "model":
            model([Path(f) for f in args.files], Path(args.out))
        elif args.command == "recolour":
            recolour([Path(f) for f in args.files])
        else:
            stats([Path(f) for f in args.files], Path(args.out))
    except InputError as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()

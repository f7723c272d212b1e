"""Can MiniLM sentence embeddings name the class of an object word the lexicon lacks?

Each word outside ``language/lexicon.py`` ("oak", "dumpster", "viaduct") is embedded as
"a WORD" and given the class of the most similar lexicon name; words that name no object
of the 21 classes ("morning", "dog", "car") should fall below the threshold. Prints, per
similarity threshold, the share of object words accepted with the right class, accepted
with a wrong one, and the share of non-object words accepted; writes JSON.

    python benchmarks/class_words.py --out benchmarks/results/class_words
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from common import machine, write_results

from text2pos.inputs.text import sentence_model
from text2pos.language.lexicon import class_phrases

# Object words the lexicon does not list, with the class a person means by them.
OBJECT_WORDS = {
    "oak": "vegetation",
    "pine": "vegetation",
    "birch": "vegetation",
    "conifer": "vegetation",
    "maple": "vegetation",
    "garden": "vegetation",
    "boxwood": "vegetation",
    "boulevard": "road",
    "alley": "road",
    "motorway": "road",
    "drive": "road",
    "cottage": "building",
    "warehouse": "building",
    "bungalow": "building",
    "villa": "building",
    "cathedral": "building",
    "hut": "building",
    "flats": "building",
    "pasture": "terrain",
    "turf": "terrain",
    "grassy strip": "terrain",
    "kerb": "sidewalk",
    "curb": "sidewalk",
    "promenade": "sidewalk",
    "dumpster": "trash bin",
    "waste container": "trash bin",
    "skip": "trash bin",
    "signboard": "traffic sign",
    "barricade": "guard rail",
    "palisade": "fence",
    "viaduct": "bridge",
    "pylon": "pole",
    "streetcar stop": "stop",
    "shelter": "stop",
    "lamplight": "lamp",
    "lightpost": "lamp",
    "utility cabinet": "box",
}
# Words that name nothing of the 21 classes.
OTHER_WORDS = (
    "morning feeling dog car person sky cloud weather friend phone noise minute way bicycle "
    "cyclist truck music smell sun rain idea jacket coffee child bird cat time moment thing "
    "view".split()
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="benchmarks/results/class_words")
    args = parser.parse_args()
    phrases = class_phrases()
    names = sorted(phrases)
    model = sentence_model()
    lexicon = model.encode([f"a {n}" for n in names], normalize_embeddings=True)

    def best(words: list[str]) -> tuple[list[str], np.ndarray]:
        similarity = model.encode([f"a {w}" for w in words], normalize_embeddings=True) @ (
            lexicon.T
        )
        return [phrases[names[j]] for j in similarity.argmax(1)], similarity.max(1)

    objects = sorted(OBJECT_WORDS)
    classes, object_similarity = best(objects)
    right = np.array([c == OBJECT_WORDS[w] for c, w in zip(classes, objects)])
    _, other_similarity = best(list(OTHER_WORDS))
    rows = {}
    print("| threshold | object words right | object words wrong | other words accepted |")
    print("|---|---|---|---|")
    for threshold in (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8):
        accepted = object_similarity >= threshold
        rows[threshold] = {
            "object_right": float((accepted & right).mean()),
            "object_wrong": float((accepted & ~right).mean()),
            "other_accepted": float((other_similarity >= threshold).mean()),
        }
        r = rows[threshold]
        print(
            f"| {threshold} | {r['object_right']:.2f} | {r['object_wrong']:.2f} "
            f"| {r['other_accepted']:.2f} |"
        )
    results = {
        **machine(),
        "object_words": len(objects),
        "other_words": len(OTHER_WORDS),
        "thresholds": rows,
        "per_word": {
            w: {"class": c, "similarity": float(s), "right": bool(ok)}
            for w, c, s, ok in zip(objects, classes, object_similarity, right)
        },
    }
    write_results(results, Path(args.out) / "class_words.json")


if __name__ == "__main__":
    main()

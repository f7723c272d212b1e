"""Descriptions in a person's words, generated from hints: the evaluation's held-out
phrasings.

``held_out`` writes each hint (class, colour, where the position is relative to the
object) with sentence frames and names of its own: they were written apart from the
reader's rules and lexicon and are never used to build or tune them, so evaluating on them
measures how the reader (and the models behind it) generalise to phrasings they were not
made for. Seeded: the same hints and seed give the same text.
"""

from __future__ import annotations

import numpy as np

OPPOSITE = {"north": "south", "south": "north", "east": "west", "west": "east"}

# Frames for a hint with a direction d: {obj} is the object phrase, {d} the direction of the
# position from the object, {o} the direction of the object from the speaker.
_DIRECTION_FRAMES = (
    "{Obj} stands to the {o} of me.",
    "I'm {d} of {obj}.",
    "{Obj} is on my {o} side.",
    "Off to my {o} there's {obj}.",
    "I can see {obj} {o} of me.",
    "Looking {o}, I see {obj} right next to me.",
    "There is {obj} just {o} of where I am standing.",
    "My position is {d} of {obj}.",
)
_ON_TOP_FRAMES = (
    "I'm standing on {obj}.",
    "I'm right on {obj}.",
    "Currently I am at {obj}.",
    "I'm on top of {obj}.",
    "Standing in the middle of {obj}.",
)
# Everyday names per class, written for the evaluation alone.
_NAMES = {
    "building": ("building", "house", "apartment building", "office building", "tall house"),
    "pole": ("pole", "metal post", "tall pole", "post"),
    "traffic light": ("traffic light", "set of traffic lights", "signal light"),
    "traffic sign": ("road sign", "traffic sign", "street sign", "sign"),
    "garage": ("garage", "car garage"),
    "stop": ("bus stop", "bus shelter"),
    "smallpole": ("bollard", "short post", "small pole"),
    "lamp": ("street lamp", "lamp post", "streetlight", "lamp"),
    "trash bin": ("bin", "trash can", "litter bin", "rubbish bin"),
    "vending machine": ("vending machine", "ticket machine"),
    "box": ("utility box", "box", "electrical cabinet"),
    "sidewalk": ("sidewalk", "pavement", "footpath", "walkway"),
    "road": ("road", "street", "lane"),
    "parking": ("parking lot", "car park", "parking area"),
    "wall": ("wall", "low wall"),
    "fence": ("fence", "wire fence", "railing"),
    "guard rail": ("guard rail", "crash barrier"),
    "bridge": ("bridge",),
    "tunnel": ("tunnel",),
    "vegetation": ("trees", "bushes", "hedge", "shrubs", "greenery", "tree"),
    "terrain": ("grass", "lawn", "patch of grass", "grassy area"),
}
# Everyday words per colour name (None: the colour is not said).
_COLORS = {
    "dark-green": ("dark green", "deep green"),
    "gray": ("grey", "gray", "greyish"),
    "gray-green": ("grey-green", "greenish grey"),
    "bright-gray": ("light grey", "pale grey", "light gray"),
    "dark-gray": ("dark grey", "dark gray"),
    "black": ("black", "blackish"),
    "green": ("green",),
    "beige": ("beige", "sandy", "cream"),
}
_PLURAL_NAMES = {"trees", "bushes", "shrubs", "set of traffic lights"}


def _object_phrase(
    rng: np.random.Generator, class_name: str, color: str | None
) -> tuple[str, str | None]:
    """The phrase for an object, and the colour it says (people leave some out)."""
    name = str(rng.choice(_NAMES[class_name]))
    said = color if color is not None and rng.random() < 0.85 else None
    words = f"{rng.choice(_COLORS[said])} {name}" if said else name
    if name in _PLURAL_NAMES:
        return ("some " if rng.random() < 0.5 else "") + words, said
    article = "an" if words[0] in "aeiou" else "a"
    return f"{article if rng.random() < 0.7 else 'the'} {words}", said


def held_out(
    hints: list[tuple[str, str | None, str]], rng: np.random.Generator
) -> tuple[list[str], list[tuple[str, str | None, str]]]:
    """The sentences of one description of ``hints`` (class, colour or None, relation:
    north/east/south/west/on-top), one per hint, in the held-out frames and names (the
    description is the sentences joined by spaces); and the hints as written, with the
    colour None where the sentence leaves it out."""
    sentences, written = [], []
    for class_name, color, relation in hints:
        obj, said = _object_phrase(rng, class_name, color)
        written.append((class_name, said, relation))
        if relation == "on-top":
            frame = str(rng.choice(_ON_TOP_FRAMES))
            sentences.append(frame.format(obj=obj))
        else:
            frame = str(rng.choice(_DIRECTION_FRAMES))
            capital = obj[0].upper() + obj[1:]
            sentences.append(frame.format(obj=obj, Obj=capital, d=relation, o=OPPOSITE[relation]))
    return sentences, written

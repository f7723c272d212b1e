"""The words people use for the 21 object classes and for colours.

Class names map to KITTI360Pose's class names (``labels.CLASS_NAMES``); colour words map to
the 8 colour names of the hints (``labels.COLOR_NAMES``), its own names directly and every
other colour word through its RGB value and the nearest colour centre.
"""

from __future__ import annotations

import re

import numpy as np

from text2pos.labels import CLASS_NAMES, COLOR_CENTERS_RGB, COLOR_NAMES

# Everyday names of each class, singular; plurals are derived (``plural``). Several words
# name more than one thing ("post", "light"): the list keeps the reading a street-level
# description most often means, and multiword names win over their parts.
CLASS_WORDS: dict[str, tuple[str, ...]] = {
    "building": (
        "building",
        "house",
        "block",
        "apartment",
        "apartment block",
        "office",
        "office block",
        "shop",
        "store",
        "facade",
        "skyscraper",
        "tower",
        "church",
        "hotel",
        "school",
        "residential building",
        "apartment building",
        "office building",
        "home",
    ),
    "pole": (
        "pole",
        "post",
        "mast",
        "utility pole",
        "telephone pole",
        "power pole",
        "electricity pole",
        "flagpole",
        "metal pole",
    ),
    "traffic light": (
        "traffic light",
        "traffic signal",
        "signal",
        "stoplight",
        "stop light",
        "traffic lamp",
        "pedestrian light",
    ),
    "traffic sign": (
        "traffic sign",
        "road sign",
        "street sign",
        "sign",
        "signpost",
        "stop sign",
        "speed limit sign",
        "direction sign",
        "warning sign",
    ),
    "garage": ("garage", "carport", "shed", "car port"),
    "stop": ("bus stop", "tram stop", "bus shelter", "stop"),
    "smallpole": (
        "small pole",
        "bollard",
        "short post",
        "little pole",
        "low post",
        "short pole",
        "small post",
        "little post",
    ),
    "lamp": (
        "lamp",
        "street lamp",
        "streetlamp",
        "lamp post",
        "lamppost",
        "street light",
        "streetlight",
        "light pole",
        "lantern",
        "street lantern",
    ),
    "trash bin": (
        "trash bin",
        "bin",
        "garbage can",
        "trash can",
        "rubbish bin",
        "litter bin",
        "waste bin",
        "dustbin",
        "wastebasket",
        "garbage bin",
        "recycling bin",
    ),
    "vending machine": (
        "vending machine",
        "ticket machine",
        "parking meter",
        "drinks machine",
        "machine",
        "kiosk",
    ),
    "box": (
        "box",
        "electrical box",
        "utility box",
        "electric box",
        "junction box",
        "cabinet",
        "crate",
        "switch box",
    ),
    "sidewalk": (
        "sidewalk",
        "pavement",
        "footpath",
        "footway",
        "walkway",
        "pedestrian path",
        "side walk",
        "path",
        "kerb",
        "curb",
    ),
    "road": (
        "road",
        "street",
        "lane",
        "carriageway",
        "avenue",
        "roadway",
        "asphalt",
        "highway",
        "pedestrian crossing",
        "zebra crossing",
        "intersection",
        "junction",
    ),
    "parking": (
        "parking",
        "car park",
        "parking lot",
        "parking space",
        "parking area",
        "parking spot",
        "parking place",
        "parking bay",
    ),
    "wall": ("wall", "stone wall", "brick wall", "concrete wall"),
    "fence": ("fence", "railing", "fencing", "picket fence"),
    "guard rail": (
        "guard rail",
        "guardrail",
        "crash barrier",
        "barrier",
        "safety barrier",
        "road barrier",
    ),
    "bridge": ("bridge", "overpass", "flyover", "footbridge"),
    "tunnel": ("tunnel", "underpass"),
    "vegetation": (
        "vegetation",
        "tree",
        "bush",
        "shrub",
        "hedge",
        "greenery",
        "plant",
        "foliage",
        "hedgerow",
        "shrubbery",
        "tree line",
        "treeline",
    ),
    "terrain": (
        "terrain",
        "grass",
        "lawn",
        "meadow",
        "field",
        "soil",
        "dirt",
        "grassland",
        "verge",
        "grass verge",
        "patch of grass",
        "green space",
        "green area",
        "grassy area",
        "grass area",
        "grassy patch",
        "grass strip",
        "ground",
        "bare ground",
        "earth",
        "gravel",
        "mud",
        "park",
    ),
}

# Words that never name a colour although they sit where one would ("a tall building").
ADJECTIVES: frozenset[str] = frozenset(
    "tall big large small little old new high low short long wide narrow huge tiny modern "
    "wooden metal metallic concrete brick stone round square single lone parked empty busy "
    "main nearby closest nearest other second first".split()
)

# RGB (0-255) of everyday colour words; the dataset's 8 names stand for their centres.
_OWN = {name: tuple(rgb) for name, rgb in zip(COLOR_NAMES, COLOR_CENTERS_RGB.tolist())}
COLOR_RGB: dict[str, tuple[float, float, float]] = {
    **{name: _OWN[name] for name in COLOR_NAMES},
    "gray": _OWN["gray"],
    "white": (240, 240, 236),
    "whitish": (232, 232, 226),
    "silver": (196, 198, 194),
    "offwhite": (228, 226, 214),
    "cream": (232, 224, 196),
    "ivory": (236, 232, 214),
    "sand": (196, 182, 150),
    "sandy": (196, 182, 150),
    "tan": (190, 170, 130),
    "khaki": (180, 170, 130),
    "brown": (110, 84, 62),
    "red": (170, 50, 45),
    "orange": (210, 130, 60),
    "yellow": (215, 200, 80),
    "blue": (70, 90, 150),
    "purple": (110, 70, 120),
    "pink": (220, 160, 170),
    "olive": (90, 95, 50),
    "charcoal": (54, 56, 58),
    "anthracite": (60, 62, 64),
}
# Modifier + one of the 8 names: the name the modifier means on that palette.
_SHADES = {
    ("light", "gray"): "bright-gray",
    ("dark", "gray"): "dark-gray",
    ("dark", "green"): "dark-green",
    ("light", "green"): "gray-green",
    ("light", "beige"): "beige",
    ("dark", "beige"): "gray",
}
_MODIFIERS = {
    "light": "light",
    "pale": "light",
    "bright": "light",
    "dark": "dark",
    "deep": "dark",
    "very dark": "dark",
    "very light": "light",
    "very pale": "light",
    "medium": "",
    "mid": "",
    "jet": "dark",
    "pitch": "dark",
    "charcoal": "dark",
}
MODIFIER_WORDS: tuple[str, ...] = tuple(sorted(_MODIFIERS, key=len, reverse=True))


def normalize_color_word(word: str) -> str:
    """British and -ish spellings to the base word: ``greyish`` -> ``gray``."""
    word = word.lower().replace("grey", "gray").replace("colour", "color")
    word = re.sub(r"[\s-]+colored$", "", word)  # "grey-coloured" -> "gray"
    if word.endswith("ish") and word[:-3] in COLOR_RGB:
        word = word[:-3]
    elif word.endswith("ish") and word[:-4] in COLOR_RGB:  # "greenish" -> "green"
        word = word[:-4]
    return word.replace("off-white", "offwhite")


def nearest_color(rgb: tuple[float, float, float]) -> str:
    d = ((COLOR_CENTERS_RGB - np.asarray(rgb, np.float64)) ** 2).sum(-1)
    return COLOR_NAMES[int(d.argmin())]


def color_of(modifier: str | None, words: list[str]) -> str:
    """One of the 8 colour names for a colour phrase: an optional modifier (light, dark,
    ...) and one or two colour words (``["gray", "green"]`` for "grey-green")."""
    words = [normalize_color_word(w) for w in words]
    shade = _MODIFIERS.get(modifier) if modifier else None
    if len(words) == 2 and shade is None and words[0] in _MODIFIERS:  # "charcoal-grey"
        shade, words = _MODIFIERS[words[0]], words[1:]
    if len(words) == 2 and set(words) == {"gray", "green"}:
        return "gray-green"
    if len(words) == 1 and words[0] in COLOR_NAMES and shade is None:
        return words[0]
    if len(words) == 1 and shade and (shade, words[0]) in _SHADES:
        return _SHADES[(shade, words[0])]
    rgb = np.mean([COLOR_RGB[w] for w in words], axis=0)
    if shade == "light":
        rgb = rgb + 0.6 * (255 - rgb)
    elif shade == "dark":
        rgb = rgb * 0.55
    return nearest_color(tuple(rgb))


def plural(word: str) -> str:
    """The plural of a name's last word: "bush" -> "bushes", "lamp post" -> "lamp posts"."""
    head, _, last = word.rpartition(" ")
    if last.endswith(("s", "x", "sh", "ch")):
        last += "es"
    elif last.endswith("y") and last[-2:-1] not in "aeiou":
        last = last[:-1] + "ies"
    else:
        last += "s"
    return f"{head} {last}" if head else last


def class_phrases(plurals: bool = True) -> dict[str, str]:
    """Every name (singular and, with ``plurals``, plural; and the class names themselves)
    -> its class."""
    phrases: dict[str, str] = {}
    for name in CLASS_NAMES[1:]:
        phrases[name] = name
    for name, words in CLASS_WORDS.items():
        for word in words:
            phrases.setdefault(word, name)
            if " " in word:  # "lamp post" also as "lamp-post"
                phrases.setdefault(word.replace(" ", "-"), name)
    if plurals:
        for word, name in list(phrases.items()):
            phrases.setdefault(plural(word), name)
    return phrases

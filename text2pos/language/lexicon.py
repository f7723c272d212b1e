"""The words people use for the 21 object classes and for colours.

Class names map to KITTI360Pose's class names (``labels.CLASS_NAMES``); colour words map to
the 8 colour names of the hints (``labels.COLOR_NAMES``), its own names directly and every
other colour word through its RGB value and the nearest colour centre.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib import colors as mcolors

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
        # the pole a signal stands on is the signal's ("a traffic signal pole")
        "traffic signal pole",
        "traffic signal post",
        "traffic light pole",
        "signal pole",
        "signal post",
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
        "sign post",
        "sign pole",
    ),
    "garage": ("garage", "carport", "shed", "car port", "garage block"),
    "stop": ("bus stop", "tram stop", "bus shelter", "shelter", "stop"),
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
        "paved area",
        "paving",
    ),
    "road": (
        "road",
        "street",
        "lane",
        "carriageway",
        "roadside",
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
        "grassy strip",
        "grassed strip",
        "grassed area",
        "grassy bit",
        "ground",
        "bare ground",
        "earth",
        "gravel",
        "mud",
        "park",
    ),
}

# Names that are only names in the plural: "at the lights" is at a traffic light, while
# "light" alone is a shade ("light grey").
PLURAL_ONLY: dict[str, str] = {"lights": "traffic light"}

# Words that never name a colour although they sit where one would ("a tall building").
ADJECTIVES: frozenset[str] = frozenset(
    "tall big large small little old new high low short long wide narrow huge tiny modern "
    "wooden metal metallic concrete brick stone round square single lone parked empty busy "
    "main nearby closest nearest other second first".split()
)

# Colour words and their nominal RGB (0-255): the dataset's 8 names stand for their
# centres; every other word is a one-word colour name of matplotlib's CSS and XKCD tables
# (the tables the writers' annotation maps colour words with, benchmarks/writers.py), less
# the words that name a class or are read as a modifier, and less a few that a street
# description uses for other things ("sky", "forest", "leaf", "a steel pole").
_OWN = {name: tuple(rgb) for name, rgb in zip(COLOR_NAMES, COLOR_CENTERS_RGB.tolist())}
_NOT_COLOURS = frozenset(
    "dark pale light bright deep sea sky ice forest pine leaf dust dusk midnight twilight "
    "marine royal ocean desert swamp petrol tea pea iris rosa azul bland "
    # materials, said of what a thing is made of: "a steel pole", "a cement wall"
    "steel cement slate copper bronze gunmetal clay leather sandstone".split()
)


def _named_rgb() -> dict[str, tuple[float, float, float]]:
    names = {k.lower(): v for k, v in mcolors.CSS4_COLORS.items()}
    names.update({k[len("xkcd:") :]: v for k, v in mcolors.XKCD_COLORS.items()})
    class_words = {w for words in CLASS_WORDS.values() for p in words for w in p.split()}
    out = {}
    for name, value in names.items():
        name = name.replace("grey", "gray")
        if name.isalpha() and name not in class_words | ADJECTIVES | _NOT_COLOURS:
            out[name] = tuple(float(c) * 255.0 for c in mcolors.to_rgb(value))
    return out


COLOR_RGB: dict[str, tuple[float, float, float]] = {**_named_rgb(), **_OWN, "gray": _OWN["gray"]}
# Everyday forms of the basic colour words: "greenish", "greeny", "reddish", "reddy",
# "whitish", "creamy", "greyer" -> their base word.
BASIC_COLORS: tuple[str, ...] = tuple(
    "gray green beige black white red brown yellow orange pink purple blue cream tan "
    "peach sand olive silver gold rust".split()
)


def _color_forms() -> dict[str, str]:
    forms = {w: w for w in COLOR_RGB}
    for word in BASIC_COLORS:
        stem = word[:-1] if word.endswith("e") else word  # white -> whitish, whity
        double = word + word[-1] if re.search(r"[^aeiou][aeiou][bdgmnprt]$", word) else word
        for form in (word + "ish", stem + "ish", double + "ish", stem + "y", double + "y"):
            if form not in BASIC_COLORS:
                forms[form] = word
        forms.setdefault(word + "ey", word)  # whitey
        forms.setdefault(word + "er", word)  # greyer
    forms.update({"grey" + f[4:]: b for f, b in list(forms.items()) if f[:4] == "gray"})
    forms["off-white"] = forms["offwhite"] = "white"
    return forms


COLOR_FORMS: dict[str, str] = _color_forms()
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
    "darker": "dark",
    "darkish": "dark",
    "lighter": "light",
    "lightish": "light",
    "medium": "",
    "mid": "",
    "dull": "",
    "muted": "",
    "jet": "dark",
    "pitch": "dark",
    "charcoal": "dark",
}
MODIFIER_WORDS: tuple[str, ...] = tuple(sorted(_MODIFIERS, key=len, reverse=True))
# Words around a colour that do not change it: "quite dark", "sort of grey", "grey-coloured".
_HEDGES = frozenset("quite rather very sort kind of a bit slightly somewhat ish colored".split())


def normalize_color_word(word: str) -> str:
    """A colour word's base word: ``greyish`` -> ``gray``, ``creamy`` -> ``cream``; a word
    that is no colour form is returned lower-cased, grey spelled gray."""
    word = word.lower().replace("colour", "color")
    word = re.sub(r"[\s-]+colored$", "", word)  # "grey-coloured" -> "grey"
    return COLOR_FORMS.get(word, word.replace("grey", "gray"))


def split_color_phrase(text: str) -> tuple[str | None, list[str]] | None:
    """A colour phrase as said ("light grey", "reddish-brown", "sort of creamy", "pale")
    as (modifier, base colour words); None when it names no colour."""
    text = re.sub(r"colou?r(ed)?\b", " ", text.lower())
    text = re.sub(r"\boff[\s-]white", "offwhite", text)
    words = [w for w in re.split(r"[\s-]+", text) if w and w not in _HEDGES]
    modifier = None
    if words and words[0] in _MODIFIERS:
        modifier, words = words[0], words[1:]
    bases = [COLOR_FORMS.get(w) for w in words]
    if any(b is None for b in bases) or len(bases) > 2 or (not bases and modifier is None):
        return None
    return modifier, [str(b) for b in bases]


def color_key(modifier: str | None, words: list[str]) -> str:
    """The phrase as one key, for the description model's table of colour words."""
    return " ".join([*([modifier.lower()] if modifier else []), *words])


def own_color(modifier: str | None, words: list[str]) -> str | None:
    """The dataset's own name for a phrase of its own names ("gray", "dark grey",
    "grey-green", "bright-gray"); None for any other phrase."""
    words = [normalize_color_word(w) for w in words]
    shade = _MODIFIERS.get(modifier.lower()) if modifier else None
    if len(words) == 2 and set(words) == {"gray", "green"} and not shade:
        return "gray-green"
    if len(words) == 1 and words[0] in COLOR_NAMES:  # "jet black" is black
        return _SHADES.get((shade, words[0]), words[0])
    return None


def nominal_rgb(modifier: str | None, words: list[str]) -> np.ndarray:
    """The RGB a phrase names by the tables: the mean of its words' RGB (gray for a
    modifier alone), lightened or darkened by its modifier."""
    words = [normalize_color_word(w) for w in words] or ["gray"]
    rgb = np.mean([COLOR_RGB[w] for w in words], axis=0)
    shade = _MODIFIERS.get(modifier.lower()) if modifier else None
    if shade == "light":
        rgb = rgb + 0.6 * (255 - rgb)
    elif shade == "dark":
        rgb = rgb * 0.55
    return rgb


def nearest_color(rgb) -> str:
    d = ((COLOR_CENTERS_RGB - np.asarray(rgb, np.float64)) ** 2).sum(-1)
    return COLOR_NAMES[int(d.argmin())]


def color_of(modifier: str | None, words: list[str]) -> str:
    """One of the 8 colour names for a colour phrase by the tables alone: its own name, or
    the centre nearest its nominal RGB (the reader uses ``people.color_name``, which maps
    other words the way people use them on the scanner's colours)."""
    return own_color(modifier, words) or nearest_color(nominal_rgb(modifier, words))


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
        phrases.update(PLURAL_ONLY)
    return phrases

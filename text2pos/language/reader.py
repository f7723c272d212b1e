"""Reading a description in a person's own words into hints.

A hint is one mention of an object: its class, its colour (or none), where the position is
relative to it (``north``/``south``/``east``/``west``/``on-top``, or none), a distance when
one is given, and the span of text it came from. The reader is rules over a lexicon
(``lexicon.py``), in four steps per sentence:

1. object mentions: the longest everyday class names (plurals, hyphens and spellings
   included), each with the colour phrase just before it ("light grey", "greenish");
2. relation cues, most specific first: compass directions about the speaker ("to my east",
   "north of me": the object lies there, so the position is the opposite way), compass
   directions about an object ("west of a pole": the position lies there), directions
   about the speaker's body ("on my left", "behind me": compass directions given a
   heading, from "facing north" in the text or the caller), places ("on", "at", "standing
   on": on top), and words with no direction ("next to", "near", "between");
3. distances ("about 10 m", "five metres");
4. each mention takes the cue of its clause (clauses part at commas and "and"); a clause
   without one takes the next clause's ("a bin and two poles to my north"), else the
   previous one's ("between a lamp and a bin").

The template of KITTI360Pose ("The pose is west of a gray pole.") is one case of step 2.
A mention that a negation governs ("no trees", "I'm not in the road", "there isn't a
bin") is left out, with a warning: the speaker says it is not there.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

from text2pos.errors import InputError
from text2pos.language import people
from text2pos.language.lexicon import (
    ADJECTIVES,
    BASIC_COLORS,
    COLOR_FORMS,
    MODIFIER_WORDS,
    class_phrases,
    split_color_phrase,
)

MAX_CHARACTERS = 2000
MAX_SENTENCES = 32
MAX_HINTS = 32
COMPASS = ("north", "east", "south", "west")
OPPOSITE = {"north": "south", "south": "north", "east": "west", "west": "east"}
EXAMPLE = "There is a grey lamp post to my left and I'm standing on the pavement, facing north."

_PHRASES = class_phrases()
_SINGULAR = frozenset(class_phrases(plurals=False))
_CLASS = "|".join(re.escape(p) for p in sorted(_PHRASES, key=len, reverse=True))
_COLOR_WORD = (
    r"(?:"
    + "|".join(re.escape(w) for w in sorted({*COLOR_FORMS, "off white"}, key=len, reverse=True))
    + r")(?:[\s-]?ish)?(?:[\s-]+colou?red)?"
)
_MODIFIER = "|".join(re.escape(m) for m in MODIFIER_WORDS)
# one colour or two ("grey-green", "grey green", "grey and white")
_COLORS = rf"(?P<color1>{_COLOR_WORD})(?:(?:\s*-\s*|\s+|\s+and\s+)(?P<color2>{_COLOR_WORD}))?"
_ADJECTIVE = "|".join(sorted(ADJECTIVES, key=len, reverse=True))
# Words that end a noun phrase: between a colour and its class name there is none of them.
_NOT_MODIFIER = (
    r"(?:a|an|the|and|or|but|of|to|is|are|was|were|be|on|at|in|by|near|next|beside|behind"
    r"|between|from|with|my|me|our|us|i|it|its|there|here|this|that|north|south|east|west"
    r"|left|right|front|back|ahead|of|which|where|while|than|then|just|some|two|three|few)"
)
# "a row of", "a patch of": a mention's class is the name after them.
_QUANTITY = (
    r"(?:row|line|set|group|pair|clump|cluster|bunch|stand|patch|strip|stretch|bit|piece|area"
    r"|expanse|lots?)\s+of"
)
_NOUN_PHRASE_START = re.compile(
    rf"(?:(?:the|a|an|some|this|that)\s*)?(?:(?:{_QUANTITY}|(?!{_NOT_MODIFIER}\b)[a-z][a-z'-]*)\s*){{0,2}}"
)
# [modifier] colour [(-| |and) colour], then up to two words of a compound ("grey
# apartment building", "green wire fence") or up to two adjectives, then the class name;
# lazily, so that a name that starts with such a word ("light pole", "small pole") wins.
_MENTION = re.compile(
    rf"(?:\b(?P<modifier>{_MODIFIER})(?:[\s-]+colou?r(?:ed)?)?[\s-]+)??"
    rf"(?:\b{_COLORS}\s+"
    rf"(?:(?:(?!{_NOT_MODIFIER}\b)[a-z][a-z'-]*|{_QUANTITY})\s+){{0,2}}?)??"
    rf"(?:\b(?:{_ADJECTIVE})\s+){{0,2}}?"
    rf"\b(?P<name>{_CLASS})\b",
    re.IGNORECASE,
)
_COLOR_PHRASE = rf"(?:(?P<modifier>{_MODIFIER})[\s-]+)?{_COLORS}"
# "another one", "a grey one", "the nearest one", "one more", "a third", "another": one
# more object of the class named last. Not "one tree" or "one metre" (a number), "one of"
# or "no one".
_UNITS_AFTER = (
    r"(?:m|metres?|meters?|foot|feet|steps?|yards?|or\s+(?:two|three|so)|and\s+a\s+half|of|more\s+(?:[a-z'-]+\s+){0,2}(?:"
    + _CLASS
    + r"))\b"
)
_ANAPHOR = re.compile(
    rf"(?<!\bno\s)\b(?:(?:a|an|the|another|other|this|that)\s+)?"
    rf"(?:(?P<modifier>{_MODIFIER})[\s-]+)?(?:{_COLORS}\s+)?"
    rf"(?:(?:{_ADJECTIVE}|nearest|closest|next|second|third|fourth|last|other|far|further)\s+){{0,2}}"
    rf"(?:one(?:'s)?\b(?!\s*(?:{_UNITS_AFTER}))(?!\s+(?:[a-z'-]+\s+){{0,2}}(?:{_CLASS})\b)"
    rf"(?:\s+more\b)?|(?:another|a\s+(?:second|third|fourth))\b(?!\s+(?:[a-z'-]+\s+){{0,2}}(?:{_CLASS}|one)\b))",
    re.IGNORECASE,
)
# A colour said apart from its object: "a bus stop, a dark grey one", "bollards, both
# green", "the sidewalk on the south side is dark grey".
# (kind, pattern); kinds: "one" (of the singular object before it), "all" (of the object
# before it), "predicate" (of its clause's one object).
_COLOR_APART = [
    (kind, re.compile(pattern, re.IGNORECASE))
    for kind, pattern in [
        ("one", rf"^\s*(?:a|an|the)\s+{_COLOR_PHRASE}\s+one\b"),
        ("all", rf"^\s*(?:both|all)\s+{_COLOR_PHRASE}\s*$"),
        ("predicate", rf"\b(?:is|are)\s+(?:all\s+|both\s+)?{_COLOR_PHRASE}\s*[.!]?\s*$"),
    ]
]
# A colour said right after its object: "a garage, light grey,", "a building that's kind
# of pale green", "the building with peach colour", "a wall of light colour".
_COLOR_AFTER = re.compile(
    r"\s*(?:,\s*|(?:that\s*'?\s*s|that\s+is|which\s+is|with|of|in)\s+(?:a\s+|an\s+)?)"
    r"(?:(?:sort|kind)\s+of\s+|a\s+bit\s+|quite\s+|very\s+|more\s+)?"
    rf"(?:{_COLOR_PHRASE}|(?P<shade>{_MODIFIER}))(?:[\s-]+(?:colou?r(?:ed)?|facade|one))?"
    r"(?=\s*(?:[,.;:!?)]|$|(?:and|is|maybe|about|just|to|on|in|at|off|right|only|with)\b))",
    re.IGNORECASE,
)
_DIR_WORD = r"(?:north|south|east|west)(?:ern)?(?:[\s-]?(?:north|south|east|west)(?:ern)?)?"
_DIR = rf"({_DIR_WORD})"
_SELF = (
    r"(?:me|us|the\s+pose|(?:my|our|the)\s+(?:position|location|spot|place)|here"
    r"|where\s+(?:i|we)(?:\s*'\s*m|\s*'\s*re|\s+am|\s+are)?(?:\s+(?:standing|stand|stood|am))?)"
)
_UNIT_WORD = r"(?:m|meters?|metres?|yards?|yd|ft|feet|foot|steps?)"
# (kind, pattern); kinds: ego (the object lies in that compass direction from the speaker),
# compass (the position lies in that direction from the object), body (a direction of the
# speaker's body), on-top (a place before its object), under-me (a place after it: "grass
# under my feet"), inherit (where the object before it is: "behind it"), none.
_CUES: list[tuple[str, re.Pattern]] = [
    (kind, re.compile(pattern, re.IGNORECASE))
    for kind, pattern in [
        (
            "ego",
            rf"\b(?:to\s+|on\s+|at\s+)?(?:the\s+)?{_DIR}(?:\s+side)?\s+(?:of|from)\s+{_SELF}\b",
        ),
        # "I'm on the grass beside the building, on its west side": west of it
        ("compass", rf"\b(?:on|to)\s+(?:its|their)\s+{_DIR}(?:\s+side)?\b(?!\s+of\b)"),
        ("ego", rf"\b(?:to|on|at|towards?|along)\s+(?:my|our)\s+{_DIR}(?:\s+side)?\b"),
        ("ego", rf"\b(?:my|our)\s+{_DIR}\b"),
        ("body", r"\b(?:to|on|at)\s+(?:my|our)\s+(left|right)(?:[\s-]+hand)?(?:\s+side)?\b"),
        ("body", rf"\b(left|right)\s+of\s+{_SELF}\b"),
        (
            "under-me",
            r"\b(?:under|beneath|below)\s+(?:my|our)\s+feet\b|\bunderfoot\b"
            r"|\b(?:under|beneath|below)\s+(?:me|us)\b"
            r"|\b(?:over|above)\s+(?:me|us|my\s+head|our\s+heads)\b|\boverhead\b",
        ),
        ("body", rf"\b(?:in\s+)?(front)\s+of\s+{_SELF}\b"),
        ("body", r"\b(?:on|to)\s+the\s+(left|right)(?:[\s-]+hand)?(?:\s+side)?\b(?!\s+of\b)"),
        ("body", r"\bin\s+(front)\b(?!\s+of\b)"),
        ("body", rf"\b(behind)\s+{_SELF}\b"),
        ("body", r"\b(ahead)\b"),
        ("body", r"\b(?:at|to)\s+(?:my|our)\s+(back)\b"),
        ("body", r"\b(?:my|our)\s+(back)s?\s+(?:is|are)\s+(?:to|against|towards?)\b"),
        ("on-top", r"\bon[\s-]top\s+of\b"),
        # "where the footpath meets a car park": on both
        ("on-top", r"\bwhere\b(?=[^.,;]*\b(?:meets?|joins?)\b)|\b(?:meets?|joins?)\b"),
        ("on-top", r"\b(?:(?:in|at)\s+the\s+)?(?:middle|centre|center)\s+of\b"),
        (
            "on-top",
            rf"\b(?:at|on|in)\s+(?:the\s+|its\s+)?(?:very\s+)?(?:{_DIR_WORD}\s+)?"
            r"(?:edge|entrance|end|corner|kerb|curb|door)\s+(?:of|to)\b"
            r"|\b(?:at|on)\s+the\s+(?:side|front)\s+of\b|^\s*(?:edge|corner)\s+of\b|\bcrossing\b",
        ),
        ("on-top", r"\b(?:walking|driving|cycling|going|running)\s+(?:along|down|up)\b"),
        ("compass", rf"\b(?:on\s+the\s+)?{_DIR}(?:\s+side)?\s+(?:of|from)\b"),
        ("compass", rf"\bto\s+the\s+{_DIR}\s+of\b"),
        # Seen from the speaker: "to the east there is a bin", "towards the north", "a lamp
        # 10 m north", "on the north side there is a pavement".
        ("ego", rf"\b(?:to|towards?)\s+the\s+{_DIR}\b(?!\s+(?:of|from)\b)"),
        ("ego", rf"\b{_UNIT_WORD}\s+(?:away\s+)?{_DIR}\b(?!\s+(?:of|from)\b)"),
        ("ego", rf"\b(?:on\s+)?(?:the\s+)?{_DIR}\s+side\b(?!\s+of\b)"),
        ("ego", rf"\b(?:on|at|in)\s+(?:the\s+)?{_DIR}\b(?!\s+(?:of|from|side)\b)"),
        ("ego", rf"\b(?:further|farther)\s+(?:to\s+the\s+)?{_DIR}\b(?!\s+(?:of|from)\b)"),
        # A bare direction is seen from the speaker too: "just east is the road", "a
        # building north-west".
        ("ego", rf"\b{_DIR}(?:wards?)?\b(?!\s+(?:of|from|side)\b)"),
        # Where the object before it is: "the pavement, and behind it a building".
        (
            "inherit",
            r"\b(?:behind|beyond|past|after|before|across|in\s+front\s+of|next\s+to|beside|near|by)"
            # "this", "that", "those" as pronouns, not as in "beside this building"
            r"\s+(?:it|them|(?:that|those|this)(?=\s*(?:[,.;:!?)]|$|and\b|there\b|is\b|are\b)))\b"
            r"|\b(?:on|along|at|in|over|above)\s+(?:it|them)\b"
            r"|\b(?:behind|beyond|past)(?=\s*(?:[,;:]|\band\b|$))"
            r"|\bon\s+(?:its|their|the)\s+(?:far|other)\s+side\b(?!\s+of\b)"
            r"|\bfurther\s+(?:on|off|down|away|along|out)\b|\bthen\b",
        ),
        (
            "none",
            r"\b(?:next\s+to|near(?:by)?|beside|besides|by|close\s+(?:to|by)"
            r"|around(?!\s+(?:\d|a\s+few\b|one\b|two\b|three\b|four\b|five\b|ten\b))|between"
            r"|among|alongside|along|opposite|across\s+from|in\s+front\s+of|behind"
            r"|(?:to\s+the\s+)?(?:left|right)\s+of|facing|past|beyond|under|beneath|underneath|below"
            r"|above)\b",
        ),
        ("on-top", r"\b(?:on|at|in|inside|onto|upon|within)\b"),
    ]
]
_HEADING = re.compile(
    r"\b(?:i\s*'?\s*a?m\s+|we\s*'?\s*(?:re|are)\s+)?(?:facing|heading|looking|walking|going|"
    r"driving|moving)\s+(?:towards?\s+)?(?:the\s+)?(north|south|east|west)(?:wards?)?\b",
    re.IGNORECASE,
)
# "My back is to the building on the east": facing west.
_BACK_TO = re.compile(
    r"\b(?:my|our)\s+backs?\s+(?:is\s+|are\s+)?(?:turned\s+)?(?:to|towards?|against)\b"
    r"(?:(?!\band\b)[^.;])*?\b(north|south|east|west)\b",
    re.IGNORECASE,
)
# "Behind me, to the south, ...": facing north.
_BEHIND_ME = re.compile(
    r"\bbehind\s+(?:me|us),?\s+(?:to|on|towards?)\s+the\s+(north|south|east|west)\b(?![\s-]*(?:east|west))",
    re.IGNORECASE,
)
# A heading and a verb of seeing in one sentence: what is seen lies ahead.
_LOOKING = re.compile(
    r"\b(?:facing|looking|turned|turning)\s+(?:towards?\s+)?(?:the\s+)?(north|south|east|west)",
    re.IGNORECASE,
)
_PERCEPTION = re.compile(r"\b(?:see|sees|saw|seeing|notice|spot|spy|view|observe)\b", re.I)
_NUMBER_WORDS = {
    "a": 1,
    "one": 1,
    "two": 2,
    "three": 3,
    "four": 4,
    "five": 5,
    "six": 6,
    "seven": 7,
    "eight": 8,
    "nine": 9,
    "ten": 10,
    "eleven": 11,
    "twelve": 12,
    "fifteen": 15,
    "twenty": 20,
    "thirty": 30,
    "a couple of": 2,
    "a few": 3,
}
_NUMBER_WORD = "|".join(sorted(_NUMBER_WORDS, key=len, reverse=True))
_DISTANCE = re.compile(
    rf"\b(?:(?P<value>\d+(?:\.\d+)?)\s*|(?P<word>{_NUMBER_WORD})\s+)(?P<unit>{_UNIT_WORD})\b",
    re.IGNORECASE,
)
_UNIT_M = {
    **dict.fromkeys(("m", "meter", "meters", "metre", "metres"), 1.0),
    **dict.fromkeys(("yard", "yards", "yd"), 0.9144),
    **dict.fromkeys(("ft", "feet", "foot"), 0.3048),
    **dict.fromkeys(("step", "steps"), 0.75),
}
_CLAUSE = re.compile(r",|;|:|\band\b|\bbut\b|\bwhile\b|\bwhereas\b|\bwith\b", re.IGNORECASE)
# A full stop ends a sentence, but not in "6.5 m" or after "approx." / "e.g.".
_ABBREVIATIONS = ("approx", "appr", "ca", "circa", "e.g", "i.e", "eg", "ie", "nr", "vs", "etc")
_SENTENCE = re.compile(
    r"(?:[^.!?;\n]|(?<=\d)\.(?=\d)|(?<=\b[a-z])\.(?=[a-z]\.)|"
    + "|".join(rf"(?<=\b{re.escape(a)})\." for a in _ABBREVIATIONS)
    + ")+",
    re.IGNORECASE,
)
# Words that carry no object, relation or distance: not reported as skipped.
_FUNCTION_WORDS = frozenset(
    "a an the another other is am are was be being there here it its this that these those "
    "i i'm im me my "
    "we us our you your of to and or but with some any few several many lots lot one two three "
    "four five six seven eight nine ten just right directly immediately exactly about around "
    "roughly approximately maybe perhaps probably also too very quite really so then see can "
    "stand standing stood sit sitting wait waiting walk walking stop stopped located situated "
    "lies lie lying stands found find side there's it's i've got have has which who where "
    "what pose position currently now am".split()
)
_WORD = re.compile(r"[A-Za-z][A-Za-z'-]*")
_UNDER = frozenset(("under", "beneath", "underneath"))
_LOCATIVE_START = re.compile(r"\s*(?:just|right|directly|immediately|over)?\s*", re.I)
_NAMING_ONLY = re.compile(r"[\s,.!]*(?:(?:a|an|the|some|just)\s+)?[\s,.!]*", re.IGNORECASE)
_NOTE_AFTER = re.compile(
    r"\s*(?:(?:edge|side|corner|end|kerb|curb)\s+)?(?:,|by\b|next\s+to\b|under\b|beneath\b|beside\b)",
    re.IGNORECASE,
)
_SUBJECT = re.compile(r"\b(?:i|i'm|im|we|we're|my\s+feet)\b", re.IGNORECASE)
_SPEAKER = re.compile(r"\b(?:i|i'm|im|me|my|we|we're|us|our)\b", re.IGNORECASE)


# Shorthand of hurried typing, word for word (whole words, any case).
_SHORTHAND = {
    "bldg": "building",
    "bldgs": "buildings",
    "bldng": "building",
    "blding": "building",
    "rd": "road",
    "apt": "apartment",
    "apts": "apartments",
    "carpark": "car park",
    "carparks": "car parks",
    "sth": "south",
    "lite": "light",
    "lites": "lights",
    "nth": "north",
}
_COMPASS_SHORT = {
    "n": "north",
    "s": "south",
    "e": "east",
    "w": "west",
    "ne": "north-east",
    "nw": "north-west",
    "se": "south-east",
    "sw": "south-west",
}
# A compass letter in lower case is a word elsewhere ("n" for "and", "w" for "with"): it is
# read as a direction only after one of these words or a distance, or before "of me",
# "side" or the end of a clause.
_LETTER_BEFORE = re.compile(
    r"(?:\b(?:just|jus|rite|right|the|to|due|towards?|far|further|bit|more|of|is|on|at)"
    r"|\d\s*(?:m|metres?|meters?))\s+$|\d\s*m$",
    re.IGNORECASE,
)
_LETTER_AFTER = re.compile(r"^\s*(?:of\b|side\b|[.,;:!?)]|$)", re.IGNORECASE)
_TOKEN = re.compile(r"[A-Za-z]+")


# The single words the reader knows (class, colour and direction words, and the words of
# place that matter most), which misspellings are matched against.
_KNOWN = frozenset(
    w
    for w in {
        *(w for phrase in _PHRASES for w in phrase.split()),
        *BASIC_COLORS,
        *COMPASS,
        *"under beneath behind beside between next across opposite".split(),
    }
    if w.isalpha() and len(w) >= 4
)
_ENGLISH = frozenset(
    line.strip()
    for line in (Path(__file__).parent / "english_words.txt").read_text().splitlines()[1:]
)


def _one_edit(a: str, b: str) -> bool:
    """``a`` is ``b`` with one letter left out or added, or two neighbours swapped (the
    typing slips; a different letter is a different word: "hence" is not "fence")."""
    if len(a) == len(b) - 1:
        return any(b[:i] + b[i + 1 :] == a for i in range(len(b)))
    if len(a) == len(b) + 1:
        return any(a[:i] + a[i + 1 :] == b for i in range(len(a)))
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return (
            len(diff) == 2
            and diff[1] == diff[0] + 1
            and a[diff[0]] == b[diff[1]]
            and a[diff[1]] == b[diff[0]]
        )
    return False


def _is_english(word: str) -> bool:
    """A word of English, or one inflected from one ("storeys", "poles", "parked")."""
    if word in _ENGLISH:
        return True
    for ending in ("s", "es", "ed", "d", "ing", "ly", "er", "y"):
        if word.endswith(ending) and word[: -len(ending)] in _ENGLISH:
            return True
    return False


@lru_cache(maxsize=4096)
def _misspelt(word: str) -> str | None:
    """The word the reader knows that an unknown word misspells ("pavemnt", "trafic",
    "pvmnt", "pavmnt"), or None: one slip (``_one_edit``), or the known word without some
    of its vowels. A word of English is never a misspelling."""
    lower = word.lower()
    if len(lower) < 4 or lower in _KNOWN or lower in _PHRASES or _is_english(lower):
        return None
    near = {k for k in _KNOWN if len(lower) >= 5 and _one_edit(lower, k)}
    if not near:
        near = {k for k in _KNOWN if len(k) > len(lower) and _vowels_left_out(lower, k)}
    return next(iter(near)) if len(near) == 1 else None


def _vowels_left_out(short: str, word: str) -> bool:
    """Whether ``short`` is ``word`` with some of its vowels after the first letter left
    out ("pvmnt", "pavmnt", "undr")."""
    if not short or short[0] != word[0]:
        return False
    i = 1
    for letter in word[1:]:
        if i < len(short) and short[i] == letter:
            i += 1
        elif letter not in "aeiou":
            return False
    return i == len(short)


def _normalize(text: str) -> tuple[str, list[int]]:
    """The text with shorthand, compass letters and misspelt words spelled out, and for
    each of its characters (and its end) the offset in ``text``, so that spans map back."""
    out, back, last = [], [], 0
    for m in _TOKEN.finditer(text):
        word = m.group(0)
        lower = word.lower()
        new = _SHORTHAND.get(lower)
        if new is None and lower in _COMPASS_SHORT:
            upper = word.isupper() and (len(word) == 2 or word in "NSEW")
            letter_ok = _LETTER_BEFORE.search(text[: m.start()]) or _LETTER_AFTER.match(
                text[m.end() :]
            )
            if text[m.end() : m.end() + 1] != "-" and (upper or len(word) == 2 or letter_ok):
                new = _COMPASS_SHORT[lower]
        if new is None:
            new = _misspelt(word)
        if new is None:
            continue
        out.append(text[last : m.start()])
        back.extend(range(last, m.start()))
        out.append(new)
        back.extend([m.start()] * len(new))
        last = m.end()
    out.append(text[last:])
    back.extend(range(last, len(text) + 1))
    return "".join(out), back


@dataclass(frozen=True)
class Hint:
    """One object mention as read.

    ``start``/``end``: character span in the description; ``class_name``: one of
    ``labels.CLASS_NAMES``; ``color``: one of ``labels.COLOR_NAMES`` or None;
    ``relation``: where the position is relative to the object (``north``, ``east``,
    ``south``, ``west``, ``on-top``) or None (no direction given, or one that needs a
    heading); ``distance_m``: the distance given, or None; ``warning``: what the reader
    could not use, or None."""

    start: int
    end: int
    text: str
    class_name: str
    color: str | None
    relation: str | None
    distance_m: float | None = None
    warning: str | None = None

    def canonical(self) -> str:
        """The hint in the template's words, for the models: ``The pose is west of a gray
        pole.`` (``near`` where no direction is known, no colour where none was given)."""
        thing = f"{self.color} {self.class_name}" if self.color else self.class_name
        if self.relation is None:
            return f"The pose is near a {thing}."
        return f"The pose is {self.relation} of a {thing}."

    def to_dict(self) -> dict:
        return {
            "span": [self.start, self.end],
            "text": self.text,
            "class": self.class_name,
            "color": self.color,
            "relation": self.relation,
            "distance_m": self.distance_m,
            "warning": self.warning,
        }


@dataclass(frozen=True)
class Reading:
    """A description as read: its hints, the heading used (or None), the spans of the
    words that were skipped, and warnings about the whole description."""

    text: str
    hints: list[Hint]
    heading: str | None = None
    skipped: list[tuple[int, int]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def canonical(self) -> list[str]:
        return [h.canonical() for h in self.hints]

    def skipped_words(self) -> list[str]:
        return [self.text[a:b] for a, b in self.skipped]

    def to_dict(self) -> dict:
        return {
            "hints": [h.to_dict() for h in self.hints],
            "heading": self.heading,
            "skipped": [{"span": [a, b], "text": self.text[a:b]} for a, b in self.skipped],
            "warnings": list(self.warnings),
        }


def _rotate(heading: str, body: str) -> str:
    """The compass bearing of a body direction for a speaker facing ``heading``."""
    turn = {"front": 0, "ahead": 0, "right": 1, "back": 2, "behind": 2, "left": 3}[body]
    return COMPASS[(COMPASS.index(heading) + turn) % 4]


@dataclass
class _Cue:
    start: int
    end: int
    kind: str
    word: str | None  # the direction word (compass or body), if any


@dataclass
class _Mention:
    start: int
    end: int
    name: str  # the class name as written (of its antecedent, for "another one")
    colors: list[str]
    modifier: str | None
    apposition: bool = False  # "a grey one" after "two bins,": describes, names nothing


def _mentions(sentence: str, antecedent: str | None = None) -> list[_Mention]:
    """The object mentions of a sentence; a name right before another ("office tower",
    "no-parking sign") is a compound whose last name is the head. "another one", "a grey
    one" name one more of the object named last (``antecedent``: the class named last
    before the sentence), unless they only describe it ("two bins, a grey one and...")."""
    out: list[_Mention] = []
    for m in _MENTION.finditer(sentence):
        colors = [g for g in (m.group("color1"), m.group("color2")) if g]
        modifier = m.group("modifier").lower() if m.group("modifier") else None
        mention = _Mention(m.start(), m.end(), m.group("name"), colors, modifier)
        if out and not colors and re.fullmatch(r"[\s-]?", sentence[out[-1].end : m.start()]):
            head = out.pop()
            mention = _Mention(head.start, m.end(), m.group("name"), head.colors, head.modifier)
        out.append(mention)
    # "the tan facade of a building", "the front of the house": one object, named last
    for k in range(len(out) - 2, -1, -1):
        part, whole = out[k], out[k + 1]
        if _PHRASES[part.name.lower()] == _PHRASES[whole.name.lower()] and _PART_OF.fullmatch(
            sentence[part.end : whole.start]
        ):
            out[k : k + 2] = [
                _Mention(
                    part.start,
                    whole.end,
                    whole.name,
                    whole.colors or part.colors,
                    whole.modifier if whole.colors or whole.modifier else part.modifier,
                )
            ]
    anaphors = []
    for m in _ANAPHOR.finditer(sentence):
        if any(m.start() < o.end and o.start < m.end() for o in out):
            continue
        named = [o for o in out + anaphors if o.end <= m.start()]
        name = named[-1].name if named else antecedent
        if name is None:
            continue
        between = sentence[named[-1].end : m.start()] if named else "x"
        describes = m.group("color1") is not None  # "a grey one"; "one north" counts
        # After one object, "a bus stop, a dark grey one." describes it; "a white building
        # and a pink one" or "the grey building, a brown one's just north of me" name one
        # more. After several, each "one" is one of them ("two buildings, a grey one on my
        # west and a brown one on my east").
        several = bool(named) and named[-1].name.lower() not in _SINGULAR
        ends = re.match(r"\s*(?:[,.;:!?)]|and\b|$)", sentence[m.end() :], re.IGNORECASE)
        if describes and (
            (not several and ends and re.fullmatch(r"[\s,]*", between))
            or (anaphors and named[-1] is anaphors[-1] and anaphors[-1].apposition)
        ):
            # an apposition describes the object before it: not one more
            anaphors.append(_Mention(m.start(), m.end(), name, [], None, apposition=True))
            continue
        colors = [g for g in (m.group("color1"), m.group("color2")) if g]
        modifier = m.group("modifier").lower() if m.group("modifier") else None
        anaphors.append(_Mention(m.start(), m.end(), name, colors, modifier))
    out += [a for a in anaphors if not a.apposition]
    return sorted(out, key=lambda o: o.start)


def _cues(sentence: str, taken: list[tuple[int, int]]) -> list[_Cue]:
    """Relation cues of a sentence, the more specific first claiming their characters."""
    claimed = list(taken)
    found = []
    for kind, pattern in _CUES:
        for m in pattern.finditer(sentence):
            if any(m.start() < b and a < m.end() for a, b in claimed):
                continue
            word = next((g for g in m.groups() if g), None) if m.groups() else None
            found.append(_Cue(m.start(), m.end(), kind, word.lower() if word else None))
            claimed.append((m.start(), m.end()))
    return found


def _direction_word(word: str) -> tuple[str, str | None]:
    """The first compass point of a direction word and a note when there was more to it:
    "north-east" -> ("north", "'north-east' read as north")."""
    first = re.match(r"north|south|east|west", word).group(0)
    rest = re.sub(r"ern", "", word[len(first) :]).strip(" -")
    return first, (f"'{word}' read as {first}" if rest else None)


def _relation(cue: _Cue | None, heading: str | None) -> tuple[str | None, str | None]:
    """The relation a cue gives a mention, and a warning when it gives less than it said."""
    if cue is None:
        return None, "no direction given"
    if cue.kind in ("on-top", "under-me"):
        return "on-top", None
    if cue.kind == "none":
        return None, None
    if cue.kind == "body":
        if heading is None:
            return None, f"'{cue.word}' ignored: no heading (say 'facing north' or pass one)"
        return OPPOSITE[_rotate(heading, cue.word)], None
    direction, note = _direction_word(cue.word)
    return (OPPOSITE[direction] if cue.kind == "ego" else direction), note


def _clauses(sentence: str) -> list[tuple[int, int]]:
    bounds, start = [], 0
    for m in _CLAUSE.finditer(sentence):
        bounds.append((start, m.start()))
        start = m.end()
    bounds.append((start, len(sentence)))
    return bounds


@dataclass
class _Parse:
    """A sentence cut up: its mentions, relation cues (by clause), distances and clauses."""

    sentence: str
    mentions: list[_Mention]
    cues: list[_Cue]
    heading_spans: list[tuple[int, int]]
    looking: str | None  # the way the speaker looks while seeing ("looking east, I see")
    distances: list[tuple[int, int, float]]
    clauses: list[tuple[int, int]]
    listed: list[bool]  # clauses i and i + 1 are items of one list, joined by a bare "and"
    cue_in: dict[int, list[_Cue]]

    def clause_of(self, position: int) -> int:
        return next(i for i, (a, b) in enumerate(self.clauses) if position <= b)

    def clause_text(self, c: int) -> str:
        return self.sentence[slice(*self.clauses[c])]


def _parse(sentence: str, antecedent: str | None = None) -> _Parse:
    mentions = _mentions(sentence, antecedent)
    heading_spans = [(m.start(), m.end()) for m in _HEADING.finditer(sentence)]
    looking = None
    for m in _LOOKING.finditer(sentence):
        if m.group(0).lower().startswith("looking") or _PERCEPTION.search(sentence):
            looking = m.group(1).lower()
            break
    cues = _cues(sentence, [(m.start, m.end) for m in mentions] + heading_spans)
    # A place word ("on", "at", "in") counts only right before a mention ("on the pavement");
    # "beyond the grass", "past a lawn" say what lies in between, the way the clause says.
    cues = [
        c for c in cues if not _is_place_word(sentence, c) or _before_mention(sentence, c, mentions)
    ]
    cues = [
        c
        for c in cues
        if sentence[c.start : c.end].lower() not in ("beyond", "past")
        or not _before_mention(sentence, c, mentions)
    ]
    distances = [
        (m.start(), m.end(), _metres(m.group("value") or m.group("word"), m.group("unit")))
        for m in _DISTANCE.finditer(sentence)
    ]
    clauses = _clauses(sentence)
    listed = [  # ", and" starts a new clause, a bare "and" continues a list
        re.fullmatch(r"\s*and\s*", sentence[a[1] : b[0]], re.IGNORECASE) is not None
        for a, b in zip(clauses, clauses[1:])
    ]
    parse = _Parse(sentence, mentions, cues, heading_spans, looking, distances, clauses, listed, {})
    for cue in cues:
        parse.cue_in.setdefault(parse.clause_of(cue.start), []).append(cue)
    return parse


@lru_cache(maxsize=4096)
def _read_sentence(
    sentence: str, heading: str | None, before: tuple[str | None] | None
) -> tuple[tuple[Hint, ...], tuple[tuple[int, int], ...], tuple[str, str | None] | None]:
    """The hints and skipped words of one sentence (spans within it); ``before``: the
    relation of the last hint of the sentences before it, if any (what "behind it" refers
    to at a sentence's start). Cached: descriptions repeat sentences ("I'm on the
    pavement.", every template hint), and reading one is the reader's whole cost."""
    p = _parse(sentence, before[1] if before else None)
    hints: list[Hint] = []
    kinds: list[str | None] = []  # the kind of cue each hint took
    elsewhere: list[bool] = []  # whether that cue stands in another clause
    for i, m in enumerate(p.mentions):
        c = p.clause_of(m.start)
        cue = _cue_of(p, i, hints, kinds, heading)
        if cue is not None and cue.kind == "inherit":
            referent = (hints[-1].relation,) if hints else before
            relation = referent[0] if referent else None
            warning = None if referent else "no direction given"
        else:
            relation, warning = _relation(cue, heading)
        if p.looking and (
            (relation is None and (cue is None or cue.kind == "none"))
            or (cue is not None and cue.kind == "inherit" and not hints)
        ):
            # "Looking east, I see a bin (right next to me)": the bin lies east.
            relation, warning = OPPOSITE[p.looking], None
        near = [d for d in p.distances if p.clause_of(d[0]) == c]
        hints.append(
            Hint(
                start=m.start,
                end=m.end,
                text=sentence[m.start : m.end],
                class_name=_PHRASES[m.name.lower()],
                color=_color(m.modifier, m.colors),
                relation=relation,
                distance_m=min(near, key=lambda d: abs(d[0] - m.start))[2] if near else None,
                warning=warning,
            )
        )
        kinds.append(None if cue is None else cue.kind)
        elsewhere.append(cue is not None and p.clause_of(cue.start) != c)
    _directions_said_after(p, hints, kinds, elsewhere, heading)
    colors = _colors_said_apart(p, hints)
    if (
        len(hints) == 1
        and not p.cues
        and not p.distances
        and _NAMING_ONLY.fullmatch(sentence[: p.mentions[0].start] + sentence[p.mentions[0].end :])
    ) or (
        hints
        and hints[0].relation is None
        and kinds[0] in (None, "none")
        and _NAMING_ONLY.fullmatch(sentence[: p.mentions[0].start])
        and _NOTE_AFTER.match(sentence[p.mentions[0].end :])
    ):
        # A sentence that only names a thing ("Dark green road.") or a note that starts
        # with a bare place ("Car park, under a tree.", "Pavement by the hedge.") says where
        # one is.
        hints[0] = replace(hints[0], relation="on-top", warning=None)
    of_before = _said_of_before(p, hints, heading)
    hints = _one_per_object(p, hints, heading)
    consumed = [(m.start, m.end) for m in p.mentions] + colors + p.heading_spans
    consumed += [(c.start, c.end) for c in p.cues] + [(a, b) for a, b, _ in p.distances]
    skipped = [
        (w.start(), w.end())
        for w in _WORD.finditer(sentence)
        if w.group(0).lower() not in _FUNCTION_WORDS
        and not any(a <= w.start() < b for a, b in consumed)
    ]
    return tuple(hints), tuple(skipped), of_before


_COUNT_BEFORE = re.compile(
    r"(?:^|\b)(two|three|four|five|six|[2-6]|(?:a\s+)?couple(?:\s+of)?|(?:a\s+)?pair\s+of"
    r"|both(?:\s+of)?(?:\s+the)?)\s+"
    r"(?:(?!(?:of|from|to|the|and|or|m|metres?|meters?|steps?|feet|yards?)\b)[\w'-]+\s+){0,2}$",
    re.IGNORECASE,
)
_COUNTS = {"two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "couple": 2, "pair": 2, "both": 2}
# "pavement both sides", "buildings on either side", "two trees, one each side": two
_BOTH_SIDES = re.compile(r"^[\s,]*(?:one\s+)?(?:on\s+)?(?:both|either|each)\s+sides?\b", re.I)
# What may stand between the directions of one list: "4 m south-east and 5 m south-west",
# "east and west", "sw n nw", "ne, nw, se n sw"
_LIST_GAP = re.compile(
    r"(?:[\s,:&/+-]|\band\b|\bn\b|\bor\b|\bapprox\.?|\babout\b|\baround\b|\broughly\b"
    r"|\bmaybe\b|\bat\b|\bsome\b|\bjust\b|\d+(?:\.\d+)?|\bm\b|\bmetres?\b|\bmeters?\b)*",
    re.IGNORECASE,
)
# A direction right before a mention leads it ("..., and further south there's a bin")
_LEADS = re.compile(
    r"\s*(?:(?:there|there's|there\s+is|there\s+are|is|are|you've\s+got|i\s+see|"
    r"you\s+see|stands?|lies?)\s+)*(?:a|an|the|some)?\s*",
    re.IGNORECASE,
)
# A plural that says no count: in the development batches "buildings" named two objects 29
# times in 30, "trees" one vegetation object 242 times in 262 (touching crowns are one
# object of the map) and "traffic lights" one 20 times in 31.
_PLURAL_IS_TWO = frozenset(("building",))
_UNDER_IT = re.compile(
    r"\b(?:under|beneath|inside|in)\s+(?:it|them|its\s+\w+|the\s+(?:eaves|overhang|edge|front"
    r"|canopy)(?:\s+of\s+(?:it|them))?)\b",
    re.IGNORECASE,
)
_PART_OF = re.compile(
    r"\s+of\s+(?:the\s+|a\s+|an\s+|this\s+|that\s+)?(?:[\w.-]+\s+){0,3}", re.IGNORECASE
)
_ONE = re.compile(r"(?:(?:the|a)\s+)?(?:[a-z-]+\s+)?one(?:'s)?", re.IGNORECASE)


def _count(p: _Parse, m: _Mention) -> tuple[int | None, bool]:
    """How many objects a mention names when it says ("two lamps", "a couple of trees",
    "both bins", "the pavement on both sides"; None when it does not say), and whether it
    says so by putting them on both sides."""
    found = _COUNT_BEFORE.search(p.sentence[: m.start])
    if found:
        word = found.group(1).lower().split()
        word = next(w for w in word if w not in ("a", "of", "the"))
        return (int(word) if word.isdigit() else _COUNTS[word]), False
    if _BOTH_SIDES.match(p.sentence[m.end :]):
        return 2, True
    return None, False


def _one_per_object(p: _Parse, hints: list[Hint], heading: str | None) -> list[Hint]:
    """One hint per object of a mention that names several: "two lamps to my north" (two
    hints), "street lamps 4 m south-east and 5 m south-west" or "trees sw n nw" (one per
    direction listed), "two trees, one north and one south" (the "one"s give the
    directions and name nothing more). A plural that says neither is one hint, two for
    buildings somewhere (``_PLURAL_IS_TWO``)."""
    sentence, mentions = p.sentence, p.mentions
    out: list[Hint] = []
    absorbed: set[int] = set()
    for i, (m, h) in enumerate(zip(mentions, hints)):
        if i in absorbed:
            continue
        count, on_sides = _count(p, m)
        plural = m.name.lower() not in _SINGULAR
        if not plural and count is None:
            out.append(h)
            continue
        ones = []
        for j in range(i + 1, len(mentions)):
            if mentions[j].name != m.name or not _ONE.fullmatch(
                sentence[mentions[j].start : mentions[j].end]
            ):
                break
            ones.append(j)
        if ones and (count is None or len(ones) <= count):
            absorbed.update(ones)
            # an uncoloured "one" is one of them, said where the mention is; "a grey one"
            # names its own colour, where it says it
            each = [
                hints[j]
                if hints[j].color is not None
                else replace(hints[j], start=h.start, end=h.end, text=h.text, color=h.color)
                for j in ones
            ]
            out += each + [h] * ((count or 0) - len(each))
            continue
        next_start = mentions[i + 1].start if i + 1 < len(mentions) else len(sentence)
        after = [
            q for q in p.cues if q.kind in ("ego", "compass") and m.end <= q.start < next_start
        ]
        chain = after[:1]
        for q in after[1:]:
            if not _LIST_GAP.fullmatch(sentence[chain[-1].end : q.start]):
                break
            chain.append(q)
        if (
            len(chain) > 1
            and i + 1 < len(mentions)
            and _LEADS.fullmatch(sentence[chain[-1].end : next_start])
        ):
            chain.pop()  # "trees to the north, and further south a bin": the bin's
        if len(chain) > 1:
            each, start = [], m.end
            for q in chain:
                relation, warning = _relation(q, heading)
                said = [d for d in p.distances if start <= d[0] and d[1] <= q.end]
                distance = said[-1][2] if said else None
                each.append(replace(h, relation=relation, warning=warning, distance_m=distance))
                start = q.end
            out += each + [h] * ((count or 0) - len(each))
            continue
        # ("There are tall buildings. A grey one is ...": the ones that follow name them)
        two = plural and h.class_name in _PLURAL_IS_TWO and h.relation is not None
        if on_sides and h.relation in OPPOSITE:
            # "a pavement on each side": on two sides, so no one direction
            h = replace(h, relation=None, warning=None)
        out += [h] * (count or (2 if two else 1))
    return out


_PRONOUN_START = re.compile(r"\s*(?:and\s+|so\s+)?(?:it|that|this|they)\b", re.IGNORECASE)
_OF_IT = re.compile(r"\s*(?:it|them)\b", re.IGNORECASE)


def _said_of_before(
    p: _Parse, hints: list[Hint], heading: str | None
) -> tuple[str, str | None] | None:
    """The relation (and its warning) a sentence gives the object named before it: a
    sentence that names nothing and says where "it" is ("It's on the east of me."), or
    where the speaker is from "it" when no object before it in the sentence can be "it"
    ("I'm on the grass just south-east of it": not of the grass, where I stand). When one
    can ("near the bus stop; I'm 8 m west of it"), the last such object without a
    direction takes it (``hints``, one per mention, changed in place)."""
    directional = [q for q in p.cues if q.kind in ("ego", "compass")]
    if not p.mentions:
        if directional and _PRONOUN_START.match(p.sentence):
            return _relation(directional[0], heading)
        return None
    for q in directional:
        if q.kind != "compass" or not _OF_IT.match(p.sentence[q.end :]):
            continue
        earlier = [j for j, m in enumerate(p.mentions) if m.end <= q.start]
        referents = [j for j in earlier if hints[j].relation != "on-top"]
        if not referents:
            return _relation(q, heading)
        if hints[referents[-1]].relation is None:
            relation, warning = _relation(q, heading)
            hints[referents[-1]] = replace(hints[referents[-1]], relation=relation, warning=warning)
    return None


def _cue_of(
    p: _Parse, i: int, hints: list[Hint], kinds: list[str | None], heading: str | None
) -> _Cue | None:
    """The cue that says where mention ``i`` is, given the hints read before it."""
    sentence, m = p.sentence, p.mentions[i]
    c = p.clause_of(m.start)
    here = p.cue_in.get(c, [])
    next_start = p.mentions[i + 1].start if i + 1 < len(p.mentions) else len(sentence)
    its_side = [
        q
        for q in here
        if q.kind == "compass"
        and m.end <= q.start < next_start
        and re.match(r"(?:on|to)\s+(?:its|their)\b", sentence[q.start : q.end], re.IGNORECASE)
    ]
    if its_side:  # "set back from the road on its east side": east of the road
        return its_side[0]
    # A cue about an object ("west of", "next to", "on") governs the mention it stands
    # right before; one about the speaker ("to my east") its whole clause.
    previous_end = p.mentions[i - 1].end if i else 0
    own = [
        q
        for q in here
        if q.kind in ("compass", "none", "on-top", "inherit")
        and previous_end <= q.start
        and q.end <= m.start
    ]
    last_own = max(own, key=lambda q: q.end) if own else None
    if (
        last_own
        and hints
        and hints[-1].relation in COMPASS
        and _is_place_word(sentence, last_own)
        and (
            not sentence[previous_end : last_own.start].strip()
            or (
                kinds[-1] == "ego"
                and not _SUBJECT.search(sentence[: last_own.start])
                and not re.search(r"\band\b", sentence[previous_end : last_own.start], re.I)
            )
        )
    ):
        last_own = None  # "a bus stop to my south on the pavement": where that object stands
    speaker = [q for q in here if q.kind in ("ego", "body", "under-me")]
    if any(q.kind == "ego" for q in speaker):
        speaker = [q for q in speaker if q.kind == "ego"]  # "behind me to the south"
    directional = [q for q in speaker if q.kind == "ego" or heading is not None]
    if (
        last_own
        and _is_place_word(sentence, last_own)
        and any(m.end <= q.start < next_start for q in directional)
    ):
        last_own = None  # "waiting at a bus stop just to my north"
    if last_own and not (last_own.kind in ("none", "inherit") and directional):
        cue = last_own
    elif speaker:
        cue = min(speaker, key=lambda q: _gap(q, m))
    elif any(q.kind == "inherit" for q in here):
        cue = next(q for q in here if q.kind == "inherit")
    elif nearby := [
        q
        for q in here
        if q.kind == "none"
        and not (q.start >= m.end and _before_mention(sentence, q, p.mentions[i + 1 :]))
    ]:  # "a bin right next to me", not the "along" of "a bollard along the road"
        cue = min(nearby, key=lambda q: _gap(q, m))
    elif locative := [
        q
        for q in here
        if q.kind == "compass"
        and q.end <= m.start
        and _LOCATIVE_START.fullmatch(sentence[: q.start])
    ]:
        cue = locative[0]  # "on the west side of the road there is a lamp"
    else:
        cue = _carried(p, c, m)
    if cue is None:
        return None
    if cue is last_own and sentence[cue.start : cue.end].lower() in _UNDER:
        # "under a tree", "beneath the overhang of a building", "under the road sign": in
        # its footprint (so the development writers meant it, every time)
        return replace(cue, kind="on-top")
    if (
        cue is last_own
        and cue.kind == "none"
        and kinds
        and kinds[-1] in ("ego", "inherit")
        and hints[-1].relation in COMPASS
        and not _SPEAKER.search(p.clause_text(c))
    ):
        # "a bus stop to my east, next to the road": next to the bus stop, so east too
        return replace(cue, kind="inherit")
    if cue.kind == "compass" and cue is not last_own:
        if _LOCATIVE_START.fullmatch(sentence[: cue.start]):
            # "On the west side of the road there is a lamp": west of the road, where I am,
            # so west of me
            return replace(cue, kind="ego")
    return cue


def _directions_said_after(
    p: _Parse,
    hints: list[Hint],
    kinds: list[str | None],
    elsewhere: list[bool],
    heading: str | None,
) -> None:
    """A clause that gives a direction and names nothing ("..., which is to my north",
    "another light, a black one, further north") says where the object before it is, if
    that one had no direction or one from another clause (``hints`` changed in place)."""
    for c, clause_cues in p.cue_in.items():
        if any(p.clause_of(m.start) == c for m in p.mentions):
            continue
        before = [j for j, m in enumerate(p.mentions) if p.clause_of(m.start) < c]
        if before and hints[before[-1]].relation is None and _UNDER_IT.search(p.clause_text(c)):
            # "right up against a building, under the front of it": at it
            hints[before[-1]] = replace(hints[before[-1]], relation="on-top", warning=None)
            continue
        cue = next((q for q in clause_cues if q.kind in ("ego", "compass", "body")), None)
        if cue is None or not before or re.search(r"\bone\b", p.clause_text(c), re.I):
            continue  # "two lamps, one to the north and one to the south": about neither
        j = before[-1]
        # a direction said after "behind it" wins ("and the road's past that, 9 m east")
        said = hints[j].relation is not None or kinds[j] not in (None, "none", "body")
        said = said and kinds[j] != "inherit"
        if said and not elsewhere[j]:  # body: no heading to turn it
            continue
        relation, warning = _relation(cue, heading)
        if relation is not None:
            hints[j] = replace(hints[j], relation=relation, warning=warning)


def _color(modifier: str | None, colors: list[str]) -> str | None:
    """The colour name of a mention's colour words ("reddish-brown"), or of its modifier
    alone ("the pale building", "a dark fence"); None when it has neither."""
    if not colors and (modifier is None or modifier.lower() in ("medium", "mid", "dull", "muted")):
        return None
    phrase = split_color_phrase(" ".join([*([modifier] if modifier else []), *colors]))
    return people.color_name(*phrase) if phrase else None


def _colors_said_apart(p: _Parse, hints: list[Hint]) -> list[tuple[int, int]]:
    """Colours said apart from their objects ("a bus stop, a dark grey one") given to the
    objects without one (``hints`` changed in place); returns the spans they took."""
    spans = []
    for c, (a, b) in enumerate(p.clauses):
        for kind, pattern in _COLOR_APART:
            found = pattern.search(p.sentence[a:b])
            if not found:
                continue
            if kind == "predicate":  # "the sidewalk ... is dark grey": its subject
                subject = [j for j, m in enumerate(p.mentions) if p.clause_of(m.start) == c]
                j = subject[0] if len(subject) == 1 else None
            else:  # "a bus stop, a dark grey one", "bollards, both green": the one before
                before = [j for j, m in enumerate(p.mentions) if m.end <= a]
                singular = bool(before) and p.mentions[before[-1]].name.lower() in _SINGULAR
                j = before[-1] if before and (singular or kind == "all") else None
            if j is None or hints[j].color is not None:
                continue
            colors = [g for g in (found.group("color1"), found.group("color2")) if g]
            modifier = found.group("modifier").lower() if found.group("modifier") else None
            hints[j] = replace(hints[j], color=_color(modifier, colors))
            spans.append((a + found.start(), a + found.end()))
            break
    for j, m in enumerate(p.mentions):
        found = _COLOR_AFTER.match(p.sentence, m.end)
        if hints[j].color is not None or found is None:
            continue
        colors = [g for g in (found.group("color1"), found.group("color2")) if g]
        modifier = found.group("modifier") or found.group("shade")
        hints[j] = replace(hints[j], color=_color(modifier.lower() if modifier else None, colors))
        spans.append((found.start(), found.end()))
    return spans


def _carried(p: _Parse, c: int, mention: _Mention) -> _Cue | None:
    """The cue a clause without one takes. Within a list (items joined by a bare "and"):
    the cue that leads the list ("to my north I see a bin and a pole") or trails it ("a bin
    and two poles to my north"); else the next clause's when it trails that clause's
    mentions ("a bin, a pole and a tree to my north"), else the previous clause's ("on my
    left a bin, a pole and a tree"). A place ("on the road") and "behind it" are never
    carried."""
    cue_in, mentions, clause_of, listed = p.cue_in, p.mentions, p.clause_of, p.listed

    def carried(j: int) -> list[_Cue]:
        return [q for q in cue_in.get(j, []) if q.kind not in ("on-top", "inherit")]

    def first_mention(j: int) -> int | None:
        return min((m.start for m in mentions if clause_of(m.start) == j), default=None)

    def trailing(j: int) -> list[_Cue]:
        first = first_mention(j)
        cues = [q for q in cue_in.get(j, []) if q.kind != "on-top"]  # "... along it" too
        cues = [q for q in cues if first is None or q.start > first]
        # a direction before "behind it", and that before "near"
        rank = {"inherit": 1, "none": 2}
        best = min((rank.get(q.kind, 0) for q in cues), default=0)
        return [q for q in cues if rank.get(q.kind, 0) == best]

    def leading(j: int) -> list[_Cue]:
        first = first_mention(j)
        return [q for q in carried(j) if first is None or q.end <= first]

    j = c
    while j > 0 and listed[j - 1]:  # back to the start of the list
        j -= 1
        last = max((m.start for m in mentions if clause_of(m.start) == j), default=None)
        before_item = [
            q
            for q in cue_in.get(j, [])
            if q.kind != "on-top" and last is not None and q.end <= last
        ]
        if before_item:  # "on the west there's a pavement and bushes"
            return max(before_item, key=lambda q: (q.kind != "none", q.end))
        if carried(j):
            break
    j = c
    while j < len(listed) and listed[j]:  # on to its end
        j += 1
        if trailing(j):
            return min(trailing(j), key=lambda q: _gap(q, mention))
        if carried(j):
            break
    earlier = [j for j in sorted(cue_in) if j < c and carried(j)]
    # A direction that leads an earlier clause governs what follows it ("east of me is
    # grass, then a pavement and the road, and a bus stop to the south-east").
    led = [j for j in earlier if any(q.kind != "none" for q in leading(j))]
    if led:
        return [q for q in leading(led[-1]) if q.kind != "none"][-1]
    later = [j for j in sorted(cue_in) if j > c and (carried(j) or trailing(j))]
    # only a clause without cues of its own is an item of a list that a later cue trails:
    # "a bin, a pole and a tree to my north", not "Pavement under trees, car park north"
    if later and trailing(later[0]) and not cue_in.get(c):
        return min(trailing(later[0]), key=lambda q: _gap(q, mention))
    directional = [j for j in earlier if any(q.kind != "none" for q in carried(j))]
    if directional:  # "to the east, near the pavement, there's a bin": east
        return min(
            (q for q in carried(directional[-1]) if q.kind != "none"),
            key=lambda q: _gap(q, mention),
        )
    if earlier:
        return min(carried(earlier[-1]), key=lambda q: _gap(q, mention))
    return None


_PLACE_WORDS = frozenset(("on", "at", "in", "inside", "onto", "upon", "within"))


def _is_place_word(sentence: str, cue: _Cue) -> bool:
    """Whether a cue is a bare place word ("on", "at", "in"), not a phrase of place ("on
    top of", "in the middle of", "crossing")."""
    return cue.kind == "on-top" and sentence[cue.start : cue.end].lower() in _PLACE_WORDS


def _before_mention(sentence: str, cue: _Cue, mentions: list[_Mention]) -> bool:
    """Whether only an article and up to two words of the mention's noun phrase ("at a
    retaining wall") stand between ``cue`` and a mention."""
    for m in mentions:
        between = sentence[cue.end : m.start].strip().lower()
        if m.start >= cue.end and _NOUN_PHRASE_START.fullmatch(between):
            return True
    return False


def _gap(cue: _Cue, mention: _Mention) -> int:
    if cue.end <= mention.start:
        return mention.start - cue.end
    return max(cue.start - mention.end, 0)


def _metres(value: str, unit: str) -> float:
    value = value.lower()
    number = float(value) if value[0].isdigit() else float(_NUMBER_WORDS[value])
    return round(number * _UNIT_M[unit.lower()], 2)


# A negation and what may stand between it and the mention it governs: only words of
# place, articles and verbs of seeing ("not right on the road", "can't see any trees"),
# within the mention's clause; "not far from the bin" keeps the bin.
_NEGATED = re.compile(
    r"(?:\b(?:not|no|without|never)\b|n't\b)"
    r"(?:\s+(?:even|really|right|exactly|quite|directly|actually|standing|any|a|an|the|"
    r"some|single|in|on|at|by|near|beside|under|inside|onto|next\s+to|see|spot|notice|"
    r"there|is|are|be))*\s*$",
    re.IGNORECASE,
)
_CLAUSE_END = re.compile(r"[,;:]|\s(?:-|\u2013|\u2014)\s|\bbut\b", re.IGNORECASE)


def _negated(sentence: str, start: int) -> bool:
    """Whether a negation governs the mention at ``start`` of ``sentence``."""
    before = sentence[:start]
    ends = [m.end() for m in _CLAUSE_END.finditer(before)]
    return bool(_NEGATED.search(before[ends[-1] if ends else 0 :]))


def read_description(text: str, heading: str | None = None) -> Reading:
    """The hints of a description in any English words.

    ``heading``: the way the speaker faces (``north``/``east``/``south``/``west``), for
    "left", "right", "in front" and "behind"; a heading the text gives ("facing north")
    wins. Raises ``InputError`` for a text that is not a string, is empty, longer than
    ``MAX_CHARACTERS`` or ``MAX_SENTENCES`` sentences, names more than ``MAX_HINTS``
    objects, or names no object it recognises
    (the message says what was understood and gives an example); unknown words are
    skipped, not refused."""
    if not isinstance(text, str):
        raise InputError(f"description: expected text, got {type(text).__name__}")
    if len(text) > MAX_CHARACTERS:
        raise InputError(f"description: {len(text)} characters, at most {MAX_CHARACTERS}")
    if heading is not None and heading not in COMPASS:
        raise InputError(f"heading: {heading!r} is not one of {', '.join(COMPASS)}")
    original, (text, back) = text, _normalize(text)
    sentences = [m for m in _SENTENCE.finditer(text) if m.group(0).strip()]
    if not sentences:
        raise InputError(f"description: empty text; describe what is around you, e.g. {EXAMPLE!r}")
    if len(sentences) > MAX_SENTENCES:
        raise InputError(f"description: {len(sentences)} sentences, at most {MAX_SENTENCES}")
    stated = [m.group(1).lower() for m in _HEADING.finditer(text)]
    stated += [OPPOSITE[m.group(1).lower()] for m in _BACK_TO.finditer(text)]
    stated += [OPPOSITE[m.group(1).lower()] for m in _BEHIND_ME.finditer(text)]
    warnings = []
    if stated:
        if heading is not None and stated[-1] != heading:
            warnings.append(f"heading {stated[-1]} from the text used, not {heading}")
        heading = stated[-1]
    hints, skipped, negated = [], [], []
    for m in sentences:
        # the last hint before the sentence: where it is ("behind it") and what it is
        # ("another one"), by its class name
        before = (hints[-1].relation, hints[-1].class_name) if hints else None
        found, missed, of_before = _read_sentence(m.group(0), heading, before)
        if of_before and hints and hints[-1].relation is None:
            # "I'm near a tall building. It's on the east of me."
            hints[-1] = replace(hints[-1], relation=of_before[0], warning=of_before[1])
        o = m.start()
        kept = []
        for h in found:
            if not _negated(m.group(0), h.start):
                kept.append(h)
                continue
            a, b = back[h.start + o], back[h.end + o]
            negated.append(original[a:b])
            warnings.append(f"{original[a:b]!r} left out: said not to be there")
        found = kept
        hints += [replace(h, start=h.start + o, end=h.end + o) for h in found]
        skipped += [(a + o, b + o) for a, b in missed]
    # spans in the words as written
    hints = [
        replace(h, start=back[h.start], end=back[h.end], text=original[back[h.start] : back[h.end]])
        for h in hints
    ]
    skipped = [(back[a], back[b]) for a, b in skipped]
    text = original
    if len(hints) > MAX_HINTS:
        raise InputError(f"description: {len(hints)} objects named, at most {MAX_HINTS}")
    if not hints:
        understood = f"facing {heading}" if heading else "nothing"
        if negated:
            understood += "; said not to be there: " + ", ".join(repr(w) for w in negated)
        words = ", ".join(repr(text[a:b]) for a, b in skipped[:8]) or "none"
        raise InputError(
            f"description: no object recognised (understood: {understood}; words not "
            f"understood: {words}); name the things around you, e.g. {EXAMPLE!r}"
        )
    return Reading(text, hints, heading, skipped, warnings)

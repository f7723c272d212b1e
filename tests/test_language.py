import pytest

from text2pos.errors import InputError
from text2pos.labels import CLASS_NAMES, COLOR_NAMES
from text2pos.language.lexicon import CLASS_WORDS, color_of, plural
from text2pos.language.reader import read_description


def read(text, heading=None):
    return [(h.class_name, h.color, h.relation) for h in read_description(text, heading).hints]


@pytest.mark.parametrize(
    "text, expected",
    [
        # the template itself
        (
            "The pose is west of a dark-green vegetation. The pose is on-top of a gray road.",
            [("vegetation", "dark-green", "west"), ("road", "gray", "on-top")],
        ),
        # the position as subject
        ("I am west of a building.", [("building", None, "west")]),
        ("We're standing just south of the grey wall", [("wall", "gray", "south")]),
        # the object as subject: the relation turned round
        ("There is a building to my east.", [("building", None, "west")]),
        ("A building lies east of me.", [("building", None, "west")]),
        ("The building is on my east side.", [("building", None, "west")]),
        ("To the north of me there's a bin.", [("trash bin", None, "south")]),
        ("A lamp is east of the pose.", [("lamp", None, "west")]),
        # no direction, and on-top
        ("I'm next to a pole.", [("pole", None, None)]),
        ("near some trees", [("vegetation", None, None)]),
        ("I am beside a car park", [("parking", None, None)]),
        ("close to a bus stop", [("stop", None, None)]),
        ("I'm standing on the pavement", [("sidewalk", None, "on-top")]),
        ("at the bus stop", [("stop", None, "on-top")]),
        ("I'm in a parking lot", [("parking", None, "on-top")]),
        # several objects in one sentence
        ("I'm between a lamp and a bin.", [("lamp", None, None), ("trash bin", None, None)]),
        (
            "A bin and two poles to my north.",
            [("trash bin", None, "south"), ("pole", None, "south")],
        ),
        (
            "There's a bin to my north and a tree to my east.",
            [("trash bin", None, "south"), ("vegetation", None, "west")],
        ),
        # everyday names, plurals and spellings
        ("a street lamp to my west", [("lamp", None, "east")]),
        ("lamp-posts to my west", [("lamp", None, "east")]),
        ("a garbage can to my west", [("trash bin", None, "east")]),
        ("bushes to my west", [("vegetation", None, "east")]),
        ("a hedge to my west", [("vegetation", None, "east")]),
        ("a lawn to my west", [("terrain", None, "east")]),
        ("a footpath to my west", [("sidewalk", None, "east")]),
        ("a lane to my west", [("road", None, "east")]),
        ("a crash barrier to my west", [("guard rail", None, "east")]),
        ("a road sign to my west", [("traffic sign", None, "east")]),
        ("a traffic signal to my west", [("traffic light", None, "east")]),
        ("a bollard to my west", [("smallpole", None, "east")]),
        ("a small pole to my west", [("smallpole", None, "east")]),
        # shades
        ("a light grey building to my west", [("building", "bright-gray", "east")]),
        ("a dark grey building to my west", [("building", "dark-gray", "east")]),
        ("a greyish building to my west", [("building", "gray", "east")]),
        ("a grey-green fence to my west", [("fence", "gray-green", "east")]),
        ("a white building to my west", [("building", "bright-gray", "east")]),
        ("a black box to my west", [("box", "black", "east")]),
        ("a tall beige house to my west", [("building", "beige", "east")]),
    ],
)
def test_reader_rules(text, expected):
    assert read(text) == expected


def test_the_issue_example():
    text = (
        "I'm standing on the pavement. There's a grey building to my east and some trees "
        "just north of me. A lamp post is to my south."
    )
    assert read(text) == [
        ("sidewalk", None, "on-top"),
        ("building", "gray", "west"),
        ("vegetation", None, "south"),
        ("lamp", None, "north"),
    ]


def test_body_directions_need_a_heading():
    text = "There's a grey lamp post to my left and I'm standing on the pavement."
    reading = read_description(text)
    lamp = reading.hints[0]
    assert (lamp.class_name, lamp.relation) == ("lamp", None)
    assert "no heading" in lamp.warning
    # facing north, the lamp is west of me: the position is east of it
    assert read(text, heading="north")[0] == ("lamp", "gray", "east")
    assert read("Facing south, a bin is behind me.")[0] == ("trash bin", None, "south")
    assert read("I'm facing east. There is a tree in front of me.")[0] == (
        "vegetation",
        None,
        "west",
    )
    # a heading in the text wins over the caller's, and says so
    reading = read_description("Facing north, a bin on my right.", heading="south")
    assert reading.heading == "north" and reading.hints[0].relation == "west"
    assert reading.warnings


def test_distances():
    (lamp,) = read_description("About 10 m north of a lamp.").hints
    assert lamp.distance_m == 10.0 and lamp.relation == "north"
    (bin_,) = read_description("a bin five metres to my east").hints
    assert bin_.distance_m == 5.0 and bin_.relation == "west"
    (tree,) = read_description("I am west of a tree").hints
    assert tree.distance_m is None


def test_spans_skipped_words_and_canonical_hints():
    text = "Hmm, I think a grey pole is to my east."
    reading = read_description(text)
    (pole,) = reading.hints
    assert text[pole.start : pole.end] == pole.text == "grey pole"
    assert "Hmm" in reading.skipped_words() and "think" in reading.skipped_words()
    assert reading.canonical() == ["The pose is west of a gray pole."]
    assert read_description("near a bin").canonical() == ["The pose is near a trash bin."]
    assert reading.to_dict()["hints"][0]["class"] == "pole"


def test_north_east_is_read_as_north_and_said():
    (hint,) = read_description("I am north-east of a pole").hints
    assert hint.relation == "north" and "north-east" in hint.warning


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty"),
        ("   \n ", "empty"),
        ("hello there, nice weather", "no object recognised.*'hello'"),
        ("x" * 2001, "2001 characters"),
        ("a pole. " * 33, "33 sentences"),
        ("a pole, " * 40, "40 objects named"),
        (3, "expected text"),
    ],
)
def test_refusals(text, message):
    with pytest.raises(InputError, match=message) as error:
        read_description(text)
    assert "\n" not in str(error.value)


def test_unknown_heading_is_refused():
    with pytest.raises(InputError, match="heading"):
        read_description("a pole to my left", heading="up")


def test_every_class_and_colour_name_reads():
    for name in CLASS_NAMES[1:]:
        (hint,) = read_description(f"The pose is west of a gray {name}.").hints
        assert (hint.class_name, hint.color, hint.relation) == (name, "gray", "west"), name
    for name, words in CLASS_WORDS.items():
        for word in words:
            for form in (word, plural(word)):
                hints = read_description(f"I am west of the {form}.").hints
                assert [h.class_name for h in hints] == [name], form
    for color in COLOR_NAMES:
        assert read(f"The pose is east of a {color} pole.") == [("pole", color, "east")]
        assert color_of(None, [color]) == color


def test_held_out_phrasings_are_seeded_and_one_sentence_per_hint():
    import numpy as np

    from text2pos.language.phrasing import held_out

    hints = [
        ("lamp", "gray", "west"),
        ("sidewalk", None, "on-top"),
        ("vegetation", "green", "north"),
    ]
    a = held_out(hints, np.random.default_rng(3))
    b = held_out(hints, np.random.default_rng(3))
    assert a == b
    sentences, written = a
    assert len(sentences) == 3 and all(s.endswith(".") for s in sentences)
    assert [w[0] for w in written] == ["lamp", "sidewalk", "vegetation"]
    assert written[1][1] is None  # no colour to say
    texts = {" ".join(held_out(hints, np.random.default_rng(s))[0]) for s in range(20)}
    assert len(texts) > 10  # many phrasings

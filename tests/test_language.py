import numpy as np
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
            [("trash bin", None, "south"), ("pole", None, "south"), ("pole", None, "south")],
        ),
        # one hint per object a mention names: a count, a list of directions, "one ... and
        # one ..." (the "one"s give the directions and name nothing more)
        ("Both bins are to the east.", [("trash bin", None, "west")] * 2),
        ("I'm between two traffic lights.", [("traffic light", None, None)] * 2),
        ("a couple of grey boxes to the south", [("box", "gray", "north")] * 2),
        (
            "Street lamps stand approximately 4 m south-east and 5 m south-west.",
            [("lamp", None, "north"), ("lamp", None, "north")],
        ),
        (
            "Grey buildings on either side, east and west.",
            [("building", "gray", "west"), ("building", "gray", "east")],
        ),
        ("trees sw n nw", [("vegetation", None, "north"), ("vegetation", None, "south")]),
        (
            "There are two lamps, one to the north and one to the south.",
            [("lamp", None, "south"), ("lamp", None, "north")],
        ),
        # a direction that leads the next mention is that mention's
        (
            "Trees to the north, and further south there's a bin.",
            [("vegetation", None, "south"), ("trash bin", None, "north")],
        ),
        # a count of metres is no count of objects
        ("It is two metres north of the trees.", [("vegetation", None, "north")]),
        # "on the X side of me": the object lies there; "on its X side": I am
        ("A tall building, it's on the south side of me.", [("building", None, "north")]),
        (
            "I'm on the grass beside the building, on its west side.",
            [("terrain", None, "on-top"), ("building", None, "west")],
        ),
        ("I'm set back from the road on its east side.", [("road", None, "east")]),
        # under any object, within, overhead: where one is
        ("I'm under the road sign.", [("traffic sign", None, "on-top")]),
        ("Position within a parking area.", [("parking", None, "on-top")]),
        ("There's a big tree over my head.", [("vegetation", None, "on-top")]),
        ("I'm at the southern edge of a car park.", [("parking", None, "on-top")]),
        # a note that starts with a bare place is on it, and a later clause's direction is
        # that clause's
        (
            "Pavement under trees, car park north.",
            [
                ("sidewalk", None, "on-top"),
                ("vegetation", None, "on-top"),
                ("parking", None, "south"),
            ],
        ),
        # "it" in the next sentence, or "of it" where the speaker stands on the other
        (
            "I'm near a tall brown building. It's on the east of me.",
            [("building", "dark-gray", "west")],
        ),
        (
            "Leave it by the vending machine. I'm on the grass just south of it.",
            [("vending machine", None, "south"), ("terrain", None, "on-top")],
        ),
        ("I'm right beside this building, it's on my east side.", [("building", None, "west")]),
        # a colour said right after its object
        ("There's a garage, light grey, to my north.", [("garage", "bright-gray", "south")]),
        (
            "There's a house that's kind of pale green to the east.",
            [("building", "gray-green", "west")],
        ),
        ("There's a garage, small, to the east.", [("garage", None, "west")]),
        # after one object "a grey one" describes it unless it says more; after several,
        # each "one" is one of them
        ("There's a bus stop, a dark grey one.", [("stop", "dark-gray", None)]),
        # "the lights" are traffic lights; "lite" is texting for "light"
        ("I'm at the lights.", [("traffic light", None, "on-top")]),
        # a shade with "coloured"; the colour of "the tan facade of a building"
        ("a light-coloured building to my west", [("building", "bright-gray", "east")]),
        # "under the front of it", "right under it", "a tree over it": at the object before
        (
            "I'm right up against a pale building, sort of under the front of it.",
            [("building", "beige", "on-top")],
        ),
        (
            "I'm at the bus shelter, right under it, and there's a tree over it.",
            [("stop", None, "on-top"), ("vegetation", None, "on-top")],
        ),
        ("undr a big tree", [("vegetation", None, "on-top")]),
        # on each side: two, and no one direction
        (
            "There's a pavement on each side, and a sign a few metres north.",
            [("sidewalk", None, None)] * 2 + [("traffic sign", None, "south")],
        ),
        ("Beside a pole, approximately 1 m to its south.", [("pole", None, "south")]),
        ("The grey facade of a building is to the south.", [("building", "gray", "north")]),
        ("traffic lite just n", [("traffic light", None, "south")]),
        (
            "I'm next to a white building and a grey one.",
            [("building", "bright-gray", None), ("building", "gray", None)],
        ),
        (
            "I'm between two buildings, a grey one on my west and a brown one on my east.",
            [("building", "gray", "east"), ("building", "dark-gray", "west")],
        ),
        # a plural of buildings with a direction names two, of trees one object
        ("Tall buildings across to the east.", [("building", None, "west")] * 2),
        ("There are trees to the east.", [("vegetation", None, "west")]),
        # "the facade of a building" is one object; a direction said after "past that" wins
        ("I'm just west of the facade of a tall building.", [("building", None, "west")]),
        (
            "There's a bin to the east, and the road's past that, about 9 m north.",
            [("trash bin", None, "west"), ("road", None, "south")],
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
        ("a charcoal-grey pole to my west", [("pole", "dark-gray", "east")]),
        ("a grey-coloured pole to my west", [("pole", "gray", "east")]),
        ("a whitish pole to my west", [("pole", "bright-gray", "east")]),
        ("a jet-black pole to my west", [("pole", "black", "east")]),
        ("a mid-grey pole to my west", [("pole", "gray", "east")]),
        # compounds: the colour reaches over other words to the class name, the last name heads
        ("a grey apartment building to my west", [("building", "gray", "east")]),
        ("a green chain-link fence to my west", [("fence", "green", "east")]),
        ("a dark green row of trees to my west", [("vegetation", "dark-green", "east")]),
        ("a no-parking sign to my west", [("traffic sign", None, "east")]),
        ("a grey office tower to my west", [("building", "gray", "east")]),
        ("a snack machine to my west", [("vending machine", None, "east")]),
        # directions from the speaker without "of me", and other ways to say "me"
        ("To the east there is a bin.", [("trash bin", None, "west")]),
        ("Towards the north I notice a pole.", [("pole", None, "south")]),
        ("A bin is east of where I am standing.", [("trash bin", None, "west")]),
        ("A bin sits just south of my position.", [("trash bin", None, "north")]),
        ("I am to the east of a bin.", [("trash bin", None, "east")]),
        # what is seen while facing a way lies that way
        ("Looking east, I see a bin right next to me.", [("trash bin", None, "west")]),
        ("Facing north I can see a pole.", [("pole", None, "south")]),
        # on-top before a noun phrase with modifiers, and phrases of place
        ("I am standing at a retaining wall.", [("wall", None, "on-top")]),
        ("I'm in the middle of a big car park.", [("parking", None, "on-top")]),
        ("I'm at the edge of the road.", [("road", None, "on-top")]),
        ("I'm crossing a grey street.", [("road", "gray", "on-top")]),
        ("I'm on some bare ground.", [("terrain", None, "on-top")]),
        # a distance and a bare direction, and a side: seen from the speaker
        ("A lamp about 10 m north.", [("lamp", None, "south")]),
        ("On the north side there is a pavement.", [("sidewalk", None, "south")]),
        # "behind it", "beyond", "then": where the object before it is
        (
            "To my west is a pavement and behind it a building.",
            [("sidewalk", None, "east"), ("building", None, "east")],
        ),
        (
            "There's a pavement to my west with the road beyond it.",
            [("sidewalk", None, "east"), ("road", None, "east")],
        ),
        # a clause that only gives a direction: about the object before it
        ("I'm in front of a garage, which is to my north.", [("garage", None, "south")]),
        # a direction beats "next to" in one clause; the compass beats the body
        ("I'm next to a bin to my north.", [("trash bin", None, "south")]),
        ("A fence is behind me to the south.", [("fence", None, "north")]),
        # "around" before a number is no relation
        ("To the north, around 7 m away, there's a pole.", [("pole", None, "south")]),
        # lists: a leading cue governs the list, a trailing one too, ", and" starts anew
        (
            "To my north I see a bin and a pole, and a tree is to my east.",
            [("trash bin", None, "south"), ("pole", None, "south"), ("vegetation", None, "west")],
        ),
        (
            "Ahead is a bin, and a pole and a tree are to my south.",
            [("trash bin", None, None), ("pole", None, "north"), ("vegetation", None, "north")],
        ),
        (
            "A bin, a pole and a tree to my north.",
            [("trash bin", None, "south"), ("pole", None, "south"), ("vegetation", None, "south")],
        ),
        # more ways to say where from the speaker
        (
            "Bushes separate me from the road on the east.",
            [("vegetation", None, "west"), ("road", None, "west")],
        ),
        (
            "On the south pavement there's a bin.",
            [("sidewalk", None, "north"), ("trash bin", None, "north")],
        ),
        ("Further north there's a pole.", [("pole", None, "south")]),
        ("Looking east there is a wall.", [("wall", None, "west")]),
        ("I'm walking along a road.", [("road", None, "on-top")]),
        ("I'm at the entrance of a car park.", [("parking", None, "on-top")]),
        # "next to me" after its object; a place after a located object is where it stands
        (
            "There's a sign right next to me and the road is 3 m south of me.",
            [("traffic sign", None, None), ("road", None, "north")],
        ),
        (
            "To the south is a bus stop on the pavement.",
            [("stop", None, "north"), ("sidewalk", None, "north")],
        ),
        (
            "I'm at a junction on a grey road.",
            [("road", None, "on-top"), ("road", "gray", "on-top")],
        ),
        # a direction given earlier wins over "near" in between
        (
            "Over to the south-east, near the pavement, there's a box and a bin.",
            [("sidewalk", None, None), ("box", None, "north"), ("trash bin", None, "north")],
        ),
        # a bare direction is seen from the speaker; "along my west side"
        ("Just east is the road.", [("road", None, "west")]),
        ("A crash barrier runs along my west side.", [("guard rail", None, "east")]),
        # "beyond"/"past" before an object: in between, the way the clause says
        (
            "East of me, beyond some grass, I can see a pavement.",
            [("terrain", None, "west"), ("sidewalk", None, "west")],
        ),
        # "behind" or "along it" at a clause's end: where the object before it is
        (
            "To my north is a pavement with a bollard along it, and a car park behind.",
            [("sidewalk", None, "south"), ("smallpole", None, "south"), ("parking", None, "south")],
        ),
        # a direction leading the sentence beats one trailing a later statement
        (
            "East of me is grass, then a pavement and the road, and a bus stop to the south.",
            [
                ("terrain", None, "west"),
                ("sidewalk", None, "west"),
                ("road", None, "west"),
                ("stop", None, "north"),
            ],
        ),
        # a place word gives way to a direction about the speaker right after its object
        ("Waiting at a bus stop just to my north.", [("stop", None, "south")]),
        # "next to" an object located from the speaker: there too
        (
            "To my east is a bus stop, next to the road.",
            [("stop", None, "west"), ("road", None, "west")],
        ),
        # "on the west side of the road there is": west of me
        (
            "On the west side of the road there is a lamp.",
            [("road", None, "west"), ("lamp", None, "east")],
        ),
        # a body direction without a heading, then a compass direction for it
        ("A building is in front of me, to the north.", [("building", None, "south")]),
        # under a tree: in its footprint; "eastwards"; "where X meets Y"
        (
            "I'm on the pavement under a tree.",
            [("sidewalk", None, "on-top"), ("vegetation", None, "on-top")],
        ),
        ("Eastwards there is a bin.", [("trash bin", None, "west")]),
        (
            "I'm where the footpath meets a car park.",
            [("sidewalk", None, "on-top"), ("parking", None, "on-top")],
        ),
        # what is seen looking a way, and what is behind it
        (
            "Looking west I see a pavement and the road behind.",
            [("sidewalk", None, "east"), ("road", None, "east")],
        ),
        # "on its far side": where the object before it is
        (
            "The road is just north of me; on its far side there's a sign.",
            [("road", None, "south"), ("traffic sign", None, "south")],
        ),
        # a list item takes the cue before the item it follows
        (
            "Across the road on the west there's a pavement and bushes.",
            [("road", None, "east"), ("sidewalk", None, "east"), ("vegetation", None, "east")],
        ),
        # "along" about the next object; "then" reaches over the list
        (
            "East of me is a pavement, then a wall and a bollard along the road.",
            [
                ("sidewalk", None, "west"),
                ("wall", None, "west"),
                ("smallpole", None, "west"),
                ("road", None, "west"),
            ],
        ),
        # a clause that only gives a direction beats one carried from another clause
        (
            "To the west is a bin, and another bin, a black one, further north.",
            [("trash bin", None, "east"), ("trash bin", "black", "south")],
        ),
        # a sentence that only names a thing says where one is; more places
        ("Dark green road.", [("road", "dark-green", "on-top")]),
        ("Middle of a green road.", [("road", "green", "on-top")]),
        ("Green parking lot under me.", [("parking", "green", "on-top")]),
        ("I'm at the entrance to a car park.", [("parking", None, "on-top")]),
        # "one ..." after a plural is one of them, with its own direction
        (
            "I'm between two lamps, one to the north and one to the south.",
            [("lamp", None, "south"), ("lamp", None, "north")],
        ),
        # "another one", "a grey one" after a sentence naming the class; "another" alone
        (
            "A traffic light to the north-east and another one south-west.",
            [("traffic light", None, "south"), ("traffic light", None, "north")],
        ),
        (
            "There are tall buildings. A grey one is just south of me, another one to my west.",
            [("building", None, None), ("building", "gray", "north"), ("building", None, "east")],
        ),
        (
            "A tree a few metres east and another to the west.",
            [("vegetation", None, "west"), ("vegetation", None, "east")],
        ),
        # a number, "one metre" and "no one" name nothing more
        ("One tree to my north.", [("vegetation", None, "south")]),
        ("No one is here but a bin to my east.", [("trash bin", None, "west")]),
        ("A pole one metre east of me.", [("pole", None, "west")]),
        # where an object located from the speaker stands
        (
            "A building stands two metres east of me, on dark grey ground.",
            [("building", None, "west"), ("terrain", "dark-gray", "west")],
        ),
        # "past it" gives way to a direction in its clause; "across it"
        (
            "There is a wall to my north. Past it to the east is a pole.",
            [("wall", None, "south"), ("pole", None, "west")],
        ),
        (
            "The road is two metres east; across it is a bin.",
            [("road", None, "west"), ("trash bin", None, "west")],
        ),
        # a colour said apart from its object
        ("Another bus stop, a dark grey one, is to my south.", [("stop", "dark-gray", "north")]),
        ("Bollards, both dark green, stand to my south.", [("smallpole", "dark-green", "north")]),
        ("The sidewalk on the south side is dark grey.", [("sidewalk", "dark-gray", "north")]),
        (
            "Two bins, a grey one and a black one, to my north.",
            [("trash bin", "gray", "south"), ("trash bin", "black", "south")],
        ),
        # a mention starts at a word: "another bin" is a bin
        ("Another bin is to my south.", [("trash bin", None, "north")]),
        # a semicolon ends what a cue governs
        (
            "East of me is a bin; a pole is to my north.",
            [("trash bin", None, "west"), ("pole", None, "south")],
        ),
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
                assert {h.class_name for h in hints} == {name}, form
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
    assert len(a.sentences) == 3 and all(s.endswith(".") for s in a.sentences)
    assert [w[0] for w in a.written] == ["lamp", "sidewalk", "vegetation"]
    assert a.hints == [[w] for w in a.written]  # one sentence per hint
    assert a.written[1][1] is None  # no colour to say
    texts = {held_out(hints, np.random.default_rng(s)).text for s in range(20)}
    assert len(texts) > 10  # many phrasings


def test_body_directions_without_my():
    assert read("On my left are a bin and a pole, and behind me a tree.", "north") == [
        ("trash bin", None, "east"),
        ("pole", None, "east"),
        ("vegetation", None, "north"),
    ]
    assert read("On the left is a bin.", "north") == [("trash bin", None, "east")]
    assert read("My back is to a house.", "south") == [("building", None, "south")]
    assert read("A bin is in front.", "north") == [("trash bin", None, "south")]
    assert read("A bin is on the right hand side.", "east") == [("trash bin", None, "north")]


def test_a_back_to_the_east_is_a_heading_west():
    reading = read_description("My back is to a house on the east. In front of me is a bin.")
    assert reading.heading == "west"
    assert [(h.class_name, h.relation) for h in reading.hints] == [
        ("building", "west"),
        ("trash bin", "east"),
    ]
    reading = read_description("Behind me, to the north, is a bin. A pole is ahead.")
    assert reading.heading == "south"
    assert [(h.class_name, h.relation) for h in reading.hints] == [
        ("trash bin", "south"),
        ("pole", "north"),
    ]
    reading = read_description("My back is to a wall, five metres behind me to the north.")
    assert reading.heading == "south"
    assert [(h.class_name, h.relation) for h in reading.hints] == [("wall", "south")]


def test_training_phrasings_are_their_own_and_read_back():
    """The training generator is seeded, shares no frame with the held-out one, writes
    groups, headings and body directions, and the reader (tuned on it) reads it back."""
    import numpy as np

    from text2pos.language import phrasing

    def frames(prefix):
        return {
            f
            for name, value in vars(phrasing).items()
            if name.startswith(prefix) and isinstance(value, tuple)
            for f in value
            if "{" in f
        }

    training, held_out = frames("_TRAINING"), frames("_") - frames("_TRAINING")
    assert training and held_out and not training & held_out
    assert phrasing._TRAINING_NAMES is not phrasing._NAMES
    rng = np.random.default_rng(0)
    right = {"all": 0, "hints": 0}
    grouped = headed = 0
    for _ in range(300):
        hints = [
            (str(rng.choice(CLASS_NAMES[1:])), str(rng.choice(COLOR_NAMES)), str(relation))
            for relation in rng.choice(["north", "east", "south", "west", "on-top"], 4)
        ]
        a = phrasing.training(hints, np.random.default_rng(len(right) + _))
        assert a == phrasing.training(hints, np.random.default_rng(len(right) + _))
        assert [h[0] for h in a.written] == [h[0] for h in hints]
        grouped += any(len(h) > 1 for h in a.hints)
        headed += a.heading is not None
        reading = read_description(a.text)
        counts = phrasing.reader_accuracy(a, reading)
        right["all"] += counts["all"]
        right["hints"] += counts["hints"]
    assert grouped > 20 and headed > 50
    assert right["all"] / right["hints"] > 0.99
    one_per_hint = phrasing.training(hints, rng, 0.0, 0.0, 0.0)
    assert one_per_hint.hints == [[w] for w in one_per_hint.written]


def test_reader_accuracy_counts_hints_not_read_as_wrong():
    from text2pos.language.phrasing import Phrased, reader_accuracy

    phrased = Phrased(
        ["There's a bin to my north.", "Blah."],
        [[("trash bin", None, "south")], [("pole", None, "west")]],
    )
    counts = reader_accuracy(phrased, read_description(phrased.text))
    assert counts == {"class": 1, "color": 1, "relation": 1, "all": 1, "hints": 2}


def test_held_out_colours_left_out_follow_the_share():
    import numpy as np

    from text2pos.config import EvaluateConfig
    from text2pos.language.phrasing import HELD_OUT_OMIT_COLOR, held_out

    assert EvaluateConfig().free_omit_color == HELD_OUT_OMIT_COLOR
    hints = [("lamp", "gray", "west"), ("pole", "black", "north")] * 200

    def said(share: float) -> float:
        written = held_out(hints, np.random.default_rng(0), share).written
        return np.mean([color is not None for _, color, _ in written])

    assert said(0.0) == 1.0
    assert said(1.0) == 0.0
    assert abs(said(HELD_OUT_OMIT_COLOR) - (1 - HELD_OUT_OMIT_COLOR)) < 0.04


@pytest.mark.parametrize(
    "text, expected",
    [
        # decimals and "approx." do not end a sentence
        ("A tree stands 6.7 m to the north.", [("vegetation", None, "south")]),
        ("A bin approx. 5 m east.", [("trash bin", None, "west")]),
        # compass letters: capitals anywhere, lower case after "just", "the", a distance...
        ("Sign NE, bus shelter N.", [("traffic sign", None, "south"), ("stop", None, "south")]),
        ("road rite N of me", [("road", None, "south")]),
        ("road is just n of me", [("road", None, "south")]),
        ("tall apt blocks to the s", [("building", None, "north")] * 2),
        ("2 poles like 4m e", [("pole", None, "west")] * 2),
        ("a bin nw", [("trash bin", None, "south")]),
        # ...but "n" for "and" is no direction
        ("a sign n a bin", [("traffic sign", None, None), ("trash bin", None, None)]),
        # shorthand and misspellings
        (
            "on the pavemnt, grey bldg to my east",
            [("sidewalk", None, "on-top"), ("building", "gray", "west")],
        ),
        ("trafic light just w", [("traffic light", None, "east")]),
        ("on the rd", [("road", None, "on-top")]),
        ("a carpark to my west", [("parking", None, "east")]),
        # "on east side", without "the"
        ("The road is on east side.", [("road", None, "west")]),
    ],
)
def test_hurried_and_report_writing(text, expected):
    assert read(text) == expected


def test_english_words_are_not_misspellings():
    from text2pos.language.reader import _misspelt

    for word in ("west", "edge", "lies", "sort", "round", "storeys", "starts", "hence", "area"):
        assert _misspelt(word) is None, word
    assert _misspelt("pavemnt") == "pavement" and _misspelt("sidewlk") == "sidewalk"
    assert _misspelt("pvmnt") == "pavement"  # the vowels left out


def test_spans_point_at_the_words_as_written():
    text = "on the pavemnt, big bldg NE"
    reading = read_description(text)
    assert [text[h.start : h.end] for h in reading.hints] == [h.text for h in reading.hints]
    assert [h.text for h in reading.hints] == ["pavemnt", "big bldg"]
    assert reading.hints[1].relation == "south"


def test_description_model_shares_per_class():
    """``people.fit``: per class the shares of named objects given a colour and a
    direction, each smoothed towards the overall share by ``PRIOR_WEIGHT`` objects."""
    from text2pos.language import people

    def seen(*objects):
        # every object recorded dull grey, as a scanner's camera records most
        return [
            {"object": i, "class": c, "nearest_m": m, "rgb": [120.0, 120.0, 110.0]}
            for i, c, m in objects
        ]

    items = [
        {
            "hints": [
                {"class": "building", "color": "gray", "relation": "north", "object": 1},
                {"class": "vegetation", "color": None, "relation": None, "object": 2},
            ],
            "perceived": seen((1, "building", 3.0), (2, "vegetation", 7.0), (3, "pole", 12)),
        },
        {
            "hints": [{"class": "building", "color": None, "relation": "on-top", "object": 1}],
            "perceived": seen((1, "building", 0.5), (2, "pole", 2.0)),
        },
    ]
    model = people.fit(items, ["dev.jsonl"])
    w = people.PRIOR_WEIGHT
    assert model.colour_said_overall == pytest.approx(1 / 3)
    assert model.direction_said_overall == pytest.approx(2 / 3)
    assert model.colour_share("building") == pytest.approx((1 + w / 3) / (2 + w))
    assert model.colour_share("vegetation") == pytest.approx((0 + w / 3) / (1 + w))
    assert model.direction_share("vegetation") == pytest.approx((0 + w * 2 / 3) / (1 + w))
    assert model.colour_share("lamp") == pytest.approx(1 / 3)  # never named: the overall
    assert model.named == {"building": 2, "vegetation": 1} and model.descriptions == 2
    # which objects are named, per band of distance (< 5, 5-10, >= 10 m)
    assert model.named_share_overall == pytest.approx([2 / 3, 1.0, 0.0])
    assert model.named_share["pole"] == pytest.approx(
        [(0 + w * 2 / 3) / (1 + w), 1.0, (0 + 0) / (1 + w)]
    )
    building = model.naming_share("building", np.array([1.0, 7.0]))
    assert building == pytest.approx([(2 + w * 2 / 3) / (2 + w), 1.0])
    assert model.objects_named == {"1": 0.5, "2": 0.5}
    assert {model.draw_count(np.random.default_rng(s)) for s in range(20)} == {1, 2}
    assert people.DescriptionModel.from_dict(model.to_dict()) == model
    with pytest.raises(InputError, match="format version"):
        people.DescriptionModel.from_dict({**model.to_dict(), "format_version": 99})
    tree = {"class": "tree", "color": None, "relation": None, "object": 1}
    with pytest.raises(InputError, match="unknown classes"):
        people.fit([{"hints": [tree], "perceived": seen((1, "tree", 1.0))}])
    with pytest.raises(InputError, match="no named objects"):
        people.fit([{"hints": [], "perceived": []}])
    with pytest.raises(InputError, match="what its writer saw"):
        people.fit([{k: v for k, v in items[0].items() if k != "perceived"}])


def test_description_model_names_colour_words_as_people_use_them():
    """Colour words mean what people use them for on the scanner's colours: the mean
    recorded colour of the objects given a phrase, an affine map from the tables' RGB for
    a phrase never seen, the dataset's own names as they are; and the confusion counts."""
    from text2pos.labels import COLOR_CENTERS_RGB, COLOR_NAMES
    from text2pos.language import people

    gray_green = COLOR_CENTERS_RGB[COLOR_NAMES.index("gray-green")].tolist()
    bright = COLOR_CENTERS_RGB[COLOR_NAMES.index("bright-gray")].tolist()
    said = [("red", gray_green), ("brick red", gray_green), ("reddish", gray_green)]
    said += [("white", bright), ("cream", bright), ("grey", bright)]
    items = [
        {
            "hints": [
                {
                    "class": "building",
                    "color": "x",
                    "colour_words": w,
                    "relation": None,
                    "object": 1,
                }
            ],
            "perceived": [{"object": 1, "class": "building", "nearest_m": 2.0, "rgb": rgb}],
        }
        for w, rgb in said
    ]
    model = people.fit(items)
    # "red", "reddish" are one phrase; brick is no colour word (a wall's material)
    assert model.colour_words["red"] == pytest.approx([*gray_green, 2])
    assert model.color_name(None, ["red"]) == "gray-green"  # the tables: a red
    assert model.color_name(None, ["cream"]) == "bright-gray"
    assert model.color_name(None, ["gray"]) == "gray"  # its own name, whatever was seen
    assert model.color_name("dark", ["gray"]) == "dark-gray"
    unseen = model.color_name(None, ["ivory"])  # by the affine map of the tables' RGB
    assert unseen in COLOR_NAMES
    assert model.colour_confusion["gray-green"] == {"gray-green": 2}
    assert model.colour_confusion["bright-gray"] == {"bright-gray": 2, "gray": 1}
    assert people.DescriptionModel.from_dict(model.to_dict()) == model
    # too few colours said: the tables' RGB as they are
    few = people.fit(items[:2])
    assert few.colour_words == {}
    assert [few.color_name(None, [w]) for w in ("red", "ivory")] == [
        color_of(None, [w]) for w in ("red", "ivory")
    ]


def test_shipped_description_model_is_the_development_batches():
    """The model training draws from is fitted on development batches only, and is the fit
    of the files it names (``benchmarks/writers.py model`` was run after they changed)."""
    import json
    from pathlib import Path

    from text2pos.language import people

    shipped = people.load()
    root = Path(__file__).parents[1]
    batches = json.loads((root / "benchmarks/data/writers/batches.json").read_text())["batches"]
    development = {name for name, b in batches.items() if b["development"]}
    assert all(b["first_read"] for n, b in batches.items() if b["development"] and "_test_" in n)
    assert {Path(f).stem for f in shipped.files} == development
    items = [
        json.loads(line)
        for f in shipped.files
        for line in (root / f).read_text().splitlines()
        if line.strip()
    ]
    assert people.fit(items, shipped.files) == shipped
    # what the writers showed: most buildings get a colour, almost no tree or road
    assert shipped.colour_share("building") > 0.6
    assert max(shipped.colour_share(c) for c in ("vegetation", "road", "lamp")) < 0.05


def test_collected_batches_name_colours_as_the_shipped_model(monkeypatch):
    """A perfect reader's colour of every collected hint is the shipped model's name for its
    colour words (``benchmarks/writers.py recolour`` was run after ``model``), so that the
    reader is scored against the names it would give."""
    import json
    from pathlib import Path

    root = Path(__file__).parents[1]
    monkeypatch.syspath_prepend(str(root / "benchmarks"))
    from writers import perfect_colour

    batches = (root / "benchmarks/data/writers").glob("kitti360_*.jsonl")
    for f in sorted(f for f in batches if not f.name.endswith(".answers.jsonl")):
        for line in f.read_text().splitlines():
            for h in json.loads(line)["hints"]:
                assert h["color"] == perfect_colour(h["colour_words"]), (f.name, h["text"])


@pytest.mark.parametrize(
    "text, kept, left_out",
    [
        ("I'm not in the road, the road is 10 m north of me.", [("road", "south")], "road"),
        ("There are no trees here, but a bin is to my east.", [("trash bin", "west")], "trees"),
        ("I can't see any lamps. A pole stands north of me.", [("pole", "south")], "lamps"),
        ("There isn't a bench, only a grey lamp post to my west.", [("lamp", "east")], None),
        ("The sign is south of me, not far from the bin.", None, None),
        ("No, I'm at the bus stop.", [("stop", "on-top")], None),
        ("I'm on the pavement, north of nothing.", [("sidewalk", "on-top")], None),
    ],
)
def test_negated_mentions_are_left_out(text, kept, left_out):
    """A mention that a negation governs is left out with a warning; a negation of
    something else ("not far from the bin") keeps the mention."""
    reading = read_description(text)
    said = [(h.class_name, h.relation) for h in reading.hints]
    if kept is not None:
        assert said == kept
    else:
        assert [c for c, _ in said] == ["traffic sign", "trash bin"]
    notes = [w for w in reading.warnings if "not to be there" in w]
    assert notes == ([f"{left_out!r} left out: said not to be there"] if left_out else [])


def test_a_description_of_only_what_is_not_there_is_refused():
    with pytest.raises(InputError, match="said not to be there: 'trees'"):
        read_description("There are no trees.")

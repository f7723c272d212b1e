import numpy as np

from text2pos.dataset.descriptions import DIRECTIONS, direction, hint_text, query_locations, select
from text2pos.labels import CLASS_INDEX, COLOR_CENTERS_RGB, COLOR_NAMES, color_name


def words(offsets):
    return [DIRECTIONS[i] for i in direction(np.asarray(offsets, float), 1.5)]


def test_directions():
    # offset = pose - closest point of the object: pose east of the object means dx > 0
    assert words([[5, 0], [-5, 0], [0, 5], [0, -5]]) == ["east", "west", "north", "south"]
    assert words([[1.0, 1.0], [0.0, 0.0], [1.49, 0.0]]) == ["on-top"] * 3
    assert words([[1.5, 0.0]]) == ["east"]
    assert words([[3, 3], [-3, 3], [2, 3]]) == ["east", "west", "north"]  # |dx| >= |dy|: east/west


def test_colour_names_are_distinct_and_nearest():
    assert len(set(COLOR_NAMES)) == len(COLOR_NAMES) == 8
    assert list(color_name(COLOR_CENTERS_RGB)) == list(COLOR_NAMES)
    assert color_name(np.array([110.0, 113.0, 104.0])) == "dark-gray"
    assert color_name(np.array([136.0, 137.0, 126.0])) == "gray"
    assert color_name(np.array([0.0, 0.0, 0.0])) == "black"
    assert color_name(np.array([255.0, 255.0, 255.0])) == "bright-gray"


def test_hint_text():
    text = hint_text(
        DIRECTIONS.index("west"), COLOR_NAMES.index("dark-green"), CLASS_INDEX["vegetation"]
    )
    assert text == "The pose is west of a dark-green vegetation."


def test_strategies():
    # candidates sorted by distance: directions and classes of each
    dirs = np.array([1, 1, 1, 2, 1, 3, 4, 1])
    classes = np.array([5, 5, 6, 6, 5, 7, 5, 8])
    assert select(dirs, classes, "closest", 4) == (0, 1, 2, 3)
    # round-robin over directions 1, 2, 3, 4: closest of each first
    assert select(dirs, classes, "directions", 4) == (0, 3, 5, 6)
    assert select(dirs, classes, "directions", 6) == (0, 1, 2, 3, 5, 6)
    # classes 5, 6, 7, 8 first
    assert select(dirs, classes, "classes", 4) == (0, 2, 5, 7)
    assert select(dirs, classes, "classes", 5) == (0, 1, 2, 5, 7)


def test_query_locations_every_10m():
    trajectory = np.column_stack([np.arange(0, 101.0), np.zeros(101)])
    locations = query_locations(trajectory, 10.0)
    np.testing.assert_allclose(locations[:, 0], np.arange(0, 101.0, 10.0))

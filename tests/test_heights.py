import math

import pytest

from geo.city.heights import HeightError, HeightRules, parse_count, parse_length, vertical_extent


@pytest.mark.parametrize(
    ("text", "metres"),
    [
        ("12", 12.0),
        ("12 m", 12.0),
        ("12m", 12.0),
        ("12.5 metres", 12.5),
        ("12,5", 12.5),
        ("40'", 40 * 0.3048),
        ("40 ft", 40 * 0.3048),
        ("7'4\"", 7 * 0.3048 + 4 * 0.0254),
        (" 3 ", 3.0),
        (15, 15.0),
        (15.25, 15.25),
    ],
)
def test_lengths_in_the_forms_real_files_use(text: object, metres: float) -> None:
    assert parse_length(text) == pytest.approx(metres)


@pytest.mark.parametrize("value", [None, "", "  "])
def test_absent_lengths_are_none(value: object) -> None:
    assert parse_length(value) is None


@pytest.mark.parametrize("value", ["tall", "12 stories", True, [12], "nan", float("inf")])
def test_unreadable_lengths_raise(value: object) -> None:
    with pytest.raises(HeightError):
        parse_length(value)


def test_height_beats_levels_and_levels_beat_default() -> None:
    rules = HeightRules(meters_per_level=3.5, default_height=7.0)
    assert vertical_extent({"height": "20 m", "building:levels": "3"}, rules).top == 20.0
    levels = vertical_extent({"building:levels": "4"}, rules)
    assert (levels.top, levels.source) == (14.0, "levels")
    assert vertical_extent({"num_floors": 2}, rules).top == 7.0
    default = vertical_extent({"name": "no tags"}, rules)
    assert (default.top, default.source) == (7.0, "default")


def test_min_height_and_min_level_lift_the_bottom() -> None:
    rules = HeightRules()
    assert vertical_extent({"height": 20, "min_height": "5"}, rules).bottom == 5.0
    assert vertical_extent({"building:levels": 6, "building:min_level": 2}, rules).bottom == 6.0


@pytest.mark.parametrize(
    "props", [{"height": 0}, {"height": -3}, {"height": 10, "min_height": 10}, {"height": 5, "min_height": -1}]
)
def test_empty_or_negative_extents_are_rejected(props: dict) -> None:
    with pytest.raises(HeightError):
        vertical_extent(props, HeightRules())


def test_float_noise_is_kept_as_given() -> None:
    assert math.isclose(vertical_extent({"height": 5.476737976074219}, HeightRules()).top, 5.476737976074219)


@pytest.mark.parametrize(
    ("value", "metres"), [("12;15 m", 15.0), ("15 m;12", 15.0), ("40';10", 12.192), ("12;", 12.0), (" 9 ; 11 ", 11.0)]
)
def test_multi_valued_lengths_give_the_largest(value: str, metres: float) -> None:
    assert parse_length(value) == pytest.approx(metres)


def test_multi_valued_levels_give_the_tallest_top_and_the_lowest_bottom() -> None:
    rules = HeightRules(meters_per_level=3.0)
    extent = vertical_extent({"building:levels": "2;4;11", "building:min_level": "1;0"}, rules)
    assert (extent.top, extent.bottom, extent.source) == (33.0, 0.0, "levels")
    assert extent.multi_valued == ("building:levels", "building:min_level")
    lifted = vertical_extent({"height": "12;15 m", "min_height": "3;5"}, rules)
    assert (lifted.top, lifted.bottom, lifted.multi_valued) == (15.0, 3.0, ("height", "min_height"))
    assert vertical_extent({"height": "12", "building:levels": "2;4"}, rules).multi_valued == ()  # levels not read
    assert parse_count("2;4;11") == 11.0


@pytest.mark.parametrize(
    ("props", "words"),
    [
        ({"height": "12;tall"}, ["height '12;tall'", "'tall' is not a length"]),
        ({"building:levels": "-1"}, ["building:levels", "'-1'"]),
        ({"building:levels": "2;-1"}, ["building:levels", "'2;-1'"]),
        ({"num_floors": [3]}, ["num_floors", "[3]"]),
        ({"height": 0}, ["height", "0 m", "not above the ground"]),
        ({"height": 10, "min_height": 10}, ["min_height", "10 m", "top 10 m"]),
        ({"height": 10, "min_height": "-2"}, ["min_height", "-2 m", "below the ground"]),
        ({"height": 9, "building:min_level": "3"}, ["building:min_level", "'3'", "9 m", "top 9 m"]),
    ],
)
def test_rejections_name_the_tag_and_its_value(props: dict, words: list[str]) -> None:
    with pytest.raises(HeightError) as caught:
        vertical_extent(props, HeightRules())
    for word in words:
        assert word in str(caught.value)

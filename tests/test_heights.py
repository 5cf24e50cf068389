import math

import pytest

from geo.heights import HeightError, HeightRules, parse_length, vertical_extent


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

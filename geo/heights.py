"""Building heights from the tags that OSM, Overture and other sources use.

Conventions (OSM wiki Key:height, Key:building:levels; Overture building schema):
``height`` is ground to top in metres unless a unit says otherwise; ``min_height``
lifts a part off the ground; levels count floors above ground, so a height from
levels is ``levels * metres_per_level``. OSM also has multi-valued tags ("2;4;11",
"12;15 m", one value per part of the building): a top is read as the largest value
and a bottom as the smallest, so that the obstacle is never smaller than the data allows.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

FOOT = 0.3048
INCH = 0.0254

_NUMBER = r"[-+]?\d+(?:[.,]\d+)?"
_METRES = re.compile(rf"^({_NUMBER})\s*(m|meters?|metres?)?$", re.IGNORECASE)
_FEET = re.compile(rf"^({_NUMBER})\s*(?:'|ft|feet|foot)$", re.IGNORECASE)
_FEET_INCHES = re.compile(rf"^({_NUMBER})\s*'\s*({_NUMBER})\s*(?:\"|in|'')$", re.IGNORECASE)


class HeightError(ValueError):
    """A height tag that is present but cannot be read as a length."""


def parse_length(value: Any) -> float | None:
    """Read a length in metres from a number or a string such as "12", "12 m", "12,5", "40'", "7'4\"".

    Returns None when the value is absent (None or empty); raises HeightError when it
    is present but unreadable, so that a bad tag is reported rather than guessed. A
    multi-valued string ("12;15 m") gives its largest value.
    """
    values = _lengths(value)
    return None if values is None else max(values)


def parse_count(value: Any) -> float | None:
    """Read a floor count (number or numeric string such as "15"; "2;4;11" gives 11); None when absent."""
    values = _counts(value)
    return None if values is None else max(values)


def _lengths(value: Any) -> tuple[float, ...] | None:
    if isinstance(value, str):
        return _values(value, _length_text)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (_finite_length(float(value), value),)
    if value is None:
        return None
    raise HeightError(f"{value!r} is not a length")


def _counts(value: Any) -> tuple[float, ...] | None:
    if isinstance(value, str):
        return _values(value, _count)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (_count(value, value),)
    if value is None:
        return None
    raise HeightError(f"{value!r} is not a number of levels")


def _values(value: str, parse: Callable[[str, str], float]) -> tuple[float, ...] | None:
    """The values of a possibly multi-valued OSM tag; empty parts ("2;") are ignored."""
    if ";" not in value:  # nearly always: one value
        text = value.strip()
        return (parse(text, value),) if text else None
    values = tuple(parse(part, value) for part in map(str.strip, value.split(";")) if part)
    return values or None


def _length_text(text: str, value: str) -> float:
    try:
        return _finite_length(_parse_length_text(text), value)
    except HeightError as exc:
        if text == value.strip():
            raise
        raise HeightError(f"{value!r}: {exc}") from None  # which part of a multi-valued tag


def _finite_length(result: float, value: Any) -> float:
    if not math.isfinite(result):
        raise HeightError(f"{value!r} is not a finite length")
    return result


def _count(text: str | float, value: Any) -> float:
    try:
        result = float(text.replace(",", ".")) if isinstance(text, str) else float(text)
    except ValueError:
        raise HeightError(f"{value!r} is not a number of levels") from None
    if not math.isfinite(result) or result < 0:
        raise HeightError(f"{value!r} is not a number of levels")
    return result


def _parse_length_text(text: str) -> float:
    def number(s: str) -> float:
        return float(s.replace(",", "."))

    if m := _METRES.match(text):
        return number(m.group(1))
    if m := _FEET.match(text):
        return number(m.group(1)) * FOOT
    if m := _FEET_INCHES.match(text):
        return number(m.group(1)) * FOOT + number(m.group(2)) * INCH
    raise HeightError(f"{text!r} is not a length (expected e.g. '12', '12 m', '40\\'', '7\\'4\"')")


@dataclass(frozen=True)
class HeightRules:
    """How to turn tags into a vertical extent when no metric height is given."""

    meters_per_level: float = 3.0
    default_height: float = 10.0


@dataclass(frozen=True)
class VerticalExtent:
    bottom: float  # metres above the building's ground
    top: float
    source: str  # which tag the top came from: "height", "levels" or "default"
    multi_valued: tuple[str, ...] = ()  # the tags read that held several values ("2;4;11")


def vertical_extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent:
    """Bottom and top of a building (or building part) above its ground, from its properties.

    Raises HeightError, naming the tag and its value, for unreadable tags or an empty
    extent (top not above bottom).
    """
    multi: list[str] = []
    source = "height"
    _, top = _first(props, ("height",), _lengths, max, multi)
    if top is None:
        _, levels = _first(props, ("building:levels", "num_floors"), _counts, max, multi)
        if levels is not None and levels > 0:
            top, source = levels * rules.meters_per_level, "levels"
        else:
            top, source = rules.default_height, "default"

    bottom_tag, bottom = _first(props, ("min_height",), _lengths, min, multi)
    if bottom is None:
        bottom_tag, min_level = _first(props, ("building:min_level", "min_floor"), _counts, min, multi)
        bottom = min_level * rules.meters_per_level if min_level else 0.0

    if top <= 0:
        raise HeightError(f"height {top:g} m is not above the ground")
    if bottom < 0:
        raise HeightError(f"min_height {bottom:g} m is below the ground")
    if bottom >= top:
        if bottom_tag is None or bottom_tag == "min_height":
            raise HeightError(f"min_height {bottom:g} m is not below the top {top:g} m")
        raise HeightError(f"{bottom_tag} {props[bottom_tag]!r} ({bottom:g} m) is not below the top {top:g} m")
    return VerticalExtent(bottom=bottom, top=top, source=source, multi_valued=tuple(multi))


def _first(
    props: Mapping[str, Any],
    tags: tuple[str, ...],
    read: Callable[[Any], tuple[float, ...] | None],
    choose: Callable[[tuple[float, ...]], float],
    multi: list[str],
) -> tuple[str, float] | tuple[None, None]:
    """The first of ``tags`` with a value, and that value; a bad one is reported with the tag's name.

    A tag with several values gives ``choose`` of them and is noted in ``multi``.
    """
    for tag in tags:
        value = props.get(tag)
        if value is None:
            continue
        try:
            values = read(value)
        except HeightError as exc:
            raise HeightError(f"{tag} {exc}") from None
        if values is not None:
            if len(values) > 1:
                multi.append(tag)
            return tag, choose(values)
    return None, None

"""Building heights from the tags that OSM, Overture and other sources use.

Conventions (OSM wiki Key:height, Key:building:levels; Overture building schema):
``height`` is ground to top in metres unless a unit says otherwise, roof included; ``min_height``
lifts a part off the ground; levels (OSM ``building:levels``, Overture ``num_floors``) count
floors above ground below the roof, so a height from levels is ``levels * metres_per_level``
plus the roof's own height (``roof_height``, OSM ``roof:height``) when given; a bottom from
levels (``building:min_level``, Overture ``min_floor``) is ``min_level * metres_per_level``.
OSM also has multi-valued tags ("2;4;11", "12;15 m", one value per part of the building): a top
is read as the largest value and a bottom as the smallest, so that the obstacle is never smaller than the data allows.
"""

from __future__ import annotations

import contextlib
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


TOP_TAGS = ("height",)
LEVEL_TAGS = ("building:levels", "num_floors")
BOTTOM_TAGS = ("min_height", "building:min_level", "min_floor")
ROOF_TAGS = ("roof_height", "roof:height")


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
    source: str  # which tag the top came from: "height", "levels", "default"; "unreadable" (see resolve_unreadable)
    multi_valued: tuple[str, ...] = ()  # the tags read that held several values ("2;4;11")


def vertical_extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent:
    """Bottom and top of a building (or building part) above its ground, from its properties.

    Raises HeightError, naming the tag and its value, for unreadable tags or an empty
    extent (top not above bottom). The loader does not reject on that: see ``read_extent``.
    """
    extent = read_extent(props, rules)
    if isinstance(extent, UnreadableExtent):
        raise HeightError(extent.reason)
    return extent


@dataclass(frozen=True)
class UnreadableExtent:
    """A building whose vertical extent cannot be read from its tags: why, and what of it could be."""

    reason: str  # the first thing wrong, naming the tag and its value
    top: float | None  # the top when it could be read (only the bottom could not), else None
    source: str  # where that top came from ("height", "levels", "default"); "unreadable" when it is None
    least_top: float  # what its own readable tags say its top reaches at least (0 if nothing)
    least_why: str = ""  # which tags say so, in words
    multi_valued: tuple[str, ...] = ()


def read_extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent | UnreadableExtent:
    """The building's vertical extent, or what is wrong with its tags and what of them could be read.

    The reasons are checked in this order, the first one found is given: an unreadable
    ``height``, levels, ``min_height``, min level tag; a top not above the ground; a bottom
    below it; a bottom not below the top.
    """
    quick = _plain_height(props)
    if quick is not None:
        return quick
    errors: list[str] = []
    multi: list[str] = []
    least: list[tuple[float, str]] = [(0.0, "")]  # what its readable tags say its top reaches at least, and why

    def attempt(
        tags: tuple[str, ...],
        read: Callable[[Any], tuple[float, ...] | None],
        choose: Callable[[tuple[float, ...]], float],
        into: list[str],
    ) -> tuple[str, float] | tuple[None, None]:
        try:
            return _first(props, tags, read, choose, into)
        except HeightError as exc:
            errors.append(str(exc))
            return None, None

    source = "height"
    _, top = attempt(TOP_TAGS, _lengths, max, multi)
    if top is None and not errors:  # no height: the levels give the top, else the default; the roof on top
        _, levels = attempt(LEVEL_TAGS, _counts, max, multi)
        if levels is not None and levels > 0:
            top, source = levels * rules.meters_per_level, "levels"
        elif not errors:
            top, source = rules.default_height, "default"  # no tag, or 0 levels
        before_roof = len(errors)
        # most buildings have no roof tag: the membership test spares them a lookup of each tag
        has_roof = any(tag in props for tag in ROOF_TAGS)
        _, roof = attempt(ROOF_TAGS, _lengths, max, multi) if has_roof else (None, None)
        if top is not None and len(errors) > before_roof:  # a roof of unknown height: the top is unknown too
            least.append((top, f"its {source} ({top:g} m) under a roof of unreadable height"))
            top = None
        elif top is not None and roof is not None and roof > 0:
            top += roof
    elif top is None or top <= 0:  # a bad height: what the levels say is only a least top
        with contextlib.suppress(HeightError):
            levels = _first(props, LEVEL_TAGS, _counts, max, [])[1]
            if levels:
                least.append((levels * rules.meters_per_level, f"its {levels:g} levels x {rules.meters_per_level:g} m"))

    read_so_far = len(errors)
    bottom_tag, bottom = attempt(BOTTOM_TAGS[:1], _lengths, min, multi)
    if bottom is None and len(errors) == read_so_far:
        bottom_tag, min_level = attempt(BOTTOM_TAGS[1:], _counts, min, multi)
        if len(errors) == read_so_far:
            bottom = min_level * rules.meters_per_level if min_level else 0.0

    if top is not None and top <= 0:
        errors.append(f"height {top:g} m is not above the ground")
        top = None
    if bottom is not None and bottom < 0:
        errors.append(f"min_height {bottom:g} m is below the ground")
        bottom = None
    if top is not None and bottom is not None and bottom >= top:
        if bottom_tag is None or bottom_tag == "min_height":
            errors.append(f"min_height {bottom:g} m is not below the top {top:g} m")
        else:
            errors.append(f"{bottom_tag} {props[bottom_tag]!r} ({bottom:g} m) is not below the top {top:g} m")
        least.append((top, f"its own top {top:g} m"))  # the tags contradict each other: which one is wrong?
        top = None
    if not errors and top is not None and bottom is not None:
        return VerticalExtent(bottom=bottom, top=top, source=source, multi_valued=tuple(multi))
    if bottom is not None and bottom > 0:  # a part lifted this high stands at least the default height above that
        least.append((bottom + rules.default_height, f"its bottom {bottom:g} m plus the default height"))
    return UnreadableExtent(
        reason=errors[0],
        top=top,
        source=source if top is not None else "unreadable",
        least_top=max(least)[0],
        least_why=max(least)[1],
        multi_valued=tuple(multi),
    )


def _plain_height(props: Mapping[str, Any]) -> VerticalExtent | None:
    """The most common building, quickly: one positive ``height`` (a number, or text with one value) and no
    bottom tag, so nothing else is read. None for anything else, which ``read_extent`` reads in full."""
    value = props.get("height")
    if value is None or any(tag in props for tag in BOTTOM_TAGS):
        return None
    if type(value) is float or type(value) is int:
        top = float(value)
    elif type(value) is str and ";" not in value:
        try:
            top = _parse_length_text(value.strip())
        except HeightError:
            return None
    else:
        return None
    return VerticalExtent(bottom=0.0, top=top, source="height") if 0.0 < top < math.inf else None


def conservative_top(tallest: float | None, rules: HeightRules) -> float:
    """The top taken for a building whose height cannot be read, given the tallest readable top in its file.

    As tall as the tallest readable building in the file, never lower than the default height,
    and the default height when no height in the file can be read. Why: flying over a building
    whose height only a guess permits is a gamble; the tallest in the file is what the data
    itself says a building here can be.
    """
    return rules.default_height if tallest is None else max(tallest, rules.default_height)


def resolve_unreadable(
    extent: UnreadableExtent, tallest: float | None, rules: HeightRules
) -> tuple[VerticalExtent, str]:
    """The extent a building with unreadable tags is kept at, and a sentence saying why and what was taken.

    It stands on the ground (whatever lift its tags give: with its extent unknown, so is its
    shape). Its top is its own when that could be read (only the bottom could not), else
    ``conservative_top`` or, if higher, what its own readable tags say it reaches at least.
    """
    if extent.top is not None:
        kept = VerticalExtent(bottom=0.0, top=extent.top, source=extent.source, multi_valued=extent.multi_valued)
        return kept, f"{extent.reason}; bottom taken as the ground, top {extent.top:g} m as given"
    top = conservative_top(tallest, rules)
    if extent.least_top > top:
        top, why = extent.least_top, extent.least_why
    elif tallest is None:
        why = "the default height (no height in the file can be read)"
    elif tallest < rules.default_height:
        why = f"the default height (the tallest in the file is {tallest:.1f} m)"
    else:
        why = "the tallest in the file"
    kept = VerticalExtent(bottom=0.0, top=top, source="unreadable", multi_valued=extent.multi_valued)
    return kept, f"{extent.reason}; taken as {top:.1f} m, {why}"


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

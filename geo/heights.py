"""Building heights from the tags that OSM, Overture and other sources use.

Conventions (OSM wiki Key:height, Key:building:levels; Overture building schema):
``height`` is ground to top in metres unless a unit says otherwise; ``min_height``
lifts a part off the ground; levels count floors above ground, so a height from
levels is ``levels * metres_per_level``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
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
    is present but unreadable, so that a bad tag is reported rather than guessed.
    """
    if value is None:
        return None
    if isinstance(value, bool):
        raise HeightError(f"{value!r} is not a length")
    if isinstance(value, (int, float)):
        result = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if not text:
            return None
        result = _parse_length_text(text)
    else:
        raise HeightError(f"{value!r} is not a length")
    if not math.isfinite(result):
        raise HeightError(f"{value!r} is not a finite length")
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


def parse_count(value: Any) -> float | None:
    """Read a floor count (number or numeric string such as "15"); None when absent."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, bool):
        raise HeightError(f"{value!r} is not a number of levels")
    try:
        result = float(str(value).strip().replace(",", ".")) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise HeightError(f"{value!r} is not a number of levels") from None
    if not math.isfinite(result) or result < 0:
        raise HeightError(f"{value!r} is not a number of levels")
    return result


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


def vertical_extent(props: Mapping[str, Any], rules: HeightRules) -> VerticalExtent:
    """Bottom and top of a building (or building part) above its ground, from its properties.

    Raises HeightError for unreadable tags or an empty extent (top not above bottom).
    """
    top = parse_length(props.get("height"))
    source = "height"
    if top is None:
        levels = parse_count(props.get("building:levels"))
        if levels is None:
            levels = parse_count(props.get("num_floors"))
        if levels is not None and levels > 0:
            top, source = levels * rules.meters_per_level, "levels"
        else:
            top, source = rules.default_height, "default"

    bottom = parse_length(props.get("min_height"))
    if bottom is None:
        min_level = parse_count(props.get("building:min_level"))
        if min_level is None:
            min_level = parse_count(props.get("min_floor"))
        bottom = min_level * rules.meters_per_level if min_level else 0.0

    if top <= 0:
        raise HeightError(f"height {top:g} m is not above the ground")
    if bottom < 0:
        raise HeightError(f"min_height {bottom:g} m is below the ground")
    if bottom >= top:
        raise HeightError(f"min_height {bottom:g} m is not below the top {top:g} m")
    return VerticalExtent(bottom=bottom, top=top, source=source)

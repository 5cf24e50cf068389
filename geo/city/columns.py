"""The properties missionplan reads from a city's features, and turning columns into per-feature rows.

The columnar formats (GeoParquet, GeoPackage, FlatGeobuf, Shapefile) are asked for these columns
only; each feature then gets the same kind of property mapping a GeoJSON feature has, with a
missing value (null, NaN) absent, so that every format goes through the same height rules.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from geo.city.heights import BOTTOM_TAGS, LEVEL_TAGS, ROOF_TAGS, TOP_TAGS

NAME_COLUMNS = ("name", "id", "@id", "names")
KIND_COLUMNS = ("building", "building:part", "building_id", "type", "is_underground", "location")
END_POINT_COLUMNS = ("role", "alt", "altitude")
READ_COLUMNS = frozenset(
    (*TOP_TAGS, *LEVEL_TAGS, *BOTTOM_TAGS, *ROOF_TAGS, *NAME_COLUMNS, *KIND_COLUMNS, *END_POINT_COLUMNS)
)


def rows_of(columns: Mapping[str, Sequence[Any]], n: int) -> list[dict[str, Any]]:
    """One property mapping per feature from equal-length columns; nulls and NaNs left out."""
    lists = {name: _python(values) for name, values in columns.items()}
    rows: list[dict[str, Any]] = [{} for _ in range(n)]
    for name, values in lists.items():
        for row, value in zip(rows, values, strict=True):
            if value is not None and not (isinstance(value, float) and math.isnan(value)):
                row[name] = value
    return rows


def _python(values: Any) -> list[Any]:
    """A column's values as Python objects (numpy and Arrow scalars are not what the height rules read)."""
    if hasattr(values, "to_pylist"):
        return list(values.to_pylist())
    if hasattr(values, "tolist"):
        return list(values.tolist())
    return list(values)

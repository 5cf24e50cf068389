"""What a city file gives the planner, whatever its format: buildings, the area the data covers, the
mission's end points if the file names them, and a report of every feature that was not used as given."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.frame import LocalFrame

LonLatBox = tuple[float, float, float, float]  # lon_min, lat_min, lon_max, lat_max


def declared_box(value: Any) -> LonLatBox | None:
    """A box a file declares (GeoJSON's ``bbox``, GeoParquet's, GDAL's layer extent): 4 numbers, or 6 with
    heights (min x, y, z, max x, y, z); None unless every one is a finite number."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) not in (4, 6):
        return None
    try:
        numbers = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in numbers):
        return None
    half = len(numbers) // 2
    return numbers[0], numbers[1], numbers[half], numbers[half + 1]


@dataclass(frozen=True)
class EndPoint:
    """A start or goal given in the file: lon/lat degrees, altitude above home if given."""

    lat: float
    lon: float
    alt: float | None
    feature_index: int


@dataclass
class LoadReport:
    features: int = 0  # what the file holds
    buildings: int = 0
    skipped_non_polygon: int = 0
    rejected: list[tuple[int, str]] = field(default_factory=list)
    repaired: list[tuple[int, str]] = field(default_factory=list)
    # buildings kept although their height tags cannot be read: (feature, why and what was taken, top, bottom)
    height_unreadable: list[tuple[int, str, float, float]] = field(default_factory=list)
    # GeometryCollection members that are not polygons, left out of the building's footprint
    ignored_members: list[tuple[int, str]] = field(default_factory=list)
    height_sources: dict[str, int] = field(default_factory=dict)
    # buildings with a tag holding several values ("2;4;11"), read as their tallest; the first few as examples
    multi_valued: int = 0
    multi_valued_examples: list[tuple[int, str]] = field(default_factory=list)
    file_format: str = "GeoJSON"
    # with a region: the box read (lon/lat) and how many features the reader looked at in it
    region: LonLatBox | None = None
    read: int = 0
    # outlines drawn by their building parts instead: (outline feature, parts used, what of the outline is left)
    parts_used: list[tuple[int, int, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what the reader did that the user should know (reprojected)
    read_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": self.file_format,
            "features": self.features,
            "read": self.read,
            "region": None if self.region is None else list(self.region),  # exact: `show` reads the same box again
            "buildings": self.buildings,
            "skipped_non_polygon": self.skipped_non_polygon,
            "rejected": [{"feature": i, "reason": r} for i, r in self.rejected],
            "repaired": [{"feature": i, "reason": r} for i, r in self.repaired],
            "height_unreadable": [
                {"feature": i, "reason": r, "height_m": top, "bottom_m": bottom}
                for i, r, top, bottom in self.height_unreadable
            ],
            "ignored_members": [{"feature": i, "reason": r} for i, r in self.ignored_members],
            "height_sources": dict(self.height_sources),
            "multi_valued": self.multi_valued,
            "multi_valued_examples": [{"feature": i, "tags": t} for i, t in self.multi_valued_examples],
            "parts_used": [{"feature": i, "parts": n, "outline_left": what} for i, n, what in self.parts_used],
            "notes": list(self.notes),
            "read_s": round(self.read_s, 6),
        }


@dataclass
class Buildings:
    """Footprints (shapely, in the coordinates they were given in) with bottoms and tops in metres."""

    footprints: npt.NDArray[np.object_]
    bottoms: npt.NDArray[np.float64]
    tops: npt.NDArray[np.float64]
    feature_index: npt.NDArray[np.int64]
    names: list[str | None]

    def __len__(self) -> int:
        return len(self.footprints)

    def projected(self, frame: LocalFrame) -> Buildings:
        """The same buildings with footprints in the frame's east/north metres."""
        return Buildings(
            footprints=shapely.transform(self.footprints, frame.transform_coords),
            bottoms=self.bottoms,
            tops=self.tops,
            feature_index=self.feature_index,
            names=self.names,
        )

    def subset(self, index: npt.ArrayLike) -> Buildings:
        """The buildings at ``index`` (positions into these), in that order, as plain Buildings."""
        idx = np.asarray(index, np.int64)
        return Buildings(
            footprints=self.footprints[idx],
            bottoms=self.bottoms[idx],
            tops=self.tops[idx],
            feature_index=self.feature_index[idx],
            names=[self.names[int(i)] for i in idx],
        )

    def describe(self, i: int) -> str:
        name = self.names[i]
        label = f"building #{int(self.feature_index[i])}"
        return f"{label} ({name})" if name else label


@dataclass
class City:
    buildings: Buildings  # lon/lat footprints
    bbox: LonLatBox  # covered by the data: the whole file's, also when only a region of it was read
    start: EndPoint | None
    goal: EndPoint | None
    report: LoadReport
    source: str

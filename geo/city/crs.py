"""Footprints in another CRS than WGS 84 lon/lat are reprojected on reading, and the report says so."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.city.model import LonLatBox

_LONLAT_NAMES = frozenset(("OGC:CRS84", "EPSG:4326", "CRS84", "OGC:84"))


def is_lonlat(crs: Any) -> bool:
    """Whether ``crs`` (anything pyproj reads, or PROJJSON text; None: unstated) is WGS 84 longitude/latitude."""
    if crs is None or crs == "" or (isinstance(crs, str) and crs.upper() in _LONLAT_NAMES):
        return True  # the usual names, without the cost of importing pyproj
    from pyproj import CRS

    parsed = CRS.from_user_input(crs)
    return bool(parsed.is_geographic and parsed.equals(CRS.from_epsg(4326), ignore_axis_order=True))


def crs_name(crs: Any) -> str:
    from pyproj import CRS

    parsed = CRS.from_user_input(crs)
    code = parsed.to_authority()
    return f"{code[0]}:{code[1]} ({parsed.name})" if code else parsed.name


def to_lonlat(geoms: npt.NDArray[np.object_], crs: Any) -> npt.NDArray[np.object_]:
    """The geometries from ``crs`` to lon/lat degrees."""
    from pyproj import Transformer

    transformer = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    moved: npt.NDArray[np.object_] = shapely.transform(
        geoms, lambda xy: np.column_stack(transformer.transform(xy[:, 0], xy[:, 1]))
    )
    return moved


def box_in(box: LonLatBox, crs: Any) -> tuple[float, float, float, float]:
    """A lon/lat box in ``crs``'s coordinates (enlarged to hold the box's curved edges)."""
    return _transform_box(box, "EPSG:4326", crs)


def box_to_lonlat(box: tuple[float, float, float, float], crs: Any) -> LonLatBox:
    """A box in ``crs``'s coordinates as lon/lat (enlarged to hold its curved edges)."""
    return _transform_box(box, crs, "EPSG:4326")


def _transform_box(box: tuple[float, float, float, float], src: Any, dst: Any) -> tuple[float, float, float, float]:
    from pyproj import Transformer

    x0, y0, x1, y1 = Transformer.from_crs(src, dst, always_xy=True).transform_bounds(*box, densify_pts=21)
    return float(x0), float(y0), float(x1), float(y1)


def reprojected_note(crs: Any) -> str:
    return f"reprojected from {crs_name(crs)} to WGS 84 lon/lat"

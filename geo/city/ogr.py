"""The GDAL reader (pyogrio): GeoPackage, FlatGeobuf, Shapefile and GeoJSON sequences.

pyogrio hands GDAL's features over as WKB and numpy columns in one call, with GDAL's own
spatial filter (the files' R-tree or packed Hilbert index, where they have one) doing the
region; only the columns missionplan reads are asked for. Footprints in another CRS are
reprojected to lon/lat, and the report says from what.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely

from geo.city.assemble import CityError, FileRead, shapes_read
from geo.city.columns import READ_COLUMNS, rows_of
from geo.city.crs import box_in, box_to_lonlat, is_lonlat, reprojected_note, to_lonlat
from geo.city.model import LonLatBox, declared_box

_POLYGONAL_LAYERS = ("Polygon", "MultiPolygon", "GeometryCollection", "Unknown")
# a Shapefile's field names hold 10 characters: what GDAL's laundering makes of the longer ones read
_SHAPEFILE_NAMES = {
    "building_l": "building:levels",
    "building_m": "building:min_level",
    "building_p": "building:part",
    "building_i": "building_id",
    "is_undergr": "is_underground",
    "roof_heigh": "roof_height",
}


def read_ogr(path: Path, file_format: str, region: LonLatBox | None) -> FileRead:
    """The features of a GDAL-readable vector file; with ``region``, those GDAL's spatial filter finds there."""
    import pyogrio
    import pyogrio.errors

    try:
        layer, others = _layer(path, file_format)
        info = pyogrio.read_info(path, layer=layer, force_feature_count=True, force_total_bounds=True)
        crs = info.get("crs")
        lonlat = is_lonlat(crs)
        names = _SHAPEFILE_NAMES if file_format == "Shapefile" else {}
        fields = [str(f) for f in info["fields"]]
        columns = [f for f in fields if names.get(f, f) in READ_COLUMNS]
        bbox = None if region is None else (region if lonlat else box_in(region, crs))
        _, fids, wkb, field_data = pyogrio.raw.read(path, layer=layer, columns=columns, bbox=bbox, return_fids=True)
    except (pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError) as exc:
        raise CityError(f"{path} cannot be read as {file_format}: {_first_line(exc)}") from None
    except (pyogrio.errors.FieldError, pyogrio.errors.GeometryError, pyogrio.errors.CRSError) as exc:
        raise CityError(f"{path} ({file_format}) cannot be read: {_first_line(exc)}") from None
    notes = [f"layer {layer!r} read; also in the file: {', '.join(others)}"] if others else []
    geoms = shapely.from_wkb(wkb, on_invalid="ignore")
    extent = declared_box(info.get("total_bounds"))
    if not lonlat:
        geoms = to_lonlat(geoms, crs)
        notes.append(reprojected_note(crs))
        extent = None if extent is None else box_to_lonlat(extent, crs)
    rows = rows_of({names.get(c, c): data for c, data in zip(columns, field_data, strict=True)}, len(geoms))
    undecoded = ~shapely.is_geometry(geoms) & np.fromiter((w is not None for w in wkb), bool, len(wkb))
    return shapes_read(
        geoms,
        undecoded,
        rows,
        fids,
        str(path),
        features=int(info["features"]),
        file_format=file_format,
        extent=extent,
        notes=notes,
    )


def _layer(path: Path, file_format: str) -> tuple[str, list[str]]:
    """The layer holding the buildings (polygonal; named for buildings if several are), and the others."""
    import pyogrio

    layers = [(str(name), str(kind)) for name, kind in pyogrio.list_layers(path)]
    polygonal = [name for name, kind in layers if any(k in kind for k in _POLYGONAL_LAYERS)]
    if not polygonal:
        kinds = ", ".join(f"{name} ({kind})" for name, kind in layers) or "none"
        raise CityError(f"{path} ({file_format}) has no layer of polygons to read buildings from (layers: {kinds})")
    named = [name for name in polygonal if "build" in name.lower()]
    chosen = (named or polygonal)[0]
    return chosen, [name for name, _ in layers if name != chosen]


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__

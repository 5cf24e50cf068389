"""GeoParquet: the regional reader, and the writer behind ``missionplan city convert``.

Reading a region touches only the row groups whose ``bbox`` covering column's statistics
(GeoParquet 1.1, and Overture's ``bbox`` struct) can meet it, then only the rows whose box
does, and decodes only their WKB. Only the columns missionplan reads are read. A file without
a covering column is read whole (geometry by geometry), and the report suggests converting it.

The writer sorts the features along a Hilbert curve over their boxes' centres, so that each
row group covers a compact patch of the city, and writes a ``bbox`` covering column and row
groups of ``ROWS_PER_GROUP`` rows: a route's region then reads a few groups of the file.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from geo.city.assemble import CityError, FileRead, shapes_read
from geo.city.columns import READ_COLUMNS, rows_of
from geo.city.crs import box_in, box_to_lonlat, is_lonlat, reprojected_note, to_lonlat
from geo.city.model import LonLatBox, declared_box

ROWS_PER_GROUP = 5_000
_SIDES = ("xmin", "ymin", "xmax", "ymax")
_FLOAT32_PAD = 2e-5  # degrees: Overture's float32 boxes may round inwards by up to one float32 step
_GEOMETRY_NAMES = ("geometry", "geom", "wkb_geometry")
_FEATURE = "feature"


def read_geoparquet(path: Path, region: LonLatBox | None) -> FileRead:
    """The features of a GeoParquet file; with ``region``, those whose box meets it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        parquet = pq.ParquetFile(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise CityError(f"{path} is not a readable Parquet file: {str(exc).splitlines()[0]}") from None
    schema = parquet.schema_arrow
    geo, notes = _geo_metadata(schema, path)
    column = str(geo["primary_column"])
    spec = geo["columns"][column]
    encoding = str(spec.get("encoding", "WKB"))
    if encoding.upper() != "WKB":
        raise CityError(f"{path}: geometry column {column!r} is in {encoding!r} encoding; only WKB is read")
    crs = spec.get("crs", "OGC:CRS84")
    lonlat = crs is None or is_lonlat(json.dumps(crs) if isinstance(crs, Mapping) else crs)
    crs_text = json.dumps(crs) if isinstance(crs, Mapping) else crs
    covering = _covering(spec, schema)
    wanted = [name for name in schema.names if name in READ_COLUMNS and name != column]
    box = None if region is None else (region if lonlat else box_in(region, crs_text))
    try:
        groups = list(range(parquet.num_row_groups))
        if box is not None and covering is not None:
            groups = _groups_meeting(parquet, covering, box)
        elif box is not None:
            notes.append("no bbox covering column: every geometry was read (missionplan city convert writes one)")
        first_rows = _first_rows(parquet)
        numbered = _FEATURE in schema.names  # written by the converter: the source's feature numbers
        columns = [column, *wanted, *([_FEATURE] if numbered else [])]
        columns += [covering[0][0]] if covering is not None and box is not None else []
        table = parquet.read_row_groups(groups, columns=list(dict.fromkeys(columns)))
    except (pa.ArrowException, OSError) as exc:
        raise CityError(f"{path} cannot be read: {str(exc).splitlines()[0]} (is the file complete?)") from None
    index = np.concatenate(
        [first_rows[g] + np.arange(parquet.metadata.row_group(g).num_rows) for g in groups] or [np.empty(0, np.int64)]
    ).astype(np.int64)
    if box is not None and covering is not None:
        keep = _rows_meeting(table, covering, box)
        table, index = table.take(pa.array(keep)), index[keep]
    if numbered:
        index = np.asarray(table.column(_FEATURE).to_numpy(zero_copy_only=False), np.int64)
    wkb = table.column(column)
    geoms = shapely.from_wkb(np.asarray(wkb.to_numpy(zero_copy_only=False), dtype=object), on_invalid="ignore")
    raw_present = np.asarray(wkb.is_valid().to_numpy(zero_copy_only=False), bool)
    extent = declared_box(spec.get("bbox"))
    if not lonlat:
        geoms = to_lonlat(geoms, crs_text)
        notes.append(reprojected_note(crs_text))
        extent = None if extent is None else box_to_lonlat(extent, crs_text)
    if box is not None and covering is None:  # no statistics to go by: each geometry's own box
        assert region is not None
        undecoded = raw_present & ~shapely.is_geometry(geoms)
        keep = np.flatnonzero(shapely.intersects(geoms, shapely.box(*region)) | undecoded)
        geoms, index, table = geoms[keep], index[keep], table.take(pa.array(keep))
        raw_present = raw_present[keep]
    rows = rows_of({name: table.column(name) for name in wanted}, len(geoms))
    return shapes_read(
        geoms,
        raw_present & ~shapely.is_geometry(geoms),
        rows,
        index,
        str(path),
        features=int(parquet.metadata.num_rows),
        file_format="GeoParquet",
        extent=extent,
        notes=notes,
    )


def _geo_metadata(schema: Any, path: Path) -> tuple[dict[str, Any], list[str]]:
    """The file's GeoParquet metadata; a plain Parquet file with a WKB column named for geometry is read as
    lon/lat WKB (and the report says so); one without any geometry is refused."""
    raw = (schema.metadata or {}).get(b"geo")
    if raw is not None:
        try:
            geo = json.loads(raw)
            if geo["primary_column"] in geo["columns"]:
                return geo, []
        except (ValueError, KeyError, TypeError):
            raise CityError(f"{path}: its GeoParquet 'geo' metadata cannot be read") from None
    import pyarrow as pa

    for name in (n for n in _GEOMETRY_NAMES if n in schema.names):
        if pa.types.is_binary(schema.field(name).type) or pa.types.is_large_binary(schema.field(name).type):
            return {"primary_column": name, "columns": {name: {"encoding": "WKB"}}}, [
                f"no GeoParquet metadata: column {name!r} read as WKB in lon/lat"
            ]
    columns = ", ".join(schema.names[:8]) + (", ..." if len(schema.names) > 8 else "")
    raise CityError(
        f"{path} is a Parquet file without geometry: no GeoParquet 'geo' metadata and no WKB column named "
        f"{' or '.join(_GEOMETRY_NAMES)} (its columns: {columns})"
    )


def _covering(spec: Mapping[str, Any], schema: Any) -> tuple[tuple[str, str], ...] | None:
    """The (column, field) paths of the box's xmin, ymin, xmax, ymax: the declared covering, else Overture's
    ``bbox`` struct; None without one."""
    declared = spec.get("covering", {}).get("bbox") if isinstance(spec.get("covering"), Mapping) else None
    if isinstance(declared, Mapping) and all(side in declared for side in _SIDES):
        paths = tuple((str(declared[s][0]), str(declared[s][1])) for s in _SIDES)
        if all(p[0] in schema.names for p in paths):
            return paths
    if "bbox" in schema.names:
        kind = schema.field("bbox").type
        names = {kind.field(i).name for i in range(kind.num_fields)} if hasattr(kind, "num_fields") else set()
        if set(_SIDES) <= names:
            return tuple(("bbox", s) for s in _SIDES)
    return None


def _groups_meeting(parquet: Any, covering: Sequence[tuple[str, str]], box: LonLatBox) -> list[int]:
    """The row groups whose covering statistics do not rule out a box meeting ``box``."""
    meta = parquet.metadata
    wanted = {f"{column}.{field}": side for (column, field), side in zip(covering, _SIDES, strict=True)}
    groups = []
    x0, y0, x1, y1 = box[0] - _FLOAT32_PAD, box[1] - _FLOAT32_PAD, box[2] + _FLOAT32_PAD, box[3] + _FLOAT32_PAD
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        stats: dict[str, Any] = {}
        for c in range(group.num_columns):
            chunk = group.column(c)
            side = wanted.get(chunk.path_in_schema)
            if side is not None and chunk.statistics is not None and chunk.statistics.has_min_max:
                stats[side] = chunk.statistics
        if len(stats) < 4:  # no statistics to rule it out
            groups.append(g)
            continue
        if stats["xmin"].min > x1 or stats["ymin"].min > y1 or stats["xmax"].max < x0 or stats["ymax"].max < y0:
            continue
        groups.append(g)
    return groups


def _rows_meeting(table: Any, covering: Sequence[tuple[str, str]], box: LonLatBox) -> npt.NDArray[np.int64]:
    sides = {}
    for (column, field), side in zip(covering, _SIDES, strict=True):
        values = table.column(column).combine_chunks().field(field)
        sides[side] = np.asarray(values.to_numpy(zero_copy_only=False), float)
    x0, y0, x1, y1 = box[0] - _FLOAT32_PAD, box[1] - _FLOAT32_PAD, box[2] + _FLOAT32_PAD, box[3] + _FLOAT32_PAD
    meets = (sides["xmin"] <= x1) & (sides["ymin"] <= y1) & (sides["xmax"] >= x0) & (sides["ymax"] >= y0)
    unknown = ~np.isfinite(sides["xmin"] + sides["ymin"] + sides["xmax"] + sides["ymax"])  # no box: look at it
    return np.flatnonzero(meets | unknown).astype(np.int64)


def _first_rows(parquet: Any) -> npt.NDArray[np.int64]:
    counts = [parquet.metadata.row_group(g).num_rows for g in range(parquet.num_row_groups)]
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if counts else np.zeros(0, np.int64)


def write_geoparquet(read: FileRead, out: Path, rows_per_group: int = ROWS_PER_GROUP) -> int:
    """Write a reader's features as GeoParquet for fast regional reads; returns the rows written.

    Each row keeps its feature number in the source (column ``feature``, which the reader takes
    as the feature's number, so that reports name the same buildings) and the properties
    missionplan reads; footprints that could not be used are left out (the source's report lists them).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    built = np.flatnonzero(shapely.is_geometry(read.footprints.geoms))
    geoms = read.footprints.geoms[built]
    index = read.index[built]
    rows = [dict(read.properties[i]) for i in built.tolist()]
    for end in read.ends.values():  # the mission's end points travel with the city
        geoms = np.append(geoms, shapely.points(end.lon, end.lat))
        index = np.append(index, end.feature_index)
        rows.append({"role": "start" if end is read.ends.get("start") else "goal", "alt": end.alt})
    bounds = shapely.bounds(geoms)
    order = np.argsort(hilbert_index(bounds), kind="stable")
    geoms, index, bounds = geoms[order], index[order], bounds[order]
    rows = [rows[i] for i in order]
    names = sorted({key for row in rows for key in row if key in READ_COLUMNS})
    box = pa.StructArray.from_arrays([pa.array(bounds[:, k]) for k in range(4)], names=list(_SIDES))
    columns: dict[str, Any] = {
        _FEATURE: pa.array(index, pa.int64()),
        "geometry": pa.array(shapely.to_wkb(geoms), pa.binary()),
        "bbox": box,
    }
    for name in names:
        columns[name] = _typed_column([row.get(name) for row in rows])
    kinds = sorted({str(t) for t in shapely.get_type_id(geoms)})
    type_names = {"0": "Point", "3": "Polygon", "6": "MultiPolygon"}
    extent = shapely.total_bounds(geoms) if len(geoms) else np.zeros(4)
    geo = {
        "version": "1.1.0",
        "primary_column": "geometry",
        "columns": {
            "geometry": {
                "encoding": "WKB",
                "geometry_types": [type_names[k] for k in kinds if k in type_names],
                "bbox": [float(v) for v in (read.extent or tuple(extent))],
                "covering": {"bbox": {side: ["bbox", side] for side in _SIDES}},
            }
        },
    }
    table = pa.table(columns).replace_schema_metadata({b"geo": json.dumps(geo).encode()})
    pq.write_table(table, out, row_group_size=rows_per_group, compression="zstd", write_statistics=True)
    return int(table.num_rows)


def _typed_column(values: list[Any]) -> Any:
    """One column from a property's values: numbers as float64, booleans as bool, anything else as text
    (a number among text keeps its exact digits: repr round-trips a float)."""
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, pa.bool_())
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if all(isinstance(v, Mapping) for v in present):  # Overture's names: the primary one is what is read
        return pa.array([None if v is None else {"primary": _text(v.get("primary"))} for v in values])
    return pa.array([None if v is None else _text(v) for v in values], pa.string())


def _text(value: Any) -> str | None:
    if value is None or isinstance(value, str):
        return value
    return json.dumps(value) if isinstance(value, (list, dict, bool)) else repr(value)


def hilbert_index(bounds: npt.NDArray[np.float64], order: int = 16) -> npt.NDArray[np.uint64]:
    """Each box's centre's position along a Hilbert curve over all boxes' extent (``order`` bits a side)."""
    n = 1 << order
    centres = np.column_stack([(bounds[:, 0] + bounds[:, 2]) / 2, (bounds[:, 1] + bounds[:, 3]) / 2])
    centres = np.nan_to_num(centres)
    lo, hi = centres.min(axis=0, initial=np.inf), centres.max(axis=0, initial=-np.inf)
    span = np.where(hi > lo, hi - lo, 1.0)
    cells = np.clip(((centres - lo) / span * (n - 1)).astype(np.int64), 0, n - 1) if len(centres) else centres
    x, y = cells[:, 0].astype(np.uint64), cells[:, 1].astype(np.uint64)
    d = np.zeros(len(x), np.uint64)
    s = n >> 1
    while s > 0:  # the classic xy -> d walk, for all boxes at once
        us = np.uint64(s)
        rx = (x & us) > 0
        ry = (y & us) > 0
        d += us * us * ((3 * rx.astype(np.uint64)) ^ ry.astype(np.uint64))
        flip = ~ry
        swap_x = np.where(flip & rx, np.uint64(n - 1) - x, x)
        swap_y = np.where(flip & rx, np.uint64(n - 1) - y, y)
        x, y = np.where(flip, swap_y, x), np.where(flip, swap_x, y)
        s >>= 1
    return d

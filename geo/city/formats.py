"""Which reader a city file needs: its extension says what it should be, its first bytes what it is.

A file whose content is another format than its name says gets one clear line naming both; a
file that is no format we know gets one naming the formats read. The readers' libraries are
imported only when their format is read.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from geo.city.assemble import CityError, FileRead, assemble
from geo.city.footprints import Footprints
from geo.city.heights import HeightRules
from geo.city.model import City, EndPoint, LonLatBox

GEOJSON, GEOJSONSEQ, GEOPARQUET, FLATGEOBUF, GEOPACKAGE, SHAPEFILE, OSM_PBF, OSM_XML = (
    "GeoJSON",
    "GeoJSON sequence",
    "GeoParquet",
    "FlatGeobuf",
    "GeoPackage",
    "Shapefile",
    "OSM PBF",
    "OSM XML",
)
EXTENSIONS = {
    ".geojson": GEOJSON,
    ".json": GEOJSON,
    ".geojsonl": GEOJSONSEQ,
    ".geojsons": GEOJSONSEQ,
    ".geojsonseq": GEOJSONSEQ,
    ".ndjson": GEOJSONSEQ,
    ".parquet": GEOPARQUET,
    ".geoparquet": GEOPARQUET,
    ".fgb": FLATGEOBUF,
    ".gpkg": GEOPACKAGE,
    ".shp": SHAPEFILE,
    ".pbf": OSM_PBF,
    ".osm": OSM_XML,
}
_KNOWN = (
    "GeoJSON (.geojson, .json), GeoJSON sequences (.geojsonl), GeoParquet (.parquet), FlatGeobuf (.fgb), "
    "GeoPackage (.gpkg), Shapefile (.shp) and OpenStreetMap (.osm.pbf, .osm)"
)
_SUGGEST_CONVERT_BYTES = 50_000_000  # a GeoJSON this large: the report suggests GeoParquet


def file_format(path: Path) -> str:
    """The format of the city file at ``path``, from its name, checked against its first bytes."""
    named = EXTENSIONS.get(path.suffix.lower())
    try:
        with path.open("rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise CityError(f"cannot read {path}: {exc.strerror or exc}") from None
    found = _content(head)
    if named is None:
        what = f"; its content looks like {found}: name it {_extension(found)}" if found else ""
        raise CityError(f"{path}: {path.suffix or 'no extension'} is not a city format read here ({_KNOWN}){what}")
    if found is not None and found != named and {found, named} != {GEOJSON, GEOJSONSEQ}:
        raise CityError(
            f"{path} is named {named} ({path.suffix}) but its content is {found}: name it {_extension(found)}"
        )
    if found is None and head and named not in (GEOJSON, GEOJSONSEQ):
        raise CityError(f"{path} is not {named}: its first bytes are no {named} file's (corrupt, or another format?)")
    return named


def _content(head: bytes) -> str | None:
    """The format the first bytes show; None when they show none (text is judged by the JSON reader)."""
    if head.startswith(b"PAR1"):
        return GEOPARQUET
    if head.startswith(b"SQLite format 3\x00"):
        return GEOPACKAGE
    if head.startswith(b"fgb\x03"):
        return FLATGEOBUF
    if head[:4] == b"\x00\x00\x27\x0a":  # the Shapefile header's file code, 9994
        return SHAPEFILE
    if len(head) > 8 and b"OSMHeader" in head[:24]:
        return OSM_PBF
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text.startswith((b"<?xml", b"<osm")):
        return OSM_XML
    if text.startswith(b"\x1e"):
        return GEOJSONSEQ
    if text.startswith((b"{", b"[")):
        return GEOJSON
    return None


def _extension(kind: str) -> str:
    return {OSM_PBF: ".osm.pbf"}.get(kind) or next(ext for ext, k in EXTENSIONS.items() if k == kind)


def read_file(path: Path, region: LonLatBox | None = None) -> FileRead:
    """The features of a city file of any format read here (only the region's, where the format can tell)."""
    kind = file_format(path)
    readers: dict[str, Callable[[], FileRead]] = {
        GEOJSON: lambda: _geojson(path),
        GEOPARQUET: lambda: _geoparquet(path, region),
        OSM_PBF: lambda: _osm(path, kind, region),
        OSM_XML: lambda: _osm(path, kind, region),
    }
    return readers.get(kind, lambda: _ogr(path, kind, region))()


def load_city(
    source: str | os.PathLike[str] | Mapping[str, Any],
    rules: HeightRules | None = None,
    *,
    region: LonLatBox | None = None,
) -> City:
    """Read a city file of any format read here (path), or a parsed GeoJSON object (dict).

    With ``region`` (lon/lat box), only the buildings whose footprint meets it, read from only that
    part of the file where the format allows (GeoParquet, GeoPackage, FlatGeobuf, Shapefile); the
    city's ``bbox`` is still the whole file's.
    """
    rules = rules or HeightRules()
    started = time.perf_counter()
    if isinstance(source, Mapping):
        from geo.city.geojson import read_geojson_doc

        city = assemble(read_geojson_doc(source, "<dict>"), rules, "<dict>", region)
    else:
        path = Path(source)
        city = assemble(read_file(path, region), rules, str(path), region)
        if city.report.file_format == GEOJSON and _size(path) > _SUGGEST_CONVERT_BYTES:
            city.report.notes.append(
                f"{path} is {_size(path) / 1e6:.0f} MB of GeoJSON, read whole for every plan: "
                f"`missionplan city convert {path} {path.with_suffix('.parquet')}` reads only the route's region"
            )
    city.report.read_s = time.perf_counter() - started
    return city


@dataclass
class Converted:
    """What ``convert_city`` read and wrote."""

    source: str
    output: str
    read: FileRead
    rows: int
    bytes_written: int
    read_s: float
    write_s: float

    def summary(self) -> str:
        r = self.read
        rejected = len(r.footprints.rejected)
        left = f"; {rejected} footprint(s) not usable, left out (missionplan --json lists why)" if rejected else ""
        notes = "".join(f"; {note}" for note in r.notes)
        return (
            f"read {r.features:,} features of {self.source} ({r.file_format}, {self.read_s:.2f} s){notes}; "
            f"wrote {self.rows:,} rows to {self.output} ({self.bytes_written / 1e6:.1f} MB, {self.write_s:.2f} s){left}"
        )


def convert_city(
    sources: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str],
    rows_per_group: int | None = None,
) -> Converted:
    """Write one or several city files as one GeoParquet made for regional reads (``geoparquet.write_geoparquet``).

    Several files make one city: Overture's buildings and their ``building_part``s come as two downloads,
    and the parts only replace their outlines when both are in one file. Each file's feature numbers
    follow the previous files' (the second file's first feature is numbered the first file's count).
    """
    from geo.city.geoparquet import ROWS_PER_GROUP, write_geoparquet

    paths = [Path(sources)] if isinstance(sources, (str, os.PathLike)) else [Path(s) for s in sources]
    started = time.perf_counter()
    read = merged([read_file(path) for path in paths])
    read_s = time.perf_counter() - started
    started = time.perf_counter()
    rows = write_geoparquet(read, Path(output), rows_per_group or ROWS_PER_GROUP)
    name = " + ".join(str(p) for p in paths)
    return Converted(name, str(output), read, rows, _size(Path(output)), read_s, time.perf_counter() - started)


def merged(reads: Sequence[FileRead]) -> FileRead:
    """Several files' features as one file's, numbered on from one file to the next."""
    if len(reads) == 1:
        return reads[0]
    footprints = Footprints(geoms=np.concatenate([r.footprints.geoms for r in reads]))
    properties: list[Mapping[str, Any]] = []
    index: list[npt.NDArray[np.int64]] = []
    ends: dict[str, EndPoint] = {}
    offset = position = 0
    for read in reads:
        fp = read.footprints
        properties += read.properties
        index.append(read.index + offset)
        footprints.rejected.update({k + position: v for k, v in fp.rejected.items()})
        footprints.repaired.update({k + position: v for k, v in fp.repaired.items()})
        footprints.ignored.update({k + position: v for k, v in fp.ignored.items()})
        for role, end in read.ends.items():
            if role in ends:
                raise CityError(f"two of the files have a {role} point")
            ends[role] = replace(end, feature_index=end.feature_index + offset)
        offset += read.features
        position += len(fp.geoms)
    extents = [r.extent for r in reads]
    extent: LonLatBox | None = None
    if all(e is not None for e in extents):
        lo = np.min([e for e in extents if e is not None], axis=0)
        hi = np.max([e for e in extents if e is not None], axis=0)
        extent = (float(lo[0]), float(lo[1]), float(hi[2]), float(hi[3]))
    return FileRead(
        footprints=footprints,
        properties=properties,
        index=np.concatenate(index),
        features=offset,
        file_format=" + ".join(dict.fromkeys(r.file_format for r in reads)),
        extent=extent,
        skipped_non_polygon=sum(r.skipped_non_polygon for r in reads),
        ends=ends,
        notes=[note for r in reads for note in r.notes],
    )


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def _geojson(path: Path) -> FileRead:
    from geo.city.geojson import read_geojson

    return read_geojson(path)


def _geoparquet(path: Path, region: LonLatBox | None) -> FileRead:
    from geo.city.geoparquet import read_geoparquet

    return read_geoparquet(path, region)


def _osm(path: Path, kind: str, region: LonLatBox | None) -> FileRead:
    from geo.city.osm import read_osm

    return read_osm(path, kind, region)


def _ogr(path: Path, kind: str, region: LonLatBox | None) -> FileRead:
    from geo.city.ogr import read_ogr

    return read_ogr(path, kind, region)

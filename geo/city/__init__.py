"""A city's buildings from its file, in any of the formats read here, and only where the mission flies.

``load_city`` picks the reader by the file (``formats``): GeoJSON (``geojson``), GeoParquet
(``geoparquet``), GeoPackage, FlatGeobuf, Shapefile and GeoJSON sequences (``ogr``, GDAL), OSM PBF
(``osm``). Each hands its features to ``assemble``, which applies the same rules to all:
footprints (``footprints``), heights (``heights``), parts over outlines (``parts``).
To add a format: a reader returning a ``FileRead``, and its extension and first bytes in ``formats``.
"""

from geo.city.assemble import CityError, FileRead
from geo.city.formats import Converted, convert_city, file_format, load_city, read_file
from geo.city.model import Buildings, City, EndPoint, LoadReport, LonLatBox
from geo.geojson_read import GeoJSONError

__all__ = [
    "Buildings",
    "City",
    "CityError",
    "Converted",
    "EndPoint",
    "FileRead",
    "GeoJSONError",
    "LoadReport",
    "LonLatBox",
    "convert_city",
    "file_format",
    "load_city",
    "read_file",
]

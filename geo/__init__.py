"""Cities for planning: buildings from city files (`geo.city`), the local ENU frame, voxel maps and exact clearance.

``geo`` knows nothing of planners or MAVLink.
"""

from geo.city import Buildings, City, EndPoint, GeoJSONError, LoadReport, load_city
from geo.city.heights import HeightError, HeightRules, parse_length
from geo.clearance import Clearance, path_clearance, point_clearance
from geo.frame import LocalFrame
from geo.voxels import Region, VoxelMap, build_voxel_map, choose_resolution

__all__ = [
    "Buildings",
    "City",
    "Clearance",
    "EndPoint",
    "GeoJSONError",
    "HeightError",
    "HeightRules",
    "LoadReport",
    "LocalFrame",
    "Region",
    "VoxelMap",
    "build_voxel_map",
    "choose_resolution",
    "load_city",
    "parse_length",
    "path_clearance",
    "point_clearance",
]

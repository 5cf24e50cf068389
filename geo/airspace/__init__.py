"""UAS geographical zones (EUROCAE ED-269, or plain GeoJSON): their volumes, restrictions and times.

``read_airspace`` reads one file into an ``Airspace``; ``combine`` joins several. Every zone that
cannot be used is kept aside as a ``Malformed``; only a file that is no zone collection at all
raises ``AirspaceError``.
"""

from geo.airspace.read import AirspaceError, combine, read_airspace
from geo.airspace.schedule import Applicability, Slot
from geo.airspace.zones import RESTRICTIONS, Airspace, Limit, Malformed, Volume, Zone

__all__ = [
    "RESTRICTIONS",
    "Airspace",
    "AirspaceError",
    "Applicability",
    "Limit",
    "Malformed",
    "Slot",
    "Volume",
    "Zone",
    "combine",
    "read_airspace",
]

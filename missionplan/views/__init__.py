"""See the mission before it flies: an offline interactive map (HTML) and a printable mission sheet.

Both render from the plan's ``--json`` document plus its city, so a saved plan renders again
without planning (``missionplan show RESULT.json --city CITY -o FILE``).
"""

from missionplan.views.html_map import LEAFLET_VERSION, render_html
from missionplan.views.scene import NEAR_M, ViewError, altitude_profile, build_scene, check_city_matches
from missionplan.views.sheet import render_sheet
from missionplan.views.show import render_view, show_main

__all__ = [
    "LEAFLET_VERSION",
    "NEAR_M",
    "ViewError",
    "altitude_profile",
    "build_scene",
    "check_city_matches",
    "render_html",
    "render_sheet",
    "render_view",
    "show_main",
]

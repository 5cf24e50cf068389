"""The mission's timeline (``missionplan.traffic.timing``) against real ArduPilot and PX4 SITL flights.

The example city plan at two speeds, each on a fresh SITL (one at a time): uploaded through the CLI,
flown with ``sitl.pilot`` (arm, MISSION_START, land), its MISSION_ITEM_REACHED times (the autopilot's
clock, sim time, at the position sample before each) compared with the estimate from the kinematics the
vehicle reports (its own parameters, read before the flight) and the mission's own holds. Time 0 is the
MISSION_START command (ArduCopter: armed in GUIDED just before). Skips where there is no build.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from missionplan.mission.items import Cmd
from missionplan.traffic.timing import ARDUPILOT_DEFAULTS, PX4_DEFAULTS, Kinematics, timeline
from sitl.pilot import Pilot, PilotError
from tests.test_real_sitl import KINDS, _example_frame, sitl_at, upload

SPEEDS = [5.0, 10.0]


@dataclass(frozen=True)
class UploadedRoute:
    """The route the CLI planned and uploaded (from the vehicle's home: it can differ from a plan of the file)."""

    waypoints: npt.NDArray[np.float64]
    stops: list[int] = field(default_factory=list)

    @classmethod
    def of(cls, doc: dict[str, Any]) -> UploadedRoute:
        return cls(np.array([[w["e"], w["n"], w["u"]] for w in doc["waypoints"]], float), list(doc.get("stops", [])))


def vehicle_params(pilot: Pilot, kind: str) -> dict[str, float]:
    """The kinematics' parameters as this vehicle has them (a missing one keeps the source's default)."""
    names = ARDUPILOT_DEFAULTS if kind == "ardupilot" else PX4_DEFAULTS
    values = {}
    for name in names:
        try:
            values[name] = pilot.param(name, timeout=3.0)
        except PilotError:
            continue
    return values


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("kind", KINDS)
def test_the_estimated_waypoint_times_agree_with_the_real_autopilots_flight(
    kind: str, speed: float, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = _example_frame(example_city)
    with sitl_at(kind, frame.lat0, frame.lon0) as sitl:
        doc = upload(sitl, ["--geojson", str(example_city), "--speed", f"{speed:g}"], capsys)
        with Pilot(sitl.url, kind) as pilot:
            params = vehicle_params(pilot, kind)
            pilot.arm()
            departure = pilot.flight.track[-1].t
            pilot.start_mission()
            pilot.wait_for(lambda: pilot.flight.track[-1].rel > 1.0, 60.0, "take-off")
            pilot.wait_until_disarmed(300.0)
            flight = pilot.flight
    # the plan's waypoints in the stored mission: the take-off is waypoint 0, then each NAV_WAYPOINT
    shift = 1 if kind == "ardupilot" else 0  # ArduPilot's seq 0 is home
    seq_of, holds, index, land_seq = {}, {}, 0, None
    for item in doc["mission"]["items"]:
        if item["command"] == Cmd.NAV_TAKEOFF:
            seq_of[item["seq"] + shift] = 0
        elif item["command"] == Cmd.NAV_WAYPOINT:
            index += 1
            seq_of[item["seq"] + shift] = index
            if item["param1"] > 0:
                holds[index] = float(item["param1"])
        elif item["command"] == Cmd.NAV_LAND:
            land_seq = item["seq"] + shift
    reached: dict[int, float] = {}
    landed = None
    for t, seq in flight.reached:
        if seq in seq_of:
            reached.setdefault(seq_of[seq], t - departure)
        elif seq == land_seq and landed is None:
            landed = t - departure
    result = UploadedRoute.of(doc)
    assert len(result.waypoints) == index + 1, "one NAV_WAYPOINT per planned waypoint after the first"
    estimate = timeline(result, Kinematics.of(kind, speed, params), holds=holds)
    assert len(reached) >= len(result.waypoints) - 1 and len(result.waypoints) - 1 in reached, (reached, seq_of)
    which = sorted(reached)
    flown = np.array([reached[i] for i in which])
    guess = estimate.reached_times[which]
    gaps = guess - flown
    allowed = np.asarray(estimate.uncertainty(flown))
    on_ground = next((s.t - departure for s in reversed(flight.track) if s.rel > 0.3), float("nan"))
    print(
        f"[real-sitl] timing {kind} example city {speed:g} m/s ({len(result.waypoints)} waypoints, holds {holds}): "
        f"reported {which}, "
        f"flown {np.round(flown, 1).tolist()} s, estimated {np.round(guess, 1).tolist()} s, "
        f"gaps {np.round(gaps, 2).tolist()} s (worst {np.max(np.abs(gaps) / allowed):.2f} of the tolerance, "
        f"{np.max(np.abs(gaps) / np.maximum(flown, 1.0)) * 100:.1f}% of the time); landing reported "
        f"{'-' if landed is None else f'{landed:.1f}'} s, last airborne {on_ground:.1f} s, estimated touchdown "
        f"{estimate.duration:.1f} s"
    )
    assert np.all(np.abs(gaps) <= allowed), (gaps, allowed)

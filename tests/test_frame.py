import numpy as np
import pytest
from pyproj import Geod

from geo import LocalFrame


@pytest.mark.parametrize(
    ("lat0", "lon0"), [(47.3769, 8.5417), (42.3580, -71.0630), (35.1376, 129.1000), (-33.9, 151.2)]
)
def test_round_trip_within_a_millimetre_out_to_10_km(lat0: float, lon0: float) -> None:
    frame = LocalFrame(lat0, lon0)
    azimuths = np.radians(np.arange(0, 360, 15))
    ranges = np.array([1.0, 100.0, 1_000.0, 5_000.0, 10_000.0])
    r, a = np.meshgrid(ranges, azimuths)
    enu = np.column_stack([r.ravel() * np.sin(a.ravel()), r.ravel() * np.cos(a.ravel()), np.linspace(0, 120, r.size)])
    lla = frame.to_lla(enu)
    back = frame.to_enu(lla)
    assert np.abs(back - enu).max() < 1e-3
    again = frame.to_lla(frame.to_enu(lla))
    metres_per_degree = 111_000
    assert np.abs(again[:, :2] - lla[:, :2]).max() * metres_per_degree < 1e-3


def test_axes_east_north_and_altitude_above_home() -> None:
    frame = LocalFrame(47.0, 8.0)
    due_east, due_north, above = frame.to_enu([[47.0, 8.001, 0.0], [47.001, 8.0, 0.0], [47.0, 8.0, 35.0]])
    assert due_east[0] > 70 and abs(due_east[1]) < 1e-3  # a parallel curves away from the tangent plane
    assert due_north[1] > 110 and abs(due_north[0]) < 1e-9
    assert above[2] == 35.0 and abs(above[0]) < 1e-9 and abs(above[1]) < 1e-9
    # the azimuthal-equidistant distance from home is the geodesic distance
    _, _, geodesic = Geod(ellps="WGS84").inv(8.0, 47.0, 8.01, 47.003)
    assert np.hypot(*frame.to_enu([[47.003, 8.01, 0]])[0, :2]) == pytest.approx(geodesic, abs=1e-3)


def test_bad_origin_is_refused() -> None:
    with pytest.raises(ValueError, match="latitude"):
        LocalFrame(95.0, 8.0)

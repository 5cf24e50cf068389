"""The paper's six scenarios as seedable synthetic cities with start and goal.

The paper names its scenarios but not all their sizes; where it is silent the choice is ours
and written here (and in docs/batch.md):

| key | experiment | paper | here |
|---|---|---|---|
| a | 1, density | 10 % obstacle density | 600 m × 600 m, 10 % of the ground built over, 150 m apart, both at 10 m |
| b | 1, density | 60 % obstacle density | the same at 60 % |
| c | 3, altitude | large altitude difference (30 m) | 600 m, 35 %, 150 m apart, start 10 m, goal 40 m |
| d | 3, altitude | same altitude | 600 m, 35 %, 150 m apart, both at 20 m |
| e | 2, travel | 2 km × 2 km map, long travel, 400 m range | 2000 m, 35 %, 350 m apart, both at 10 m, range 400 m |
| f | 2, travel | 1 km × 1 km map, shorter travel | 1000 m, 35 %, 170 m apart, both at 10 m |

Ranges are the paper's: 200 m, and 400 m on the 2 km map. Heights 8-90 m with a few towers, so
that some buildings can be flown over and some cannot. "Density" is read as the share of the
ground covered by footprints (the paper does not define it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from geo.city import load_city
from geo.frame import LocalFrame
from missionplan.study.citygen import CitySpec, add_end_points, generate_city, street_point

END_POINT_CLEARANCE_M = 2.5  # start and goal stand in the street, clear of walls all the way down


@dataclass(frozen=True)
class Scenario:
    key: str
    title: str
    experiment: int
    size_m: float
    coverage: float
    travel_m: float
    start_alt: float
    goal_alt: float
    max_range: float = 200.0


SCENARIOS = {
    "a": Scenario("a", "10 % obstacle density", 1, 600.0, 0.10, 150.0, 10.0, 10.0),
    "b": Scenario("b", "60 % obstacle density", 1, 600.0, 0.60, 150.0, 10.0, 10.0),
    "c": Scenario("c", "large altitude difference", 3, 600.0, 0.35, 150.0, 10.0, 40.0),
    "d": Scenario("d", "same altitude", 3, 600.0, 0.35, 150.0, 20.0, 20.0),
    "e": Scenario("e", "2 km x 2 km, long travel", 2, 2000.0, 0.35, 350.0, 10.0, 10.0, 400.0),
    "f": Scenario("f", "1 km x 1 km, shorter travel", 2, 1000.0, 0.35, 170.0, 10.0, 10.0),
}


def scenario_city(key: str, seed: int) -> dict[str, Any]:
    """The GeoJSON city of scenario ``key`` for ``seed``, with start and goal Points."""
    try:
        sc = SCENARIOS[key]
    except KeyError:
        raise ValueError(f"unknown scenario {key!r}; choose from {', '.join(SCENARIOS)}") from None
    spec = CitySpec(
        width_m=sc.size_m,
        height_m=sc.size_m,
        coverage=sc.coverage,
        min_height_m=8.0,
        max_height_m=90.0,
        seed=seed * 1000 + ord(key),
        mixed_tags=False,
    )
    city = generate_city(spec)
    footprints = load_city(city).buildings.projected(LocalFrame(*spec.origin)).footprints
    shapely.prepare(footprints)

    def clear(p: tuple[float, float]) -> bool:  # city metres; the frame is centred on the city
        point = shapely.Point(p[0] - sc.size_m / 2, p[1] - sc.size_m / 2)
        return bool(shapely.distance(point, footprints).min() >= END_POINT_CLEARANCE_M)

    rng = np.random.default_rng(seed * 7919 + ord(key))
    for _ in range(500):  # bounded: street snapping moves the points; keep a draw close to the travel
        angle = rng.uniform(0, 2 * math.pi)
        centre = rng.uniform(0.1 * sc.size_m, 0.9 * sc.size_m, 2)
        offset = sc.travel_m / 2 * np.array([math.cos(angle), math.sin(angle)])
        start = street_point(spec, *(centre - offset))
        goal = street_point(spec, *(centre + offset))
        if abs(math.dist(start, goal) - sc.travel_m) <= 0.1 * sc.travel_m and clear(start) and clear(goal):
            break
    else:
        raise ValueError(f"no start and goal {sc.travel_m:g} m apart on the streets of scenario {key}, seed {seed}")
    add_end_points(city, spec, start, goal, alt=sc.start_alt, goal_alt=sc.goal_alt)
    city["missionplan"] = {"scenario": key, "title": sc.title, "seed": seed, "max_range": sc.max_range}
    return city

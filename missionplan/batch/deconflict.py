"""``missionplan batch --deconflict``: the batch's missions made free of conflicts in space and time.

Strategic deconfliction, as ASTM F3548 asks of an operator before take-off: each mission declares
an operational intent (its legs as 4-D volumes: ``traffic.intents``, timed by ``traffic.timing``)
and no two accepted intents may intersect (``traffic.conflicts``), nor any of the other operators'
intents given with ``--intents``, which are fixed.

In priority order (higher first; ties by the earliest departure, then by the file's order), each
mission is checked against every intent accepted before it. A conflict is resolved, cheapest first:

1. a later departure within the request's window (``depart_before``; without one, at most
   ``max_delay_s``), at the first of the blocking intents' end times, or ``DELAY_STEP_S`` steps,
   that is clear;
2. another cruise level: the start, the goal and the lowest altitude raised by ``LEVEL_M`` (one to
   ``LEVELS`` levels, within the altitude ceiling), planned again;
3. another way: planned again with the blocking intents' volumes as obstacles while they are
   active (prohibited zones with their time windows, ``planning.airspace``).

A mission none of them resolves is refused, naming the intents that block it. The first wave (every
mission planned as asked) runs on the batch's engine, in parallel, Dask included: it is most of the
planning. What follows is serial by nature (each decision depends on the ones before); its checks
are index look-ups, and only the missions that conflict are planned again, in this process.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta
from typing import Any

from geo.airspace import Airspace, Applicability, Limit, Volume, Zone
from geo.city import City
from missionplan.batch.requests import Request
from missionplan.batch.task import Options, error_doc
from missionplan.document.jsonio import json_safe
from missionplan.errors import ExitCode, Infeasible, MissionPlanError
from missionplan.planning.pipeline import plan
from missionplan.traffic.conflicts import Conflict, IntentIndex, conflicting_pairs
from missionplan.traffic.intents import Intent, intent_of, leg_times_of
from missionplan.traffic.route import PlannedRoute
from missionplan.traffic.timing import Kinematics, Timeline, timeline

LEVEL_M = 10.0  # a cruise level: more than the two vertical buffers (2 x 2.5 m) that keep two intents apart
LEVELS = 3
DELAY_STEP_S = 5.0
MAX_DELAY_S = 600.0  # without a request's depart_before, the longest delay offered
RESOLUTIONS = ("none", "delay", "level", "reroute", "refused")


@dataclass
class Decision:
    """What became of one mission: its document, when it departs, and how its conflicts were resolved."""

    request: Request
    doc: dict[str, Any]
    depart: datetime | None
    resolution: str  # none | delay | level | reroute | refused (or "failed": it was not planned)
    delay_s: float = 0.0
    extra_length_m: float = 0.0
    blocking: list[str] = field(default_factory=list)  # the intents it conflicted with first
    intent: Intent | None = None

    def line(self) -> dict[str, Any]:
        """The results line: the plan document with ``depart`` and ``deconfliction``."""
        if self.depart is None or self.resolution == "refused" or "error" in self.doc:
            return self.doc
        return {
            **self.doc,
            "depart": rfc3339(self.depart),
            "deconfliction": {
                "resolution": self.resolution,
                "delay_s": round(self.delay_s, 3),
                "extra_length_m": round(self.extra_length_m, 3),
                "conflicted_with": list(self.blocking),
            },
        }


@dataclass
class Summary:
    missions: int = 0
    conflicts_before: int = 0  # pairs, the batch as asked (each at its earliest departure)
    conflicts_after: int = 0  # pairs among the accepted intents and with the fixed ones
    resolved: dict[str, int] = field(default_factory=lambda: dict.fromkeys(RESOLUTIONS, 0))
    total_delay_s: float = 0.0
    extra_length_m: float = 0.0
    seconds: float = 0.0
    as_asked: list[dict[str, Any]] = field(default_factory=list)  # the conflicts of the batch as asked: where, when

    def to_dict(self) -> dict[str, Any]:
        return {
            "missions": self.missions,
            "conflicting_pairs_before": self.conflicts_before,
            "conflicting_pairs_after": self.conflicts_after,
            "resolutions": dict(self.resolved),
            "total_delay_s": round(self.total_delay_s, 3),
            "extra_length_m": round(self.extra_length_m, 3),
            "seconds": round(self.seconds, 3),
            "conflicts_as_asked": list(self.as_asked),
        }


def rfc3339(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def order(requests: Iterable[Request], depart: datetime) -> list[Request]:
    """Priority first (higher first), then the earliest departure, then the file's order."""
    return sorted(requests, key=lambda r: (-r.priority, r.depart_after or depart, r.line))


def timed(doc: Mapping[str, Any], kinematics: Kinematics) -> tuple[PlannedRoute, Timeline]:
    route = PlannedRoute.from_document(doc)
    return route, timeline(route, kinematics, stops=route.stops)


def declared(
    request: Request, doc: Mapping[str, Any], depart: datetime, kinematics: Kinematics, delay_s: float = 0.0
) -> Intent:
    """The mission's operational intent departing ``delay_s`` after ``depart``."""
    route, times = timed(doc, kinematics)
    leg_times, uncertainty = leg_times_of(times)
    return intent_of(
        route,
        leg_times,
        depart + timedelta(seconds=delay_s),
        id=request.id,
        priority=request.priority,
        uncertainty_s=uncertainty,
    )


def shifted(intent: Intent, seconds: float) -> Intent:
    """The same intent ``seconds`` later: every volume's window moved, nothing else."""
    d = timedelta(seconds=seconds)
    volumes = tuple(replace(v, start=v.start + d, end=v.end + d) for v in intent.volumes)
    return Intent(intent.id, volumes, intent.priority)


class Deconflictor:
    """The serial part: missions in priority order against the accepted intents and the fixed ones."""

    def __init__(
        self,
        city: City,
        options: Options,
        depart: datetime,
        kinematics: Kinematics,
        fixed: Sequence[Intent] = (),
        max_delay_s: float = MAX_DELAY_S,
    ) -> None:
        self.city, self.options, self.depart, self.kinematics = city, options, depart, kinematics
        self.fixed = list(fixed)
        self.index = IntentIndex(self.fixed)
        self.max_delay_s = max_delay_s
        self.accepted: list[Intent] = []
        # each document's intent at its earliest departure: a delay only shifts its times, so the
        # route is read and timed once a document, not once a candidate departure
        self._declared: dict[tuple[int, datetime], Intent] = {}

    def intent(self, request: Request, doc: dict[str, Any], depart: datetime, delay_s: float = 0.0) -> Intent:
        """The mission's intent departing ``delay_s`` after ``depart`` (timed once per document)."""
        key = (id(doc), depart)
        base = self._declared.get(key)
        if base is None:
            base = self._declared[key] = declared(request, doc, depart, self.kinematics)
        return shifted(base, delay_s) if delay_s else base

    def decide(self, request: Request, doc: dict[str, Any]) -> Decision:
        if "error" in doc:
            return Decision(request, doc, None, "failed")
        earliest = request.depart_after or self.depart
        intent = self.intent(request, doc, earliest)
        blocking = self._blocking(intent)
        if not blocking:
            return self._accept(Decision(request, doc, earliest, "none", intent=intent))
        for attempt in (self._delayed, self._levelled, self._rerouted):
            decision = attempt(request, doc, earliest, blocking)
            if decision is not None:
                return self._accept(decision)
        why = Infeasible(f"refused by --deconflict: no departure, level or way round clears {', '.join(blocking)}")
        line = {**error_doc(request.id, why, ExitCode.INFEASIBLE), "conflicted_with": blocking}
        return Decision(request, line, None, "refused", blocking=blocking)

    def _blocking(self, intent: Intent) -> list[str]:
        return sorted({c.b if c.a == intent.id else c.a for c in self.index.conflicts(intent)})

    def _accept(self, decision: Decision) -> Decision:
        assert decision.intent is not None
        self.index.add(decision.intent)
        self.accepted.append(decision.intent)
        return decision

    # ---- the resolutions, cheapest first ---------------------------------------------------------

    def _delayed(
        self, request: Request, doc: dict[str, Any], earliest: datetime, blocking: list[str]
    ) -> Decision | None:
        latest = request.depart_before or earliest + timedelta(seconds=self.max_delay_s)
        for delay in self._delays(request, doc, earliest, latest):
            intent = self.intent(request, doc, earliest, delay)
            if not self._blocking(intent):
                return Decision(
                    request, doc, earliest + timedelta(seconds=delay), "delay", delay, 0.0, blocking, intent
                )
        return None

    def _delays(self, request: Request, doc: dict[str, Any], earliest: datetime, latest: datetime) -> list[float]:
        """Candidate delays in increasing order: every step, and the moments the blocking intents end."""
        span = (latest - earliest).total_seconds()
        if span <= 0:
            return []
        steps = [DELAY_STEP_S * k for k in range(1, int(span // DELAY_STEP_S) + 1)]
        ends = [(i.end - earliest).total_seconds() + 1.0 for i in [*self.accepted, *self.fixed]]
        return sorted({d for d in [*steps, *ends] if 0 < d <= span})

    def _levelled(
        self, request: Request, doc: dict[str, Any], earliest: datetime, blocking: list[str]
    ) -> Decision | None:
        params = dict(self.options.params)
        min_alt = float(params.get("min_alt", 2.0))
        max_alt = float(params.get("max_alt", 120.0))
        default_alt = float(params.get("default_alt", 10.0))
        for level in range(1, LEVELS + 1):
            up = LEVEL_M * level
            start, goal = (_raised(p, up, default_alt) for p in (request.start, request.goal))
            if max(start[2], goal[2], min_alt + up) >= max_alt:
                break
            raised = replace(request, start=start, goal=goal)
            replanned = self._plan(raised, {"min_alt": min_alt + up})
            if replanned is None:
                continue
            intent = self.intent(request, replanned, earliest)
            if not self._blocking(intent):
                extra = _length(replanned) - _length(doc)
                return Decision(request, replanned, earliest, "level", 0.0, extra, blocking, intent)
        return None

    def _rerouted(
        self, request: Request, doc: dict[str, Any], earliest: datetime, blocking: list[str]
    ) -> Decision | None:
        others = [i for i in [*self.accepted, *self.fixed] if i.id in set(blocking)]
        route = PlannedRoute.from_document(doc)
        zones = intent_zones(
            others, route.params.home_amsl, route.params.geoid_height, terrain=route.params.dem is not None
        )
        replanned = self._plan(request, {"depart": rfc3339(earliest)}, Airspace(zones))
        if replanned is None:
            return None
        intent = self.intent(request, replanned, earliest)
        if self._blocking(intent):
            return None
        extra = _length(replanned) - _length(doc)
        return Decision(request, replanned, earliest, "reroute", 0.0, extra, blocking, intent)

    def _plan(
        self, request: Request, overrides: Mapping[str, Any], airspace: Airspace | None = None
    ) -> dict[str, Any] | None:
        """The request planned again in this process with ``overrides``; None when it cannot be, or breaks a limit."""
        params = {**dict(self.options.params), **overrides}
        if request.seed is not None:
            params["seed"] = request.seed
        try:
            result = plan(
                self.city, request.start, request.goal, request.algo or self.options.algo, airspace=airspace, **params
            )
        except MissionPlanError:
            return None
        if not result.ok:
            return None
        return {"id": request.id, **json_safe(result.to_dict())}


def intent_zones(
    intents: Sequence[Intent], home_amsl: float | None, geoid_height: float | None, *, terrain: bool
) -> list[Zone]:
    """Intents' volumes as prohibited zones for the planner, each only while it is active.

    Their altitudes are above the ellipsoid (W84); intents built with ``intent_of`` put home's
    ground at ``home_amsl + geoid_height`` (each 0 when unknown), so above flat ground the band is
    that much lower (AGL); over a DEM, AMSL (the ellipsoid less the geoid)."""
    home_w84 = (home_amsl or 0.0) + (geoid_height or 0.0)
    zones = []
    for intent in intents:
        for n, v in enumerate(intent.volumes):
            if terrain:
                lower, upper = (
                    Limit(v.lower_w84 - (geoid_height or 0.0), "AMSL"),
                    Limit(v.upper_w84 - (geoid_height or 0.0), "AMSL"),
                )
            else:
                lower, upper = Limit(v.lower_w84 - home_w84, "AGL"), Limit(v.upper_w84 - home_w84, "AGL")
            volume = Volume(v.outline, lower, upper, v.circle)
            when = (Applicability(False, v.start, v.end),)
            zones.append(
                Zone(f"intent {intent.id} volume {n}", "PROHIBITED", (volume,), when, name=f"intent {intent.id}")
            )
    return zones


def summarise(
    decisions: Sequence[Decision], asked: Sequence[Intent], fixed: Sequence[Intent], seconds: float
) -> Summary:
    """The figures, against the same batch as asked (``asked``: each mission at its earliest departure)."""
    summary = Summary(missions=len(decisions), seconds=seconds)
    fixed_pairs = {(c.a, c.b) for c in conflicting_pairs(list(fixed))}
    before = [c for c in conflicting_pairs([*asked, *fixed]) if (c.a, c.b) not in fixed_pairs]
    summary.conflicts_before = len(before)
    by_id = {i.id: i for i in [*asked, *fixed]}
    summary.as_asked = [_where(c, by_id) for c in before]
    accepted = [d.intent for d in decisions if d.intent is not None]
    summary.conflicts_after = len(conflicting_pairs([*accepted, *fixed])) - len(conflicting_pairs(list(fixed)))
    for d in decisions:
        if d.resolution in summary.resolved:
            summary.resolved[d.resolution] += 1
        summary.total_delay_s += d.delay_s
        summary.extra_length_m += d.extra_length_m
    return summary


def _where(c: Conflict, intents: Mapping[str, Intent]) -> dict[str, Any]:
    """A conflict of the batch as asked, for the map: the two intents, their volumes, where they
    meet (the overlap's centre, lon/lat) and from when to when."""
    u, v = intents[c.a].volumes[c.volume_a], intents[c.b].volumes[c.volume_b]
    meet = u.outline.intersection(v.outline)
    centre = (meet if not meet.is_empty else u.outline).centroid
    return {
        "a": c.a,
        "b": c.b,
        "volume_a": c.volume_a,
        "volume_b": c.volume_b,
        "lon": round(centre.x, 7),
        "lat": round(centre.y, 7),
        "from": rfc3339(max(u.start, v.start)),
        "until": rfc3339(min(u.end, v.end)),
    }


def _raised(point: tuple[float, ...], up: float, default_alt: float) -> tuple[float, ...]:
    alt = point[2] if len(point) > 2 else default_alt
    return (point[0], point[1], alt + up)


def _length(doc: Mapping[str, Any]) -> float:
    return float(doc["metrics"]["path_length_m"]) if "metrics" in doc else math.nan


__all__ = ["Decision", "Deconflictor", "Summary", "declared", "intent_zones", "order", "rfc3339", "summarise"]

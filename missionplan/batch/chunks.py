"""Several requests per Dask task: how many, and the task that plans them.

A Dask task costs the scheduler, the client and the worker a few milliseconds of CPU whatever
it does, which on 2 cores is taken from the planning. So the Dask engine sends requests in
chunks, sized so that a chunk is about ``TARGET_S`` of work:

- the first chunks are ``first`` requests (1: nothing is known yet, and the first results
  come back soon);
- then ``TARGET_S / (seconds per mission)``, the per-mission time measured by the workers
  (the city's load excluded) and averaged over the recent chunks (weights decaying by
  ``DECAY`` a chunk), growing at most ``GROWTH`` times the largest chunk measured so far, and
  never above ``most``;
- at the tail, when the end of the rows is in sight, at most ``ceil(left / (2 * threads))``:
  the chunks shrink as the rows run out (guided self-scheduling), so that the last ones are
  single requests and no worker thread sits idle while another plans a long chunk.

``plan_chunk`` runs on the worker. A request whose task raises in a chunk comes back as
``None``, to be planned again alone, where it has the retries a single task has.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from missionplan.batch.requests import Request
from missionplan.batch.task import CitySource, Options, city_for
from missionplan.errors import MissionPlanError

TARGET_S = 0.75  # a chunk's work, in the 0.5-1 s the scheduler's and client's costs vanish in
FIRST = 1
MOST = 256  # requests a chunk: about 200 kB shipped, however fast the missions are
GROWTH = 2
DECAY = 0.8

Task = Callable[[Any, Request, Options], dict[str, Any]]
ChunkResult = tuple[list[dict[str, Any] | None], float]  # a doc per request (None: raised), seconds


@dataclass
class ChunkSizer:
    """The size of the next chunk, from the per-mission time of the chunks that came back."""

    target_s: float = TARGET_S
    first: int = FIRST
    most: int = MOST
    used: Counter[int] = field(default_factory=Counter)  # chunk size -> how many chunks of it were sent
    _seconds: float = 0.0  # decayed sums over the chunks measured
    _missions: float = 0.0
    _measured: int = 0  # the largest chunk measured

    def __post_init__(self) -> None:
        if not 1 <= self.first <= self.most:
            raise ValueError(f"chunk sizes need 1 <= first <= most, not first={self.first}, most={self.most}")

    def observe(self, missions: int, seconds: float) -> None:
        """A chunk of ``missions`` requests took ``seconds`` of the worker's time."""
        if missions <= 0:
            return
        self._seconds = self._seconds * DECAY + max(0.0, seconds)
        self._missions = self._missions * DECAY + missions
        self._measured = max(self._measured, missions)

    @property
    def per_mission_s(self) -> float | None:
        return self._seconds / self._missions if self._missions else None

    def wanted(self) -> int:
        """The next chunk's size, the tail aside."""
        per = self.per_mission_s
        if per is None:
            return self.first
        want = self.most if per <= 0 else round(self.target_s / per)
        return max(1, min(want, self.most, max(self.first, GROWTH * self._measured)))

    def lookahead(self, threads: int) -> int:
        """How many rows must be known to tell whether the tail has begun."""
        return (2 * max(1, threads) + 1) * self.wanted()

    def size(self, threads: int, left: int | None, cap: int | None = None) -> int:
        """The next chunk's size; ``left``: the rows not yet sent, when the end is in sight (else
        None); ``cap``: the most it may be. Counted in ``used``: call it once a chunk sent."""
        n = self.wanted()
        if left is not None:
            n = min(n, math.ceil(left / (2 * max(1, threads))))
        if cap is not None:
            n = min(n, cap)
        n = max(1, n)
        self.used[n] += 1
        return n


def plan_chunk(task: Task, city: Any, requests: Sequence[Request], options: Options, alone: bool) -> ChunkResult:
    """``task(city, r, options)`` for each request, and the seconds they took (the city's load not
    counted). ``alone``: a single request whose exception is the task's (Dask retries it)."""
    if isinstance(city, CitySource):
        with contextlib.suppress(MissionPlanError):  # each request's task reports it as its error line
            city_for(city)  # loaded (once a process) before the clock starts
    started = time.perf_counter()
    docs: list[dict[str, Any] | None] = []
    for request in requests:
        if alone:
            docs.append(task(city, request, options))
            continue
        try:
            docs.append(task(city, request, options))
        except Exception:
            docs.append(None)
    return docs, time.perf_counter() - started

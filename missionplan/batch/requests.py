"""Request files for ``missionplan batch``: one mission a row, CSV (with a header) or JSON Lines.

Each row has an ``id`` and its end points, either as six columns ``start_lat, start_lon,
start_alt, goal_lat, goal_lon, goal_alt`` (the altitudes may be left empty: ``--default-alt``)
or as ``start`` / ``goal`` strings ``LAT,LON[,ALT]`` (in JSON Lines also lists); ``algo`` and
``seed`` override the command's values for that row. For ``--deconflict``: ``priority`` (an
integer, higher first, default 0) and the departure window ``depart_after`` / ``depart_before``
(RFC 3339; without an offset, UTC). Any problem is a ``RequestError`` naming
the file, the line and what is wrong, raised while the file is checked, before any planning.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from missionplan.errors import BadInput
from missionplan.planners import ALGORITHMS

END_COLUMNS = {role: (role, f"{role}_lat", f"{role}_lon", f"{role}_alt") for role in ("start", "goal")}
COLUMNS = (
    "id",
    *END_COLUMNS["start"],
    *END_COLUMNS["goal"],
    "algo",
    "seed",
    "priority",
    "depart_after",
    "depart_before",
)
SUFFIXES = {".csv": "csv", ".jsonl": "jsonl", ".ndjson": "jsonl"}


class RequestError(BadInput):
    """The requests file cannot be read, or one of its rows is malformed (exit 2)."""


@dataclass(frozen=True, slots=True)
class Request:
    """One mission to plan: what is shipped to a worker, with the file line it came from."""

    id: str
    start: tuple[float, ...]  # lat, lon[, alt above home]
    goal: tuple[float, ...]
    algo: str | None = None  # None: the command's --algo
    seed: int | None = None  # None: the command's --seed
    line: int = 0  # 0 when it did not come from a file
    # --deconflict: a higher priority is served first; the departure may be anywhere in the window
    priority: int = 0
    depart_after: datetime | None = None  # aware UTC; None: the batch's --depart (now)
    depart_before: datetime | None = None  # None: no later limit


def parse_row(row: Mapping[str, Any], where: str) -> Request:
    """A request from one row (CSV strings or JSON values); ``where`` prefixes every error."""
    unknown = [str(k) for k in row if k not in COLUMNS]
    if unknown:
        raise RequestError(f"{where}: unknown column(s) {', '.join(map(repr, unknown))} (known: {', '.join(COLUMNS)})")
    ident = _given(row.get("id"))
    if ident is None:
        raise RequestError(f"{where}: no id")
    if isinstance(ident, bool) or not isinstance(ident, (str, int)):
        raise RequestError(f"{where}: id must be a string or an integer, not {ident!r}")
    ident = str(ident).strip()
    algo = _given(row.get("algo"))
    if algo is not None and algo not in ALGORITHMS:
        raise RequestError(f"{where}: algo {algo!r} is not one of {', '.join(ALGORITHMS)}")
    after = _moment(_given(row.get("depart_after")), "depart_after", where)
    before = _moment(_given(row.get("depart_before")), "depart_before", where)
    if after is not None and before is not None and before < after:
        raise RequestError(
            f"{where}: the departure window closes ({before:%Y-%m-%dT%H:%M:%SZ}) "
            f"before it opens ({after:%Y-%m-%dT%H:%M:%SZ})"
        )
    priority = _seed(_given(row.get("priority")), where, "priority")
    return Request(
        id=ident,
        start=_end_point(row, "start", where),
        goal=_end_point(row, "goal", where),
        algo=algo,
        seed=_seed(_given(row.get("seed")), where),
        priority=priority or 0,
        depart_after=after,
        depart_before=before,
    )


def check_requests(path: str | os.PathLike[str]) -> set[str]:
    """Read the whole file once and return its ids; raises RequestError at the first bad row."""
    seen: dict[str, int] = {}
    for request in iter_requests(path):
        if request.id in seen:
            raise RequestError(f"{path} line {request.line}: id {request.id!r} repeats line {seen[request.id]}")
        seen[request.id] = request.line
    if not seen:
        raise RequestError(f"{path} holds no requests")
    return set(seen)


def read_requests(path: str | os.PathLike[str]) -> list[Request]:
    """Every request of the file, checked (unique ids); for files that fit in memory."""
    check_requests(path)
    return list(iter_requests(path))


def iter_requests(path: str | os.PathLike[str]) -> Iterator[Request]:
    """The file's requests one by one (streamed: a million rows need not be held at once)."""
    kind = SUFFIXES.get(Path(path).suffix.lower())
    if kind is None:
        raise RequestError(f"{path}: a requests file must be .csv or .jsonl, not {Path(path).suffix or 'no suffix'!r}")
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            yield from (_csv_rows(f, str(path)) if kind == "csv" else _jsonl_rows(f, str(path)))
    except OSError as exc:
        raise RequestError(f"cannot read the requests file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise RequestError(f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise RequestError(f"{path}: not valid CSV: {exc}") from None


def _csv_rows(f: Any, path: str) -> Iterator[Request]:
    reader = csv.DictReader(f, skipinitialspace=True)
    if reader.fieldnames is None:
        return
    header = [name.strip() for name in reader.fieldnames]
    if len(set(header)) < len(header):
        raise RequestError(f"{path} line 1: a column name appears twice in the header")
    reader.fieldnames = header
    for raw in reader:
        where = f"{path} line {reader.line_num}"
        if None in raw:  # more values than the header has columns
            raise RequestError(f"{where}: {len(header) + len(raw[None])} values, the header has {len(header)} columns")
        request = parse_row(raw, where)
        yield _at(request, reader.line_num)


def _jsonl_rows(f: Any, path: str) -> Iterator[Request]:
    for number, text in enumerate(f, start=1):
        if not text.strip():
            continue
        where = f"{path} line {number}"
        try:
            row = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RequestError(f"{where}: not JSON ({exc.msg} at column {exc.colno})") from None
        if not isinstance(row, dict):
            raise RequestError(f"{where}: a request is a JSON object, not a {type(row).__name__}")
        yield _at(parse_row(row, where), number)


def _at(request: Request, line: int) -> Request:
    return replace(request, line=line)


def _given(value: Any) -> Any:
    """None for an absent value: missing, null, or an empty CSV cell."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    return value.strip() if isinstance(value, str) else value


def _end_point(row: Mapping[str, Any], role: str, where: str) -> tuple[float, ...]:
    combined, lat_key, lon_key, alt_key = END_COLUMNS[role]
    text = _given(row.get(combined))
    parts = {k: _given(row.get(k)) for k in (lat_key, lon_key, alt_key)}
    if text is not None:
        if any(v is not None for v in parts.values()):
            raise RequestError(f"{where}: give either {combined} or {lat_key}/{lon_key}/{alt_key}, not both")
        values = text.split(",") if isinstance(text, str) else text
        if not isinstance(values, list) or len(values) not in (2, 3):
            raise RequestError(f"{where}: {combined} {text!r} is not LAT,LON or LAT,LON,ALT")
        numbers = [_number(v, combined, where) for v in values]
    else:
        if parts[lat_key] is None or parts[lon_key] is None:
            missing = " and ".join(k for k in (lat_key, lon_key) if parts[k] is None)
            raise RequestError(f"{where}: no {role}: {missing} missing (or give {combined} as LAT,LON,ALT)")
        numbers = [_number(parts[k], k, where) for k in (lat_key, lon_key, alt_key) if parts[k] is not None]
    if not (abs(numbers[0]) <= 90 and abs(numbers[1]) <= 180):
        raise RequestError(f"{where}: {role} {numbers[0]:g},{numbers[1]:g} is not a latitude,longitude in degrees")
    return tuple(numbers)


def _number(value: Any, name: str, where: str) -> float:
    if isinstance(value, bool):
        raise RequestError(f"{where}: {name} {value!r} is not a number")
    try:
        number = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise RequestError(f"{where}: {name} {value!r} is not a number") from None
    if not math.isfinite(number):
        raise RequestError(f"{where}: {name} {value!r} is not a finite number")
    return number


def _seed(value: Any, where: str, name: str = "seed") -> int | None:
    if value is None:
        return None
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            pass
    raise RequestError(f"{where}: {name} {value!r} is not an integer")


def _moment(value: Any, name: str, where: str) -> datetime | None:
    """An RFC 3339 date-time as aware UTC (without an offset: UTC)."""
    if value is None:
        return None
    try:
        moment = datetime.fromisoformat(str(value).replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise RequestError(
            f"{where}: {name} {value!r} is not an RFC 3339 date-time (e.g. 2027-03-01T10:00:00Z)"
        ) from None
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)

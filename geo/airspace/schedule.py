"""When a UAS zone applies: ED-269 ``applicability`` entries, their date windows and weekly schedules.

Everything is kept in UTC. A date-time or a time of day that states no zone offset is taken as
UTC (ED-269 publishes UTC). A weekly slot is a set of days and a time of day to start and to end;
an end at or before the start runs into the next day, and an end equal to the start means 24 hours
(so ``00:00``-``00:00`` is the whole day). A slot given with a zone offset is moved to UTC, days
included: ``MON 01:00+02:00`` is Sunday 23:00 UTC.

Read conservatively, so that a zone never applies less than its publisher meant:
- a missing or empty ``day`` list is every day (the Swiss sample writes ``"day": []`` with null
  times as a placeholder, which then means "no restriction in time");
- a missing or null ``startTime`` is 00:00 and a missing ``endTime`` the end of that day, which is
  also how a slot bounded by a daylight event (``startEvent``/``endEvent``: sunrise, sunset) is
  read, as the events are not computed;
- a missing ``startDateTime`` or ``endDateTime`` leaves that side of the window open;
- a missing ``permanent`` is NO, so the entry is its window and schedule.
Some services name the schedule ``dailyPeriod``; both are read.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime, time, timedelta
from functools import lru_cache
from typing import Any

_MAPS = (dict, Mapping)  # dict first: what JSON gives, checked without the ABC machinery

DAY_NAMES = ("MON", "TUE", "WED", "THU", "FRI", "SAT", "SUN")
ANY = frozenset(range(7))
_DAY = timedelta(days=1)
_WEEK = timedelta(days=7)
_TIME = re.compile(
    r"(?P<h>[01]\d|2[0-4]):(?P<m>[0-5]\d)(?::(?P<s>[0-5]\d|60)(?:\.(?P<f>\d+))?)?"
    r"(?P<tz>[Zz]|[+-](?:[01]\d|2[0-3]):?[0-5]\d)?"
)


class ScheduleError(ValueError):
    """An applicability entry that cannot be read; the message is one line, for a Malformed."""


@dataclass(frozen=True)
class Slot:
    """A weekly period: on each of ``days``, from ``start`` to ``end`` (times of day, UTC)."""

    days: frozenset[int]  # 0 = Monday ... 6 = Sunday (ANY = all seven)
    start: time  # time of day, UTC
    end: time  # an end before the start crosses midnight into the next day; equal to it: 24 hours

    @property
    def duration(self) -> timedelta:
        length = _seconds(self.end) - _seconds(self.start)
        return timedelta(seconds=length if length > 0 else length + 86400)

    def describe(self) -> str:
        """E.g. "MON, FRI 08:00-12:00 UTC" (every day: "daily")."""
        days = "daily" if self.days == ANY else ", ".join(DAY_NAMES[d] for d in sorted(self.days))
        return f"{days} {self.start:%H:%M}-{self.end:%H:%M} UTC"

    def meets(self, start: datetime, end: datetime) -> bool:
        """True if an occurrence of the slot shares an instant with [start, end] (aware, UTC)."""
        if end - start >= _WEEK:
            return bool(self.days)  # every slot occurs within any week
        duration = self.duration
        day = start.date() - timedelta(days=1 + duration.days)  # an occurrence begun earlier may still run
        while day <= end.date():
            if day.weekday() in self.days:
                begins = datetime.combine(day, self.start, UTC)
                if begins <= end and start <= begins + duration:
                    return True
            day += _DAY
        return False


@dataclass(frozen=True)
class Applicability:
    """One ED-269 applicability entry: always (permanent), or within [start, end] and, if it has a
    schedule, only in the schedule's weekly slots."""

    permanent: bool
    start: datetime | None = None  # aware, UTC; None: open
    end: datetime | None = None
    schedule: tuple[Slot, ...] = ()  # weekly slots; empty = the whole of [start, end]

    def describe(self) -> str:
        """E.g. "permanent", or "from 2020-01-01 00:00 UTC: MON 08:00-12:00 UTC"."""
        if self.permanent:
            return "permanent"
        bounds = []
        if self.start is not None:
            bounds.append(f"from {self.start:%Y-%m-%d %H:%M}")
        if self.end is not None:
            bounds.append(f"until {self.end:%Y-%m-%d %H:%M}")
        window = " ".join(bounds) + " UTC" if bounds else "always"
        return window + (": " + "; ".join(slot.describe() for slot in self.schedule) if self.schedule else "")

    def applies(self, start: datetime, end: datetime) -> bool:
        """True if the entry applies at any instant of [start, end]; a naive datetime is taken as UTC."""
        if self.permanent:
            return True
        lo, hi = as_utc(start), as_utc(end)
        if hi < lo:
            lo, hi = hi, lo
        if self.start is not None:
            lo = max(lo, self.start)
        if self.end is not None:
            hi = min(hi, self.end)
        if lo > hi:
            return False
        return not self.schedule or any(slot.meets(lo, hi) for slot in self.schedule)


def as_utc(moment: datetime) -> datetime:
    """``moment`` in UTC; a naive one is taken to be UTC already."""
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


def parse_applicability(entries: Any) -> tuple[Applicability, ...]:
    """The entries of an ED-269 ``applicability`` value (a list, or one object, or null: always)."""
    if entries is None:
        return ()
    if isinstance(entries, _MAPS):  # some services send the one entry bare
        entries = [entries]
    if not isinstance(entries, list):
        raise ScheduleError(f"applicability is {_kind(entries)}, not a list of entries")
    parsed = []
    for k, entry in enumerate(entries):
        try:
            parsed.append(_entry(entry))
        except ScheduleError as exc:
            raise ScheduleError(f"applicability[{k}]: {exc}") from None
    return tuple(parsed)


def window(start: Any, end: Any) -> tuple[Applicability, ...]:
    """The applicability of a plain GeoJSON zone's ``start``/``end`` properties (none: always)."""
    if start is None and end is None:
        return ()
    return (_checked(Applicability(False, parse_datetime(start, "start"), parse_datetime(end, "end"))),)


def parse_datetime(value: Any, what: str) -> datetime | None:
    """An RFC 3339 date-time as an aware UTC datetime (no offset: UTC); None for null."""
    if value is None:
        return None
    if not isinstance(value, str):
        raise ScheduleError(f"{what} is {_kind(value)}, not an RFC 3339 date-time")
    try:
        return _datetime(value.strip())
    except ValueError:
        raise ScheduleError(f"{what} {value!r} is not an RFC 3339 date-time") from None


def _entry(entry: Any) -> Applicability:
    if not isinstance(entry, _MAPS):
        raise ScheduleError(f"is {_kind(entry)}, not an object")
    name = "schedule" if entry.get("schedule") is not None else "dailyPeriod"
    periods = entry.get(name)
    if isinstance(periods, _MAPS):
        periods = [periods]
    if isinstance(periods, list):
        periods = tuple(_period_key(p) for p in periods)
    key = (entry.get("permanent"), entry.get("startDateTime"), entry.get("endDateTime"), name, periods)
    try:
        return _entry_of(key)  # a national file repeats a few schedules thousands of times
    except TypeError:  # unhashable: a list where a string belongs; read it uncached, to say what is wrong
        return _entry_of.__wrapped__(key)


def _period_key(period: Any) -> Any:
    """The fields of a schedule period that are read, hashable where they are well formed."""
    if not isinstance(period, _MAPS):
        return _NotObject(_kind(period))
    days = period.get("day")
    return (tuple(days) if isinstance(days, list) else days, period.get("startTime"), period.get("endTime"))


@dataclass(frozen=True)
class _NotObject:
    kind: str


@lru_cache(maxsize=4096)
def _entry_of(key: tuple[Any, Any, Any, str, Any]) -> Applicability:
    permanent_value, start_value, end_value, name, periods = key
    permanent = _permanent(permanent_value)
    start = parse_datetime(start_value, "startDateTime")
    end = parse_datetime(end_value, "endDateTime")
    if periods is None:
        periods = ()
    if not isinstance(periods, tuple):
        raise ScheduleError(f"{name} is {_kind(periods)}, not a list")
    slots = []
    for k, period in enumerate(periods):
        try:
            slot = _slot(period)
        except ScheduleError as exc:
            raise ScheduleError(f"{name}[{k}]: {exc}") from None
        if slot is not None:
            slots.append(slot)
    return _checked(Applicability(permanent, start, end, tuple(slots)))


def _checked(entry: Applicability) -> Applicability:
    if entry.start is not None and entry.end is not None and entry.end < entry.start:
        raise ScheduleError(f"ends ({entry.end.isoformat()}) before it starts ({entry.start.isoformat()})")
    return entry


def _permanent(value: Any) -> bool:
    if value is None:
        return False
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().upper() in ("YES", "NO", "TRUE", "FALSE"):
        return value.strip().upper() in ("YES", "TRUE")
    raise ScheduleError(f"permanent is {value!r}, not YES or NO")


def _slot(period: Any) -> Slot | None:
    """A weekly slot from a period's (day, startTime, endTime); None for the placeholder of no day and
    no times, which restricts nothing."""
    if isinstance(period, _NotObject):
        raise ScheduleError(f"is {period.kind}, not an object")
    days_value, start_value, end_value = period
    if not days_value and start_value is None and end_value is None:
        return None
    days = _days(days_value)
    start, start_shift = _time(start_value, "startTime")
    end, _ = _time(end_value, "endTime")
    if start_shift:  # moved to UTC across midnight: the slot starts on the neighbouring day
        days = frozenset((d + start_shift) % 7 for d in days)
    return Slot(days, start, end)


def _days(value: Any) -> frozenset[int]:
    if value is None or (isinstance(value, (list, tuple)) and not value):
        return ANY
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)):
        raise ScheduleError(f"day is {_kind(value)}, not a list of day names")
    try:
        return _day_set(tuple(value))
    except TypeError:  # an unhashable member: not a day name either
        raise ScheduleError(f"day {value!r}: not day names (MON ... SUN, ANY)") from None


@lru_cache(maxsize=256)
def _day_set(names: tuple[Any, ...]) -> frozenset[int]:
    days: set[int] = set()
    for name in names:
        key = name.strip().upper() if isinstance(name, str) else None
        if key == "ANY":
            return ANY
        if key not in DAY_NAMES:
            raise ScheduleError(f"day {name!r} is not a day name (MON ... SUN, ANY)")
        days.add(DAY_NAMES.index(key))
    return frozenset(days)


def _time(value: Any, what: str) -> tuple[time, int]:
    """A time of day in UTC and the days that moving it to UTC crossed (-1, 0 or +1); null: 00:00."""
    if value is None:
        return time(0), 0
    if not isinstance(value, str):
        raise ScheduleError(f"{what} is {_kind(value)}, not a time of day (HH:MM[:SS][Z|±hh:mm])")
    parsed = _time_of_day(value.strip())
    if parsed is None:
        raise ScheduleError(f"{what} {value!r} is not a time of day (HH:MM[:SS][Z|±hh:mm])")
    return parsed


@lru_cache(maxsize=1024)
def _time_of_day(text: str) -> tuple[time, int] | None:
    match = _TIME.fullmatch(text)
    if match is None:
        return None
    hours, minutes = int(match["h"]), int(match["m"])
    seconds = min(int(match["s"] or 0), 59)  # a leap second is the end of that minute
    if hours == 24 and (minutes or seconds or int(match["f"] or 0)):
        return None
    micro = int((match["f"] or "0")[:6].ljust(6, "0"))
    # 24:00 is the end of the day: 00:00 of the next, as is a time that its offset moves past midnight
    shift, total = divmod(hours * 3600 + minutes * 60 + seconds - _offset_seconds(match["tz"]), 86400)
    return time(total // 3600, total // 60 % 60, total % 60, micro), shift


def _offset_seconds(tz: str | None) -> int:
    if tz is None or tz in ("Z", "z"):
        return 0
    sign = -1 if tz[0] == "-" else 1
    digits = tz[1:].replace(":", "")
    return sign * (int(digits[:2]) * 3600 + int(digits[2:]) * 60)


@lru_cache(maxsize=4096)
def _datetime(text: str) -> datetime:
    if len(text) < 10:  # fromisoformat also takes week dates and bare years; RFC 3339 has a full date
        raise ValueError(text)
    moment = datetime.fromisoformat(text)
    return as_utc(moment)


def _seconds(moment: time) -> float:
    return moment.hour * 3600 + moment.minute * 60 + moment.second + moment.microsecond / 1e6


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, _MAPS):
        return "an object"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"{type(value).__name__} {value!r}"[:60]

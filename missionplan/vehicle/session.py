"""A session with one vehicle, through either back end: the ``Session`` protocol and ``open_session``.

Both back ends (pymavlink here, MAVSDK in ``mavsdk_backend.py``) do the same six things, so the
code above them never asks which one it holds.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import Protocol

from missionplan.errors import MissionPlanError
from missionplan.mission.items import MissionItem
from missionplan.vehicle.link import Home, Link, LinkError, Vehicle
from missionplan.vehicle.protocol import transfer
from missionplan.vehicle.protocol.common import ProgressFn, Quirks, TransferSettings, UploadOutcome, quirks_for

BACKENDS = ("pymavlink", "mavsdk")
Warn = Callable[[str], None]


class Session(Protocol):
    vehicle: Vehicle
    url: str
    backend: str

    def upload(
        self, items: Sequence[MissionItem], settings: TransferSettings, progress: ProgressFn | None = None
    ) -> UploadOutcome: ...

    def download(
        self, settings: TransferSettings, progress: ProgressFn | None = None, after_upload: UploadOutcome | None = None
    ) -> tuple[list[MissionItem], int]:
        """The held mission and its opaque_id (0 when none); ``after_upload``: read back just after it."""
        ...

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home: ...
    def read_param(self, name: str) -> float | None: ...
    def set_param(self, name: str, value: float) -> float:
        """Set a parameter and return the value the vehicle reads back."""
        ...

    def close(self) -> None: ...


class LinkSession:
    """The ``Session`` protocol over a ``Link`` (pymavlink's connection, or MAVProxy's through one):
    subclasses open the link; ``_exchange`` wraps each exchange with the vehicle."""

    backend = "pymavlink"
    url: str
    link: Link
    vehicle: Vehicle
    quirks: Quirks  # how this vehicle speaks the protocol

    def _exchange(self) -> AbstractContextManager[object]:
        return contextlib.nullcontext()

    def upload(
        self, items: Sequence[MissionItem], settings: TransferSettings, progress: ProgressFn | None = None
    ) -> UploadOutcome:
        with self._exchange():
            return transfer.upload(self.link, items, settings, progress, self.quirks)

    def download(
        self, settings: TransferSettings, progress: ProgressFn | None = None, after_upload: UploadOutcome | None = None
    ) -> tuple[list[MissionItem], int]:
        rtt = after_upload.round_trip_s if after_upload is not None else None
        with self._exchange():
            return transfer.download(
                self.link, settings, 0, progress, rtt, quirks=self.quirks, just_uploaded=after_upload is not None
            )

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home:
        with self._exchange():
            return self.link.read_home(timeout, warn)

    def read_param(self, name: str) -> float | None:
        with self._exchange():
            return self.link.read_param(name)

    def set_param(self, name: str, value: float) -> float:
        with self._exchange():
            return float(self.link.set_param(name, value))

    def close(self) -> None:
        self.link.close()


class PymavlinkSession(LinkSession):
    def __init__(self, url: str, timeout: float, settings: TransferSettings, signing_key: bytes | None = None) -> None:
        self.url = url
        self.link = Link(url, signing_key=signing_key)
        self.settings = settings
        try:
            self.vehicle = self.link.wait_vehicle(timeout)
        except MissionPlanError:
            self.link.close()
            raise
        self.quirks = quirks_for(self.vehicle.autopilot)


def open_session(
    url: str,
    backend: str = "pymavlink",
    *,
    connect_timeout: float = 10.0,
    settings: TransferSettings | None = None,
    signing_key: bytes | None = None,
    warn: Warn | None = None,
) -> Session:
    settings = settings or TransferSettings()
    if backend == "pymavlink":
        return PymavlinkSession(url, connect_timeout, settings, signing_key)
    if backend == "mavsdk":
        from missionplan.vehicle.mavsdk_backend import MavsdkSession

        if signing_key is not None and warn:
            warn("--signing-key is not applied by the MAVSDK back end")
        return MavsdkSession(url, connect_timeout, warn)
    raise ValueError(f"unknown back end {backend!r}; choose from {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "LinkError", "PymavlinkSession", "Session", "Warn", "open_session"]

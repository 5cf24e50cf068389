"""A session with one vehicle, through either back end: the ``Session`` protocol and ``open_session``.

Both back ends (pymavlink here, MAVSDK in ``mavsdk_backend.py``) do the same six things, so the
code above them never asks which one it holds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from missionplan.errors import MissionPlanError
from missionplan.mission import MissionItem
from missionplan.vehicle import transfer
from missionplan.vehicle.link import Home, Link, LinkError, Vehicle
from missionplan.vehicle.protocol import ProgressFn, TransferSettings, UploadOutcome, quirks_for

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
        self,
        settings: TransferSettings,
        progress: ProgressFn | None = None,
        after_upload: UploadOutcome | None = None,
    ) -> tuple[list[MissionItem], int]:
        """The held mission and its opaque_id (0 when none); ``after_upload``: read back just after it."""
        ...

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home: ...
    def read_param(self, name: str) -> float | None: ...
    def set_param(self, name: str, value: float) -> float:
        """Set a parameter and return the value the vehicle reads back."""
        ...

    def close(self) -> None: ...


class PymavlinkSession:
    backend = "pymavlink"

    def __init__(self, url: str, timeout: float, settings: TransferSettings, signing_key: bytes | None = None) -> None:
        self.url = url
        self.link = Link(url, signing_key=signing_key)
        self.settings = settings
        try:
            self.vehicle = self.link.wait_vehicle(timeout)
        except MissionPlanError:
            self.link.close()
            raise
        self.quirks = quirks_for(self.vehicle.autopilot)  # how this vehicle speaks the protocol

    def upload(
        self, items: Sequence[MissionItem], settings: TransferSettings, progress: ProgressFn | None = None
    ) -> UploadOutcome:
        return transfer.upload(self.link, items, settings, progress, self.quirks)

    def download(
        self,
        settings: TransferSettings,
        progress: ProgressFn | None = None,
        after_upload: UploadOutcome | None = None,
    ) -> tuple[list[MissionItem], int]:
        rtt = after_upload.round_trip_s if after_upload is not None else None
        return transfer.download(self.link, settings, 0, progress, rtt, quirks=self.quirks,
                                 just_uploaded=after_upload is not None)  # fmt: skip

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home:
        return self.link.read_home(timeout, warn)

    def read_param(self, name: str) -> float | None:
        return self.link.read_param(name)

    def set_param(self, name: str, value: float) -> float:
        return float(self.link.set_param(name, value))

    def close(self) -> None:
        self.link.close()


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

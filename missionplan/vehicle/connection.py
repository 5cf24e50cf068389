"""The vehicle for one run: opened on first use, with ``sitl[:px4|:ardupilot]`` meaning the emulator.

Holds what the run learns about the vehicle (its home altitude, its dialect) and its parameters,
so the CLI can plan first and connect only when it needs to.
"""

from __future__ import annotations

import hashlib
import socket
from collections.abc import Callable
from typing import Any

from missionplan.errors import BadInput, MissionPlanError
from missionplan.mission import Autopilot
from missionplan.vehicle.link import Home
from missionplan.vehicle.transfer import TransferSettings
from missionplan.vehicle.upload import AUTOPILOTS, open_session

DIALECT_NAMES = {int(Autopilot.ARDUPILOTMEGA): "ardupilot", int(Autopilot.PX4): "px4"}


def signing_key(text: str) -> bytes:
    """64 hex digits as the key itself, anything else as a passphrase (its SHA-256, as MAVProxy does)."""
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode()).digest()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class VehicleConnection:
    def __init__(
        self,
        url: str | None,
        *,
        backend: str = "pymavlink",
        autopilot: str = "auto",
        connect_timeout: float = 10.0,
        settings: TransferSettings | None = None,
        signing_key: bytes | None = None,
        warn: Callable[[str], None] | None = None,
        emulator_home: Callable[[], tuple[float, float]] | None = None,
    ) -> None:
        self.url = url
        self.backend = backend
        self.autopilot = autopilot
        self.connect_timeout = connect_timeout
        self.settings = settings or TransferSettings()
        self.signing_key = signing_key
        self.warn = warn
        self.emulator_home = emulator_home  # where the emulator's home is, for sitl
        self.home_alt = 0.0  # AMSL, once the vehicle's home is known
        self._session: Any = None
        self._emulator: Any = None

    def __enter__(self) -> VehicleConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._session is not None:
            self._session.close()
        if self._emulator is not None:
            self._emulator.stop()

    @property
    def has_vehicle(self) -> bool:
        return bool(self.url)

    def session(self) -> Any:
        if self._session is None:
            if self.url and self.url.split(":")[0] == "sitl":
                self._start_emulator()
            if not self.url:
                raise BadInput("no vehicle: give --upload URL")
            self._session = open_session(
                self.url,
                self.backend,
                connect_timeout=self.connect_timeout,
                settings=self.settings,
                signing_key=self.signing_key,
                warn=self.warn,
            )
        return self._session

    def read_home(self, timeout: float = 5.0) -> Home:
        home: Home = self.session().read_home(timeout, self.warn)
        self.home_alt = home.alt_amsl
        return home

    def learn_home_alt(self) -> None:
        """The home altitude for ArduPilot's seq-0 item, when the plan's start came from elsewhere."""
        try:
            self.read_home(3.0)
        except MissionPlanError:
            self.home_alt = 0.0

    def dialect(self) -> str | None:
        """ardupilot or px4: from the vehicle when there is one, else from --autopilot."""
        autopilot: int | None = AUTOPILOTS[self.autopilot]
        if autopilot is None and self.has_vehicle:
            autopilot = int(self.session().vehicle.autopilot)
        return DIALECT_NAMES.get(autopilot if autopilot is not None else -1)

    def read_param(self, name: str) -> float | None:
        link = getattr(self.session(), "link", None)
        return link.read_param(name) if link is not None else None

    def set_param(self, name: str, value: float) -> float:
        link = getattr(self.session(), "link", None)
        if link is None:
            raise BadInput("setting parameters needs the pymavlink back end")
        return float(link.set_param(name, value))

    def _start_emulator(self) -> None:
        from sitl.emulator import VehicleEmulator

        assert self.url is not None
        dialect = self.url.partition(":")[2] or "px4"
        if dialect not in ("px4", "ardupilot"):
            raise BadInput(f"unknown emulator dialect {dialect!r}: use sitl, sitl:px4 or sitl:ardupilot")
        if self.emulator_home is None:
            raise BadInput("the emulator needs a home")
        lat, lon = self.emulator_home()
        port = free_udp_port()
        self._emulator = VehicleEmulator(f"udpout:127.0.0.1:{port}", dialect, (lat, lon, 0.0)).start()
        self.url = f"udpin:127.0.0.1:{port}"

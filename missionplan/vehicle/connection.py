"""The vehicle for one run: opened on first use, with ``sitl[:px4|:ardupilot]`` meaning the emulator.

Holds what the run learns about the vehicle (its home altitude, its dialect) and its parameters,
so the CLI can plan first and connect only when it needs to.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

from missionplan.errors import BadInput, MissionPlanError
from missionplan.vehicle import autopilots
from missionplan.vehicle.link import Home
from missionplan.vehicle.protocol import TransferSettings
from missionplan.vehicle.session import Session, open_session


def signing_key(text: str) -> bytes:
    """64 hex digits as the key itself, anything else as a passphrase (its SHA-256, as MAVProxy does)."""
    if len(text) == 64 and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode()).digest()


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
        launch: Callable[[str], tuple[str, Callable[[], None]]] | None = None,
    ) -> None:
        self.url = url
        self.backend = backend
        self.autopilot = autopilot
        self.connect_timeout = connect_timeout
        self.settings = settings or TransferSettings()
        self.signing_key = signing_key
        self.warn = warn
        # for a URL naming a simulated vehicle (sitl...): starts it, returns where to listen and a stop
        self.launch = launch
        self.home_alt = 0.0  # AMSL, once the vehicle's home is known
        self._session: Session | None = None
        self._stop_vehicle: Callable[[], None] | None = None

    def __enter__(self) -> VehicleConnection:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._session is not None:
            self._session.close()
        if self._stop_vehicle is not None:
            self._stop_vehicle()

    @property
    def has_vehicle(self) -> bool:
        return bool(self.url)

    def session(self) -> Session:
        if self._session is None:
            if self.url and self.url.split(":")[0] == "sitl":
                if self.launch is None:
                    raise BadInput(f"{self.url} names the bundled emulator, which this front end cannot start")
                self.url, self._stop_vehicle = self.launch(self.url)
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
        autopilot = autopilots.OPTIONS[self.autopilot]
        if autopilot is None and self.has_vehicle:
            autopilot = int(self.session().vehicle.autopilot)
        return autopilots.dialect(autopilot)

    def vehicle_type(self) -> int | None:
        """The vehicle's MAV_TYPE (HEARTBEAT), None without a vehicle."""
        return int(self.session().vehicle.vehicle_type) if self.has_vehicle else None

    def read_param(self, name: str) -> float | None:
        return self.session().read_param(name)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET and the value read back, through either back end."""
        return self.session().set_param(name, value)

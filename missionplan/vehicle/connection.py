"""The CLI's vehicle link for one run: opened on first use, so the CLI can plan first and connect
only when it needs to; a ``sitl[:px4|:ardupilot]`` URL starts a simulated vehicle through the
launcher the front end hands in. What the run learns of the vehicle (its dialect, home altitude,
parameters) is the workflow's ``VehicleAccess``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

from missionplan.errors import BadInput
from missionplan.vehicle.link import Home
from missionplan.vehicle.protocol.common import TransferSettings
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
        connect_timeout: float = 10.0,
        settings: TransferSettings | None = None,
        signing_key: bytes | None = None,
        warn: Callable[[str], None] | None = None,
        launch: Callable[[str], tuple[str, Callable[[], None]]] | None = None,
    ) -> None:
        self.url = url
        self.backend = backend
        self.connect_timeout = connect_timeout
        self.settings = settings or TransferSettings()
        self.signing_key = signing_key
        self.warn = warn
        # for a URL naming a simulated vehicle (sitl...): starts it, returns where to listen and a stop
        self.launch = launch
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
        return home

"""The scripting API for vehicles: connect, read home and parameters, upload a plan verified, read back.

    import missionplan

    with missionplan.connect("udp:127.0.0.1:14550", backend="pymavlink") as vehicle:   # or "mavsdk"
        home = vehicle.home                   # lat, lon, alt_amsl (HOME_POSITION; GPS, with a warning)
        result = missionplan.plan("city.geojson", start=home, goal=(47.3762, 8.5410, 12))
        vehicle.autopilot                     # "px4" | "ardupilot" | "generic"
        vehicle.param("RTL_ALT")              # None when the vehicle does not answer
        vehicle.set_param("RTL_ALT", 3100)    # returns the value read back
        report = vehicle.upload(result, end="land", fence="corridor")
        report.verified, report.items_sent, report.vehicle_holds
        vehicle.download()                    # the items the vehicle holds now

``upload`` runs the CLI's workflow (``missionplan.workflow.sequence.run_mission``): the failsafe-RTL
check at the vehicle's return altitude, the mission, a mission that breaks its constraints
refused unless ``force=True``, the upload, the read-back and comparison, then the fence. Its
keyword options are ``MissionOptions``'s (the CLI's names: ``acceptance_radius``, ``speed``,
``set_rtl_alt``, ``fence_enable``, ``plan_out``...); ``vehicle.last`` keeps the whole outcome
(the ``--json`` document, the report lines). Errors are the ``MissionPlanError`` family, with
the plain-language reason: ``LinkError`` (no vehicle, or it went silent; exit code 5),
``UploadFailed`` (refused or not verified, exit 6; ``.report.vehicle_holds`` says what the
vehicle holds now), ``Infeasible`` (refused before sending, 4), ``BadInput`` (2). Warnings
(a GPS position taken for home, what the vehicle will not store as sent) go to ``warn``,
by default Python's ``warnings``.

``plan`` here is ``missionplan.planning.pipeline.plan`` that also takes a vehicle's ``Home`` as the start:
its latitude and longitude, at ``default_alt`` above home.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from missionplan.errors import MissionPlanError
from missionplan.mission import autopilots
from missionplan.planning.pipeline import PlanResult
from missionplan.workflow.steps import ParamNotSet

if TYPE_CHECKING:
    from missionplan.mission.items import MissionItem
    from missionplan.vehicle.link import Home
    from missionplan.vehicle.session import Session
    from missionplan.vehicle.verified_upload import UploadReport
    from missionplan.workflow.sequence import MissionOutcome


class VehicleWarning(UserWarning):
    """Something the vehicle does differently from what was asked; the action still went ahead."""


def _python_warning(message: str) -> None:
    warnings.warn(message, VehicleWarning, stacklevel=3)


def connect(
    url: str,
    backend: str = "pymavlink",
    *,
    connect_timeout: float = 10.0,
    timeout: float = 1.5,
    retries: int = 5,
    signing_key: bytes | str | None = None,
    warn: Callable[[str], None] | None = None,
) -> ConnectedVehicle:
    """Open a link to the first autopilot heard on ``url`` (pymavlink's syntax: ``udp:HOST:PORT``
    listens, ``udpout:``, ``tcp:``, ``/dev/ttyUSB0,57600``). Raises ``LinkError`` when no
    autopilot heartbeat comes within ``connect_timeout`` seconds."""
    from missionplan.vehicle.connection import signing_key as as_key
    from missionplan.vehicle.protocol.common import TransferSettings
    from missionplan.vehicle.session import open_session

    settings = TransferSettings(timeout=timeout, retries=retries)
    key = as_key(signing_key) if isinstance(signing_key, str) else signing_key
    say = warn or _python_warning
    session = open_session(url, backend, connect_timeout=connect_timeout, settings=settings, signing_key=key, warn=say)
    return ConnectedVehicle(session, settings=settings, warn=say)


class ConnectedVehicle:
    """One vehicle through an open ``Session`` (either back end, or MAVProxy's link)."""

    def __init__(self, session: Session, *, settings: Any = None, warn: Callable[[str], None] | None = None) -> None:
        from missionplan.vehicle.protocol.common import TransferSettings

        self.session = session
        self.settings = settings or TransferSettings()
        self.warn = warn or _python_warning
        self._home: Home | None = None
        self.last: MissionOutcome | None = None  # the last upload's whole outcome

    def __enter__(self) -> ConnectedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.session.close()

    @property
    def home(self) -> Home:
        """The vehicle's home (read once): HOME_POSITION, else its GPS position with a warning."""
        if self._home is None:
            self._home = self.session.read_home(5.0, self.warn)
        return self._home

    @property
    def autopilot(self) -> str:
        """``px4``, ``ardupilot`` or ``generic`` (any other autopilot follows the spec as far as we know)."""
        return autopilots.dialect(int(self.session.vehicle.autopilot)) or "generic"

    @property
    def system_id(self) -> int:
        return int(self.session.vehicle.system)

    def param(self, name: str) -> float | None:
        """A parameter's value, or None when the vehicle does not answer (no such parameter, or silence)."""
        return self.session.read_param(name)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET, then the value the vehicle reads back; ``ParamNotSet`` when it differs."""
        held = float(self.session.set_param(name, float(value)))
        if abs(held - float(value)) > 1e-3 * max(1.0, abs(float(value))):
            raise ParamNotSet(f"{name} reads back {held:g}, not {float(value):g}")
        return held

    def upload(self, result: PlanResult, **options: Any) -> UploadReport:
        """The plan as a mission, uploaded, read back and compared, as ``missionplan --upload`` does.

        ``options`` are ``MissionOptions`` fields (``end="land"``, ``fence="corridor"``, ``force``...);
        ``timeout`` and ``retries`` default to this connection's. Raises the first error the
        workflow met; ``self.last`` has the outcome either way."""
        from missionplan.workflow.sequence import MissionOptions, run_mission

        options.setdefault("timeout", self.settings.timeout)
        options.setdefault("retries", self.settings.retries)
        try:
            chosen = MissionOptions(**options)
        except TypeError as exc:
            raise TypeError(f"upload(): {exc}; the options are MissionOptions's fields") from None
        self.last = outcome = run_mission(result, self.session, chosen, home=self._home, report=False, warn=self.warn)
        if outcome.first_error is not None:
            raise outcome.first_error
        if outcome.upload is None:
            raise MissionPlanError("nothing was uploaded")  # run_mission always uploads with a vehicle
        return outcome.upload

    def download(self) -> list[MissionItem]:
        """The mission items the vehicle holds now, as it gives them (on ArduPilot item 0 is home)."""
        held, _ = self.session.download(self.settings)
        return held


__all__ = ["ConnectedVehicle", "ParamNotSet", "VehicleWarning", "connect"]

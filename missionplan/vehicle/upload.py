"""Upload a mission to a vehicle and prove it landed: connect, lay out, send, read back, compare.

Either back end (pymavlink, the default, or MAVSDK) does the same four steps. A failure says
what the vehicle holds now (ArduPilot uploads are not atomic: a broken upload can leave part
of the new mission over the old one), and the planned mission stays with the caller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

from missionplan.errors import MissionPlanError
from missionplan.mission import Autopilot, Mission, MissionItem, for_autopilot
from missionplan.vehicle import transfer
from missionplan.vehicle.link import AUTOPILOT_NAMES, Home, Link, Vehicle
from missionplan.vehicle.transfer import ProgressFn, Quirks, TransferError, TransferSettings
from missionplan.vehicle.verify import compare

BACKENDS = ("pymavlink", "mavsdk")
AUTOPILOTS = {"auto": None, "px4": Autopilot.PX4, "ardupilot": Autopilot.ARDUPILOTMEGA, "generic": Autopilot.GENERIC}
Warn = Callable[[str], None]


class UploadFailed(MissionPlanError):
    """The mission is not (exactly) on the vehicle; the report says what is."""

    exit_code = 6

    def __init__(self, message: str, report: UploadReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class UploadReport:
    backend: str
    url: str
    autopilot: str
    system_id: int
    items_sent: int = 0
    seconds: float = 0.0
    verified: bool = False
    opaque_id: int = 0
    resends: int = 0
    mismatches: list[str] = field(default_factory=list)
    vehicle_holds: str = ""
    vehicle_said: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Session(Protocol):
    vehicle: Vehicle

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home: ...
    def close(self) -> None: ...


class PymavlinkSession:
    def __init__(self, url: str, timeout: float, settings: TransferSettings, signing_key: bytes | None = None) -> None:
        self.link = Link(url, signing_key=signing_key)
        self.settings = settings
        try:
            self.vehicle = self.link.wait_vehicle(timeout)
        except MissionPlanError:
            self.link.close()
            raise
        self.round_trip_s: float | None = None

    def read_home(self, timeout: float = 5.0, warn: Warn | None = None) -> Home:
        return self.link.read_home(timeout, warn)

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
) -> Any:
    settings = settings or TransferSettings()
    if backend == "pymavlink":
        return PymavlinkSession(url, connect_timeout, settings, signing_key)
    if backend == "mavsdk":
        from missionplan.vehicle.mavsdk_backend import MavsdkSession

        if signing_key is not None and warn:
            warn("--signing-key is not applied by the MAVSDK back end")
        return MavsdkSession(url, connect_timeout, warn)
    raise ValueError(f"unknown back end {backend!r}; choose from {', '.join(BACKENDS)}")


def quirks_for(autopilot: int) -> Quirks:
    if autopilot == Autopilot.ARDUPILOTMEGA:
        return Quirks(send_ahead=True, count_restarts=True)
    if autopilot == Autopilot.PX4:
        return Quirks(send_ahead=True, count_restarts=False, error_means_busy=True)
    return Quirks()


def upload_mission(
    session: Any,
    mission: Mission,
    *,
    autopilot: int | None = None,
    home_alt_amsl: float = 0.0,
    settings: TransferSettings | None = None,
    progress: ProgressFn | None = None,
) -> UploadReport:
    """Send, read back and compare; raises UploadFailed (with the report) unless all matches."""
    settings = settings or TransferSettings()
    vehicle: Vehicle = session.vehicle
    dialect = vehicle.autopilot if autopilot is None else autopilot
    items = for_autopilot(mission, dialect, home_alt_amsl)
    backend = "mavsdk" if not isinstance(session, PymavlinkSession) else "pymavlink"
    report = UploadReport(
        backend=backend,
        url=getattr(session, "url", getattr(getattr(session, "link", None), "url", "")),
        autopilot=AUTOPILOT_NAMES.get(dialect, f"autopilot {dialect}"),
        system_id=vehicle.system,
        items_sent=len(items),
    )
    if autopilot is not None and autopilot != vehicle.autopilot:
        report.notes.append(
            f"laid out for {report.autopilot} (--autopilot), though the vehicle says {vehicle.autopilot_name}"
        )
    try:
        held = _send_and_read_back(session, items, dialect, settings, progress, report)
    except TransferError as exc:
        report.vehicle_holds = describe_holdings(session, items, dialect, settings)
        raise UploadFailed(f"upload failed: {exc}. {report.vehicle_holds}", report) from None
    report.mismatches = compare(items, held, dialect)
    if report.mismatches:
        report.vehicle_holds = f"the vehicle holds {len(held)} items that differ from the mission sent"
        shown = "; ".join(report.mismatches[:3]) + (" ..." if len(report.mismatches) > 3 else "")
        raise UploadFailed(f"verification failed: {shown}", report)
    report.verified = True
    report.vehicle_holds = f"the vehicle holds exactly the {len(items)} items sent"
    return report


def _send_and_read_back(
    session: Any,
    items: list[MissionItem],
    dialect: int,
    settings: TransferSettings,
    progress: ProgressFn | None,
    report: UploadReport,
) -> list[MissionItem]:
    if isinstance(session, PymavlinkSession):
        outcome = transfer.upload(session.link, items, settings, progress, quirks_for(dialect))
        report.seconds, report.opaque_id, report.resends = outcome.seconds, outcome.opaque_id, outcome.resends
        report.vehicle_said = outcome.vehicle_said
        if outcome.ack_missing:
            report.notes.append("the vehicle's final ACK never came; the read-back decided")
        held, plan_id = transfer.download(session.link, settings, 0, progress, outcome.round_trip_s)
        if outcome.opaque_id and plan_id and plan_id != outcome.opaque_id:
            report.mismatches.append(f"plan id changed from {outcome.opaque_id} to {plan_id} (another upload?)")
            raise TransferError(report.mismatches[-1])
        return held
    timeout = settings.timeout * (settings.retries + 1) * max(1, len(items) // 10 + 1)
    report.seconds = session.upload(items, timeout, progress)
    downloaded: list[MissionItem] = session.download()
    return downloaded


def describe_holdings(session: Any, sent: list[MissionItem], dialect: int, settings: TransferSettings) -> str:
    """What the vehicle holds after a failed upload, read back and put in words."""
    quick = TransferSettings(timeout=settings.timeout, retries=2, retry_interval=settings.retry_interval)
    try:
        if isinstance(session, PymavlinkSession):
            held, _ = transfer.download(session.link, quick)
        else:
            held = session.download()
    except (TransferError, MissionPlanError) as exc:
        return f"What the vehicle holds now could not be read back ({exc}); treat its mission as unknown."
    first = 1 if dialect == Autopilot.ARDUPILOTMEGA else 0
    mission = held[first:]
    n = len(mission)
    if not mission:
        return "The vehicle now holds no mission."
    if dialect == Autopilot.PX4:
        return f"The vehicle kept its previous mission of {n} items (PX4 replaces a mission only on a complete upload)."
    same = 0
    for a, b in zip(sent[first:], mission, strict=False):
        if compare([a], [b], dialect):
            break
        same += 1
    if dialect != Autopilot.ARDUPILOTMEGA:
        return f"The vehicle now holds {n} items, the first {same} of which match this mission."
    if same == 0:
        return f"The vehicle now holds {n} items, none of them from this mission (its previous mission)."
    return (
        f"The vehicle now holds {n} items: the first {same} from this mission and {n - same} from its previous one "
        "(ArduPilot writes items as they arrive: uploads are not atomic); do not fly it, send the mission again."
    )

"""Upload a mission to a vehicle and prove it landed: lay out, warn, send, read back, compare.

Either back end does the same steps through the ``Session`` protocol. What the vehicle cannot
hold as sent is said before sending (``advice.storage_warnings``). A failure says what the
vehicle holds now: after an acknowledged upload it holds the new mission even when the read-back
fails; ArduPilot uploads are not atomic, so a broken one can leave part of the new mission over
the old one. The planned mission stays with the caller.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from missionplan.errors import ExitCode, MissionPlanError
from missionplan.mission import autopilots
from missionplan.mission.items import Autopilot, Mission, MissionItem, for_autopilot
from missionplan.vehicle.advice import storage_warnings
from missionplan.vehicle.protocol.common import ProgressFn, TransferError, TransferSettings, UploadOutcome
from missionplan.vehicle.session import BACKENDS, PymavlinkSession, Session, Warn, open_session
from missionplan.vehicle.verify import compare

AUTOPILOTS = autopilots.OPTIONS  # --autopilot choices, from the one table
__all__ = [
    "AUTOPILOTS",
    "BACKENDS",
    "PymavlinkSession",
    "Session",
    "UploadFailed",
    "UploadReport",
    "open_session",
    "upload_mission",
]


class UploadFailed(MissionPlanError):
    """The mission is not (exactly) on the vehicle; the report says what is."""

    exit_code = ExitCode.UPLOAD_FAILED

    def __init__(self, message: str, report: UploadReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class UploadReport:
    backend: str
    url: str
    autopilot: str
    system_id: int
    vehicle_type: int = 0
    items_sent: int = 0
    seconds: float = 0.0
    verified: bool = False
    accepted: bool = False  # the vehicle acknowledged the whole upload
    opaque_id: int = 0
    resends: int = 0
    mismatches: list[str] = field(default_factory=list)
    vehicle_holds: str = ""
    vehicle_said: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # what the vehicle will not hold or fly as sent
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def upload_mission(
    session: Session,
    mission: Mission,
    *,
    autopilot: int | None = None,
    home_alt_amsl: float = 0.0,
    settings: TransferSettings | None = None,
    progress: ProgressFn | None = None,
    warn: Warn | None = None,
) -> UploadReport:
    """Warn, send, read back and compare; raises UploadFailed (with the report) unless all matches."""
    settings = settings or TransferSettings()
    vehicle = session.vehicle
    dialect = vehicle.autopilot if autopilot is None else autopilot
    items = for_autopilot(mission, dialect, home_alt_amsl)
    report = _new_report(session, dialect, len(items))
    if autopilot is not None and autopilot != vehicle.autopilot:
        report.notes.append(
            f"laid out for {report.autopilot} (--autopilot), though the vehicle says {vehicle.autopilot_name}"
        )
    report.warnings = storage_warnings(items, dialect, vehicle.vehicle_type)
    if warn is not None:
        for text in report.warnings:
            warn(text)
    held = _send_and_read_back(session, items, settings, progress, report)
    report.mismatches = compare(items, held, dialect, vehicle.vehicle_type)
    if report.mismatches:
        report.vehicle_holds = f"the vehicle holds {len(held)} items that differ from the mission sent"
        shown = "; ".join(report.mismatches[:3]) + (" ..." if len(report.mismatches) > 3 else "")
        raise UploadFailed(f"verification failed: {shown}", report)
    report.verified = True
    report.vehicle_holds = f"the vehicle holds exactly the {len(items)} items sent"
    return report


def _new_report(session: Session, dialect: int, count: int) -> UploadReport:
    return UploadReport(
        backend=session.backend,
        url=session.url,
        autopilot=autopilots.label(dialect),
        system_id=session.vehicle.system,
        vehicle_type=session.vehicle.vehicle_type,
        items_sent=count,
    )


def _send_and_read_back(
    session: Session,
    items: list[MissionItem],
    settings: TransferSettings,
    progress: ProgressFn | None,
    report: UploadReport,
) -> list[MissionItem]:
    try:
        outcome = session.upload(items, settings, progress)
    except TransferError as exc:
        held = _read_back_quickly(session, settings)
        if not isinstance(held, str) and _holds_exactly(session, items, held):
            # the read-back is the proof: seen on real PX4 SIH, whose first upload after boot ended
            # with MAV_MISSION_ERROR at the last item and yet stored the whole mission
            report.vehicle_said.append(f"the upload ended with an error ({exc})")
            report.notes.append(
                "the vehicle ended the upload with an error, yet holds exactly the mission sent "
                "(read back and compared)"
            )
            return held
        report.vehicle_holds = _describe_holdings(session, items, held)
        raise UploadFailed(f"upload failed: {exc}. {report.vehicle_holds}", report) from None
    _record(outcome, report)
    try:
        held, plan_id = session.download(settings, progress, outcome)
    except TransferError as exc:
        report.vehicle_holds = _unread(session, items, settings, outcome)
        raise UploadFailed(f"read-back failed: {exc}. {report.vehicle_holds}", report) from None
    if outcome.opaque_id and plan_id and plan_id != outcome.opaque_id:
        report.mismatches.append(f"plan id changed from {outcome.opaque_id} to {plan_id} (another upload?)")
        report.vehicle_holds = "the vehicle holds another plan than the one just uploaded"
        raise UploadFailed(f"verification failed: {report.mismatches[-1]}", report)
    return held


def _record(outcome: UploadOutcome, report: UploadReport) -> None:
    report.seconds, report.opaque_id, report.resends = outcome.seconds, outcome.opaque_id, outcome.resends
    report.accepted = outcome.accepted
    report.vehicle_said = outcome.vehicle_said
    report.notes += outcome.notes
    if outcome.ack_missing:
        report.notes.append("the vehicle's final ACK never came; the read-back decided")


def _unread(session: Session, items: list[MissionItem], settings: TransferSettings, outcome: UploadOutcome) -> str:
    """What the vehicle holds when the upload went through but the read-back did not."""
    if not outcome.accepted:
        return describe_holdings(session, items, settings)
    plan = f" as plan {outcome.opaque_id}" if outcome.opaque_id else ""
    return (
        f"The vehicle acknowledged the upload{plan}, so it holds the new mission of {len(items)} items; "
        "only reading it back to compare failed. Read it back again before flying it."
    )


def describe_holdings(session: Session, sent: Sequence[MissionItem], settings: TransferSettings) -> str:
    """What the vehicle holds after a failed upload, read back and put in words."""
    return _describe_holdings(session, sent, _read_back_quickly(session, settings))


def _read_back_quickly(session: Session, settings: TransferSettings) -> list[MissionItem] | str:
    """The vehicle's mission after a failed upload, or why it could not be read."""
    quick = TransferSettings(timeout=settings.timeout, retries=2, retry_interval=settings.retry_interval)
    try:
        return session.download(quick)[0]
    except MissionPlanError as exc:
        return str(exc)


def _holds_exactly(session: Session, sent: Sequence[MissionItem], held: Sequence[MissionItem]) -> bool:
    first = 1 if session.vehicle.autopilot == Autopilot.ARDUPILOTMEGA else 0
    return bool(held[first:]) and not compare(sent, held, session.vehicle.autopilot, session.vehicle.vehicle_type)


def _describe_holdings(session: Session, sent: Sequence[MissionItem], held: list[MissionItem] | str) -> str:
    if isinstance(held, str):
        return f"What the vehicle holds now could not be read back ({held}); treat its mission as unknown."
    autopilot, vehicle_type = session.vehicle.autopilot, session.vehicle.vehicle_type
    first = 1 if autopilot == Autopilot.ARDUPILOTMEGA else 0
    mission = held[first:]
    if not mission:
        return "The vehicle now holds no mission."
    if _holds_exactly(session, sent, held):
        return f"The vehicle holds this mission of {len(mission)} items after all (read back and compared)."
    if autopilot == Autopilot.PX4:
        return (
            f"The vehicle kept its previous mission of {len(mission)} items (PX4 replaces a mission only on "
            "a complete upload)."
        )
    same = _matching_prefix(sent[first:], mission, autopilot, vehicle_type)
    if autopilot != Autopilot.ARDUPILOTMEGA:
        return f"The vehicle now holds {len(mission)} items, the first {same} of which match this mission."
    if same == 0:
        return f"The vehicle now holds {len(mission)} items, none of them from this mission (its previous mission)."
    return (
        f"The vehicle now holds {len(mission)} items: the first {same} from this mission and "
        f"{len(mission) - same} from its previous one (ArduPilot writes items as they arrive: uploads are not "
        "atomic); do not fly it, send the mission again."
    )


def _matching_prefix(sent: Sequence[MissionItem], held: Sequence[MissionItem], autopilot: int, kind: int) -> int:
    same = 0
    for a, b in zip(sent, held, strict=False):
        if compare([a], [b], autopilot, kind):
            break
        same += 1
    return same

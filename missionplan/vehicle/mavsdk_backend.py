"""The same session through MAVSDK 4 (the ctypes binding): ``mission_raw`` for the mission,
``param`` for parameters, ``telemetry`` for home.

MAVSDK runs the mission protocol itself (its own timeouts and retries, ArduPilot's
MISSION_REQUEST converted internally); we hand it the items laid out for the autopilot and
compare what it reads back exactly as for the pymavlink back end.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from missionplan.mission import autopilots
from missionplan.mission.items import ITEM_FIELDS, MissionItem
from missionplan.vehicle.link import Home, LinkError, Vehicle
from missionplan.vehicle.protocol.common import ProgressFn, TransferError, TransferSettings, UploadOutcome


def mavsdk_url(url: str) -> str:
    """pymavlink's connection string → MAVSDK's (``udp:h:p`` listens, as in pymavlink)."""
    if "://" in url:
        return url
    scheme, _, rest = url.partition(":")
    mapping = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}
    if scheme in mapping and rest:
        return f"{mapping[scheme]}://{rest}"
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        port, _, baud = url.partition(",")
        return f"serial://{port}:{baud or 57600}"
    raise LinkError(f"cannot translate {url!r} into a MAVSDK connection URL")


def silence_mavsdk_logs(forward: Callable[[str], None] | None = None) -> None:
    """MAVSDK prints to the console by default; keep its warnings and errors, through ``forward``."""
    from mavsdk import LogLevel, log_subscribe

    def handler(level: Any, message: str, file: str | None, line: int) -> bool:
        if forward is not None and level >= LogLevel.WARN:
            forward(f"MAVSDK: {message}")
        return True

    log_subscribe(handler)


class MavsdkSession:
    backend = "mavsdk"

    def __init__(self, url: str, timeout: float = 10.0, warn: Callable[[str], None] | None = None) -> None:
        try:
            from mavsdk import ComponentType, Configuration, Mavsdk
            from mavsdk.plugins.mission_raw import MissionRaw
        except ImportError as exc:  # pragma: no cover - mavsdk is a dependency
            raise LinkError(f"the MAVSDK back end needs the mavsdk package: {exc}") from None
        silence_mavsdk_logs(warn)
        self.url = mavsdk_url(url)
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        result = self._mavsdk.add_any_connection(self.url)
        if int(result) != 0:
            self.close()
            raise LinkError(f"MAVSDK cannot open {self.url}: {result!r}")
        self._system = self._mavsdk.first_autopilot(timeout)
        if self._system is None:
            self.close()
            raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout:g} s (MAVSDK)")
        self._mission = MissionRaw(self._system)
        self._param: Any = None
        autopilot = autopilots.from_mavsdk(int(self._system.autopilot_type()))
        self.vehicle = Vehicle(self._system.get_system_id(), 1, autopilot, int(self._system.vehicle_type()))

    @property
    def mission_raw(self) -> Any:
        """MAVSDK's mission_raw plugin, for the fence upload (``vehicle/fence_upload.py``)."""
        return self._mission

    def close(self) -> None:
        mavsdk, self._mavsdk = getattr(self, "_mavsdk", None), None
        if mavsdk is not None:
            mavsdk.destroy()

    def read_home(self, timeout: float = 5.0, warn: Callable[[str], None] | None = None) -> Home:
        from mavsdk.plugins.telemetry import Telemetry

        telemetry = Telemetry(self._system)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            home = telemetry.home()
            known = math.isfinite(home.latitude_deg) and math.isfinite(home.longitude_deg)
            if known and (home.latitude_deg or home.longitude_deg):
                return Home(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m, "HOME_POSITION")
            time.sleep(0.2)
        raise LinkError("the vehicle reported no home position (MAVSDK telemetry)")

    def upload(
        self, items: Sequence[MissionItem], settings: TransferSettings, progress: ProgressFn | None = None
    ) -> UploadOutcome:
        """MAVSDK's own upload; it reports no plan id, resends or round trip."""
        from mavsdk.plugins.mission_raw import MissionItem as RawItem
        from mavsdk.plugins.mission_raw import MissionPlan, MissionRawResult

        timeout = settings.timeout * (settings.retries + 1) * max(1, len(items) // 10 + 1)
        raw = [RawItem(**{name: getattr(it, name) for name in ITEM_FIELDS}) for it in items]
        done = threading.Event()
        outcome: dict[str, Any] = {}

        def on_progress(result: Any, data: Any, _user: Any = None) -> None:
            if result == MissionRawResult.NEXT:
                if progress and data is not None and data.progress is not None:
                    progress("upload", round(float(data.progress) * len(items)), len(items))
                return
            outcome["result"] = result
            done.set()

        started = time.monotonic()
        self._mission.upload_mission_with_progress_async(MissionPlan(raw), on_progress)
        if not done.wait(timeout):
            self._mission.cancel_mission_upload()
            raise TransferError(f"MAVSDK upload did not finish within {timeout:g} s")
        if outcome["result"] != MissionRawResult.SUCCESS:
            raise TransferError(f"MAVSDK upload failed: {outcome['result'].name}")
        return UploadOutcome(time.monotonic() - started, 0, 0)

    def download(
        self, settings: TransferSettings, progress: ProgressFn | None = None, after_upload: UploadOutcome | None = None
    ) -> tuple[list[MissionItem], int]:
        """MAVSDK's own download (its retries; MAVSDK gives no opaque_id, so 0)."""
        from mavsdk.plugins.mission_raw import MissionRawError

        try:
            raw = self._mission.download_mission()
        except MissionRawError as exc:
            raise TransferError(f"MAVSDK download failed: {exc.result.name}") from None
        return [MissionItem(**{name: getattr(r, name) for name in ITEM_FIELDS}) for r in raw], 0

    def read_param(self, name: str) -> float | None:
        from mavsdk.plugins.param import ParamError

        try:
            return self._get_param(name)[0]
        except ParamError:
            return None

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET through MAVSDK's param plugin, then read back. The parameter is read first: an
        integer must be set as one (PX4 ignores a PARAM_SET of another type: docs/autopilots.md)."""
        from mavsdk.plugins.param import ParamError

        try:
            if self._get_param(name)[1]:
                self._params().set_param_int(name, round(value))
            else:
                self._params().set_param_float(name, float(value))
            return self._get_param(name)[0]
        except ParamError as exc:
            raise LinkError(f"the vehicle did not confirm {name} = {value:g} (MAVSDK: {exc})") from None

    def _get_param(self, name: str) -> tuple[float, bool]:
        """A parameter's value, and whether it is an integer (MAVSDK answers WRONG_TYPE for the other type)."""
        from mavsdk.plugins.param import ParamError

        try:
            return float(self._params().get_param_float(name)), False
        except ParamError as exc:
            if exc.result.name not in ("WRONG_TYPE", "TYPE_MISMATCH"):
                raise
            return float(self._params().get_param_int(name)), True

    def _params(self) -> Any:
        if self._param is None:
            from mavsdk.plugins.param import Param

            self._param = Param(self._system)
        return self._param

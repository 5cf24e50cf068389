"""Start real SITL binaries on loopback, wait until they can take a mission, stop them by PID.

No SITL binary ships in the package registries, so these run only where one is named:
``MISSIONPLAN_ARDUPILOT_SITL`` (an ``arducopter`` SITL build) or ``MISSIONPLAN_PX4_SITL`` (a
``px4`` SITL build; its ROMFS is found next to the binary as ``../etc`` or in
``MISSIONPLAN_PX4_ROOTFS``). Observed behaviour (research notes §8): ArduPilot serves TCP 5760
and is ready to arm about 40 s after start; PX4 SIH sends to UDP 14550, latches onto the first
client, and is ready in about 8 s. Both exit when their parent dies, so keep this process alive.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from missionplan.vehicle.link import mavutil  # MAVLink 2

ARDUPILOT_ENV = "MISSIONPLAN_ARDUPILOT_SITL"
PX4_ENV = "MISSIONPLAN_PX4_SITL"


class SitlError(RuntimeError):
    pass


@dataclass
class RunningSitl:
    kind: str
    process: subprocess.Popen[bytes]
    url: str  # where a ground station connects (pymavlink syntax)
    workdir: Path

    def stop(self, timeout: float = 10.0) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout)
        shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> RunningSitl:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def binary_from_env(kind: str) -> str | None:
    """The SITL binary named by the environment, or None (callers skip and say why)."""
    path = os.environ.get(ARDUPILOT_ENV if kind == "ardupilot" else PX4_ENV)
    return path if path and Path(path).exists() else None


def start_ardupilot(binary: str, home: tuple[float, float, float], instance: int = 0) -> RunningSitl:
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-arducopter-"))
    lat, lon, alt = home
    cmd = [binary, "--model", "quad", "--speedup", "1", "-I", str(instance), "--home", f"{lat},{lon},{alt},0"]
    process = subprocess.Popen(cmd, cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)  # fmt: skip
    sitl = RunningSitl("ardupilot", process, f"tcp:127.0.0.1:{5760 + 10 * instance}", workdir)
    _wait_ready(sitl, timeout=90.0)
    return sitl


def start_px4(binary: str, home: tuple[float, float, float]) -> RunningSitl:
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-px4-"))
    rootfs = Path(os.environ.get("MISSIONPLAN_PX4_ROOTFS", Path(binary).resolve().parent.parent / "etc"))
    if not rootfs.exists():
        raise SitlError(f"PX4 ROMFS not found at {rootfs}; set MISSIONPLAN_PX4_ROOTFS")
    lat, lon, alt = home
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SYS_AUTOSTART="10040",
               PX4_HOME_LAT=str(lat), PX4_HOME_LON=str(lon), PX4_HOME_ALT=str(alt))  # fmt: skip
    process = subprocess.Popen([binary, "-d", str(rootfs.parent)], cwd=workdir, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    sitl = RunningSitl("px4", process, "udpin:127.0.0.1:14550", workdir)
    _wait_ready(sitl, timeout=60.0)
    return sitl


def _wait_ready(sitl: RunningSitl, timeout: float) -> None:
    """Heartbeat first, then a position estimate (GLOBAL_POSITION_INT with a fix and home set)."""
    deadline = time.monotonic() + timeout
    conn = None
    try:
        while time.monotonic() < deadline:
            if sitl.process.poll() is not None:
                raise SitlError(f"{sitl.kind} SITL exited with code {sitl.process.returncode}")
            try:
                conn = conn or mavutil.mavlink_connection(sitl.url, source_system=254)
            except OSError:
                time.sleep(0.5)
                continue
            msg = conn.recv_match(type=["GLOBAL_POSITION_INT", "HOME_POSITION"], blocking=True, timeout=1.0)
            if msg is not None and msg.get_type() == "HOME_POSITION" and (msg.latitude or msg.longitude):
                return
        raise SitlError(f"{sitl.kind} SITL not ready within {timeout:g} s")
    except BaseException:
        sitl.stop()
        raise
    finally:
        if conn is not None:
            conn.close()

"""Start real SITL binaries on loopback, wait until they can take a mission, stop them by PID.

No SITL binary ships in the package registries, so these run only where one is named:
``MISSIONPLAN_ARDUPILOT_SITL`` (an ``arducopter`` SITL build) or ``MISSIONPLAN_PX4_SITL`` (a
``px4`` SITL build, ``build/px4_sitl_default/bin/px4``). Observed behaviour (research notes §8):
ArduPilot serves TCP 5760 and is ready to arm about 40 s after start; PX4 SIH sends to UDP 14550,
latches onto the first client, and is ready in about 8 s. Both exit when their parent dies, so
keep this process alive.

PX4 is started as its own scripts start it (``Tools/simulation/gz/sitl_multiple_run.sh``:
``$build_path/bin/px4 -i $N -d "$build_path/etc"``, in a working directory of its own): the
positional argument is the ROMFS directory ``build/px4_sitl_default/etc``, found next to the
binary or named by ``MISSIONPLAN_PX4_ROOTFS``. Given the build directory instead, PX4 exits 255
with "Error opening startup file, does not exist: etc/init.d-posix/rcS".

Each SITL's output goes to ``output.log`` in its working directory; when it exits or is not
ready in time, the error says what was run and ends with the last lines it printed.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from sitl.wire import mavutil

ARDUPILOT_ENV = "MISSIONPLAN_ARDUPILOT_SITL"
PX4_ENV = "MISSIONPLAN_PX4_SITL"
PX4_ROOTFS_ENV = "MISSIONPLAN_PX4_ROOTFS"
PX4_STARTUP = Path("init.d-posix") / "rcS"  # what PX4 runs, relative to its ROMFS directory
TAIL_LINES = 15


class SitlError(RuntimeError):
    pass


@dataclass
class RunningSitl:
    kind: str
    process: subprocess.Popen[bytes]
    url: str  # where a ground station connects (pymavlink syntax)
    workdir: Path
    command: list[str]

    @property
    def log(self) -> Path:
        return self.workdir / "output.log"

    def output_tail(self, lines: int = TAIL_LINES) -> str:
        """The last lines the SITL printed (stdout and stderr)."""
        try:
            text = self.log.read_text(errors="replace")
        except OSError:
            return "(no output captured)"
        tail = [line for line in text.splitlines() if line.strip()][-lines:]
        return "\n".join(f"  {line}" for line in tail) if tail else "(it printed nothing)"

    def describe(self) -> str:
        return f"ran: {shlex.join(self.command)} (in {self.workdir})"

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


def _spawn(kind: str, command: list[str], workdir: Path, url: str, env: dict[str, str] | None = None) -> RunningSitl:
    with (workdir / "output.log").open("wb") as log:  # the child keeps its own copy of the descriptor
        process = subprocess.Popen(command, cwd=workdir, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)  # fmt: skip
    return RunningSitl(kind, process, url, workdir, command)


def start_ardupilot(binary: str, home: tuple[float, float, float], instance: int = 0) -> RunningSitl:
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-arducopter-"))
    lat, lon, alt = home
    command = [binary, "--model", "quad", "--speedup", "1", "-I", str(instance), "--home", f"{lat},{lon},{alt},0"]
    sitl = _spawn("ardupilot", command, workdir, f"tcp:127.0.0.1:{5760 + 10 * instance}")
    _wait_ready(sitl, timeout=90.0)
    return sitl


def px4_rootfs(binary: str) -> Path:
    """PX4's ROMFS directory: MISSIONPLAN_PX4_ROOTFS, else ``etc`` beside the binary's ``bin``."""
    named = os.environ.get(PX4_ROOTFS_ENV)
    rootfs = Path(named) if named else Path(binary).resolve().parent.parent / "etc"
    if not (rootfs / PX4_STARTUP).is_file():
        raise SitlError(
            f"PX4 ROMFS not found: {rootfs / PX4_STARTUP} does not exist (for {binary}); "
            f"set {PX4_ROOTFS_ENV} to the build's etc directory, e.g. build/px4_sitl_default/etc"
        )
    return rootfs


def start_px4(binary: str, home: tuple[float, float, float], instance: int = 0) -> RunningSitl:
    rootfs = px4_rootfs(binary)
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-px4-"))
    lat, lon, alt = home
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SYS_AUTOSTART="10040",
               PX4_HOME_LAT=str(lat), PX4_HOME_LON=str(lon), PX4_HOME_ALT=str(alt))  # fmt: skip
    command = [binary, "-i", str(instance), "-d", str(rootfs)]  # -d: no interactive shell
    sitl = _spawn("px4", command, workdir, "udpin:127.0.0.1:14550", env)
    _wait_ready(sitl, timeout=60.0)
    return sitl


def _wait_ready(sitl: RunningSitl, timeout: float) -> None:
    """Heartbeat first, then a home position; on failure, say what ran and what it printed."""
    deadline = time.monotonic() + timeout
    conn = None
    try:
        while time.monotonic() < deadline:
            if sitl.process.poll() is not None:
                raise SitlError(f"{sitl.kind} SITL exited with code {sitl.process.returncode}; {sitl.describe()}; "
                                f"its last output:\n{sitl.output_tail()}")  # fmt: skip
            try:
                conn = conn or mavutil.mavlink_connection(sitl.url, source_system=254)
            except OSError:
                time.sleep(0.5)
                continue
            msg = conn.recv_match(type=["GLOBAL_POSITION_INT", "HOME_POSITION"], blocking=True, timeout=1.0)
            if msg is not None and msg.get_type() == "HOME_POSITION" and (msg.latitude or msg.longitude):
                return
        raise SitlError(f"{sitl.kind} SITL not ready (no home position on {sitl.url}) within {timeout:g} s; "
                        f"{sitl.describe()}; its last output:\n{sitl.output_tail()}")  # fmt: skip
    except BaseException:
        sitl.stop()
        raise
    finally:
        if conn is not None:
            conn.close()

"""Start real SITL binaries on loopback, wait until they can take a mission, stop them by PID.

No SITL binary ships in the package registries: build ArduPilot's and PX4's from their sources
(docs/autopilots.md says which commits and how they start). The tests find a build where the
environment names it, else at one conventional place outside the repository:

- ``MISSIONPLAN_ARDUPILOT_SITL``: an ``arducopter`` SITL build; else
  ``$MISSIONPLAN_SITL_ROOT/ardupilot/build/sitl/bin/arducopter``. Its parameter defaults,
  ``Tools/autotest/default_params/copter.parm``, are taken from the source tree the binary was
  built in (``MISSIONPLAN_ARDUPILOT_DEFAULTS`` names another file).
- ``MISSIONPLAN_PX4_SITL``: a ``px4`` SITL build; else
  ``$MISSIONPLAN_SITL_ROOT/px4/build/px4_sitl_default/bin/px4``.
- ``MISSIONPLAN_SITL_ROOT`` defaults to ``/opt/missionplan-sitl``.

With neither, the real-SITL tests skip and say why.

Every socket stays on loopback. Both SITLs bind their ports on all interfaces (ArduPilot's
SERIAL0 TCP server and simulator ports; PX4's UDP 18570), so they run with ``loopback_bind.c``
preloaded, compiled here on first use with the system's C compiler: it turns a bind to any
address into a bind to 127.0.0.1.

PX4 is started as its own scripts start it (``Tools/simulation/gz/sitl_multiple_run.sh``:
``$build_path/bin/px4 -i $N -d "$build_path/etc"``, in a working directory of its own): the
positional argument is the ROMFS directory ``build/px4_sitl_default/etc``, found next to the
binary or named by ``MISSIONPLAN_PX4_ROOTFS``. Given the build directory instead, PX4 exits 255
with "Error opening startup file, does not exist: etc/init.d-posix/rcS". It latches onto the
first ground station it hears from and sends its link to UDP 14550. Both exit when their parent
dies, so keep this process alive.

Each SITL's output goes to ``output.log`` in its working directory; when it exits or is not
ready in time, the error says what was run and ends with the last lines it printed.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from sitl.wire import mav, mavutil

ARDUPILOT_ENV = "MISSIONPLAN_ARDUPILOT_SITL"
ARDUPILOT_DEFAULTS_ENV = "MISSIONPLAN_ARDUPILOT_DEFAULTS"
PX4_ENV = "MISSIONPLAN_PX4_SITL"
PX4_ROOTFS_ENV = "MISSIONPLAN_PX4_ROOTFS"
ROOT_ENV = "MISSIONPLAN_SITL_ROOT"
DEFAULT_ROOT = Path("/opt/missionplan-sitl")
CONVENTIONAL = {
    "ardupilot": Path("ardupilot/build/sitl/bin/arducopter"),
    "px4": Path("px4/build/px4_sitl_default/bin/px4"),
}
COPTER_DEFAULTS = Path("Tools/autotest/default_params/copter.parm")  # in ArduPilot's source tree
PX4_STARTUP = Path("init.d-posix") / "rcS"  # what PX4 runs, relative to its ROMFS directory
SHIM_SOURCE = Path(__file__).with_name("loopback_bind.c")
# how much faster than the wall clock the simulations run: stable on 2 busy cores
ARDUPILOT_SPEEDUP = 5
PX4_SPEED_FACTOR = 5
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
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)  # lat, lon, metres amsl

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
    """The SITL binary named by the environment, or None."""
    path = os.environ.get(ARDUPILOT_ENV if kind == "ardupilot" else PX4_ENV)
    return path if path and Path(path).exists() else None


def find_build(kind: str) -> str | None:
    """The SITL binary to test against: named by the environment, else at the conventional path."""
    named = binary_from_env(kind)
    if named is not None:
        return named
    conventional = Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT) / CONVENTIONAL[kind]
    return str(conventional) if conventional.is_file() and os.access(conventional, os.X_OK) else None


def missing_build(kind: str) -> str:
    """Why there is no build to test against, and how to name one (the skip message)."""
    env = ARDUPILOT_ENV if kind == "ardupilot" else PX4_ENV
    root = Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)
    return (
        f"no {kind} SITL build: set {env} to its binary, or build it at {root / CONVENTIONAL[kind]} "
        f"({ROOT_ENV} moves that root); see docs/autopilots.md"
    )


def loopback_shim() -> Path:
    """``loopback_bind.c`` compiled once per source version, in the temp directory."""
    source = SHIM_SOURCE.read_bytes()
    target = Path(tempfile.gettempdir()) / f"missionplan-loopback-{hashlib.sha256(source).hexdigest()[:12]}.so"
    if not target.exists():
        partial = target.with_suffix(f".{os.getpid()}.tmp")
        compiler = shutil.which("cc") or shutil.which("gcc")
        if compiler is None:
            raise SitlError("no C compiler (cc or gcc) to build the loopback shim the SITLs run with")
        done = subprocess.run(
            [compiler, "-shared", "-fPIC", "-O2", "-o", str(partial), str(SHIM_SOURCE), "-ldl"],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            raise SitlError(f"the loopback shim did not compile: {done.stderr.strip()}")
        partial.replace(target)  # atomic: parallel test workers never load a half-written file
    return target


def _spawn(
    kind: str,
    command: list[str],
    workdir: Path,
    url: str,
    home: tuple[float, float, float],
    env: Mapping[str, str] | None = None,
) -> RunningSitl:
    env = dict(env if env is not None else os.environ)
    env["LD_PRELOAD"] = " ".join(filter(None, [str(loopback_shim()), env.get("LD_PRELOAD")]))
    with (workdir / "output.log").open("wb") as log:  # the child keeps its own copy of the descriptor
        process = subprocess.Popen(
            command, cwd=workdir, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
    return RunningSitl(kind, process, url, workdir, command, home)


def copter_defaults(binary: str) -> Path | None:
    """copter.parm from the source tree the binary was built in (``build/sitl/bin/arducopter``)."""
    named = os.environ.get(ARDUPILOT_DEFAULTS_ENV)
    if named:
        return Path(named)
    tree = Path(binary).resolve().parents[3] if len(Path(binary).resolve().parents) > 3 else None
    found = tree / COPTER_DEFAULTS if tree is not None else None
    return found if found is not None and found.is_file() else None


def start_ardupilot(
    binary: str,
    home: tuple[float, float, float],
    instance: int = 0,
    *,
    speedup: int = ARDUPILOT_SPEEDUP,
    params: Mapping[str, float] | None = None,
) -> RunningSitl:
    """ArduCopter with its built-in multicopter physics, from a fresh eeprom, with the autotest's
    copter defaults and ``params`` over them; MAVLink on TCP 127.0.0.1:5760 + 10 * instance."""
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-arducopter-"))
    lat, lon, alt = home
    defaults = [str(p) for p in [copter_defaults(binary)] if p is not None]
    if params:
        extra = workdir / "missionplan.parm"
        extra.write_text("".join(f"{name} {value:g}\n" for name, value in params.items()))
        defaults.append(str(extra))
    command = [
        binary,
        "--model",
        "+",
        "--speedup",
        str(speedup),
        "-I",
        str(instance),
        "--home",
        f"{lat},{lon},{alt},0",
        "--wipe",
    ]
    if defaults:
        command += ["--defaults", ",".join(defaults)]
    sitl = _spawn("ardupilot", command, workdir, f"tcp:127.0.0.1:{5760 + 10 * instance}", home)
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


def start_px4(
    binary: str, home: tuple[float, float, float], instance: int = 0, *, speed_factor: int = PX4_SPEED_FACTOR
) -> RunningSitl:
    """PX4 with the SIH quadrotor (simulation in hardware, in-process, lock-step)."""
    rootfs = px4_rootfs(binary)
    workdir = Path(tempfile.mkdtemp(prefix="missionplan-px4-"))
    lat, lon, alt = home
    env = dict(
        os.environ,
        PX4_SIM_MODEL="sihsim_quadx",
        PX4_SIMULATOR="sihsim",
        PX4_SYS_AUTOSTART="10040",
        PX4_HOME_LAT=str(lat),
        PX4_HOME_LON=str(lon),
        PX4_HOME_ALT=str(alt),
        PX4_SIM_SPEED_FACTOR=str(speed_factor),
    )
    command = [binary, "-i", str(instance), "-d", str(rootfs)]  # -d: no interactive shell
    sitl = _spawn("px4", command, workdir, "udpin:127.0.0.1:14550", home, env)
    _wait_ready(sitl, timeout=60.0)
    return sitl


def _wait_ready(sitl: RunningSitl, timeout: float) -> None:
    """Heartbeat first, then a home position (asked for each second); on failure, say what ran and what it printed."""
    deadline = time.monotonic() + timeout
    conn = None
    asked = 0.0
    try:
        while time.monotonic() < deadline:
            if sitl.process.poll() is not None:
                raise SitlError(
                    f"{sitl.kind} SITL exited with code {sitl.process.returncode}; {sitl.describe()}; "
                    f"its last output:\n{sitl.output_tail()}"
                )
            try:
                with contextlib.redirect_stdout(sys.stderr):  # pymavlink prints its TCP retries
                    conn = conn or mavutil.mavlink_connection(sitl.url, source_system=254)
            except OSError:
                time.sleep(0.5)
                continue
            if conn.target_system and time.monotonic() - asked > 1.0:
                asked = time.monotonic()
                conn.mav.command_long_send(
                    conn.target_system,
                    1,
                    mav.MAV_CMD_REQUEST_MESSAGE,
                    0,
                    mav.MAVLINK_MSG_ID_HOME_POSITION,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            msg = conn.recv_match(type=["HEARTBEAT", "HOME_POSITION"], blocking=True, timeout=1.0)
            if msg is not None and msg.get_type() == "HEARTBEAT" and not conn.target_system:
                conn.target_system = msg.get_srcSystem()
            if msg is not None and msg.get_type() == "HOME_POSITION" and (msg.latitude or msg.longitude):
                return
        raise SitlError(
            f"{sitl.kind} SITL not ready (no home position on {sitl.url}) within {timeout:g} s; "
            f"{sitl.describe()}; its last output:\n{sitl.output_tail()}"
        )
    except BaseException:
        sitl.stop()
        raise
    finally:
        if conn is not None:
            conn.close()

"""``missionplan fly-batch OUT``: fly every mission of a batch at its departure time, at once.

    missionplan fly-batch OUT [--vehicles emulator|ardupilot-sitl] [--autopilot ardupilot|px4]
                              [--speedup K] [--stagger S] [--timeout S] [--quiet]

Reads OUT/results.jsonl (``missionplan batch``), starts one vehicle per planned mission at its home (the
bundled emulator, or a real ArduCopter SITL instance 1..N: instance 0 stays free for other users),
flies them with ``missionplan.workflow.fleet`` and writes OUT/tracks/ID.csv (t_s, lat, lon, alt_rel_m,
alt_amsl_m) and OUT/fleet.json (each mission's departure, flown duration and landing; the smallest
separation). Every socket is on loopback. Exit 0 when every mission landed; else the worst error's code.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import socket
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from missionplan.batch.run import RESULTS, read_results
from missionplan.errors import BadInput, ExitCode, MissionPlanError
from missionplan.workflow.fleet import FleetFlight, MissionFlight, departure_offsets, fly_fleet

VEHICLES = ("emulator", "ardupilot-sitl")
DIALECTS = ("ardupilot", "px4")
SITL_PORT = 5760  # ArduPilot SITL's SERIAL0 TCP port for instance 0; instance i listens on + 10 i
TRACK_FIELDS = ("t_s", "lat", "lon", "alt_rel_m", "alt_amsl_m")


class NoVehicle(MissionPlanError):
    exit_code = ExitCode.NO_VEHICLE


def fly_batch_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="missionplan fly-batch",
        description="Fly every planned mission of a batch at its departure time, all at once, on emulators or "
        "real ArduCopter SITLs; writes OUT/tracks/ID.csv and OUT/fleet.json.",
    )
    p.add_argument("out", metavar="OUT", help="the batch's --out directory (with results.jsonl)")
    p.add_argument(
        "--vehicles",
        choices=VEHICLES,
        default="emulator",
        help="the bundled emulator (default), or one real ArduCopter SITL per mission (instances 1..N)",
    )
    p.add_argument(
        "--autopilot", choices=DIALECTS, default="ardupilot", help="the emulator's dialect (default ardupilot)"
    )
    p.add_argument(
        "--speedup", type=float, default=1.0, metavar="K", help="simulation speed-up, the same for all (default 1)"
    )
    p.add_argument(
        "--stagger",
        type=float,
        metavar="S",
        help="depart S seconds apart in file order, setting the lines' departure times aside (default: those times, "
        "else all at once)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="wall seconds the flight may take after the start (default: from the plans' lengths)",
    )
    p.add_argument("--connect-timeout", type=float, default=30.0, metavar="S", help="per vehicle (default 30)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def run_fly_batch(args: argparse.Namespace) -> int:
    progress = _printer(args.quiet)
    try:
        docs = _planned(Path(args.out), None if args.quiet else _warn)
        _check(args)
        departures = departure_offsets(docs, args.stagger)
        with ExitStack() as stack:
            vehicles = stack.enter_context(_vehicles(args, docs, progress))
            fleet = fly_fleet(
                docs,
                vehicles,
                departures=departures,
                speedup=args.speedup,
                timeout=args.timeout,
                connect_timeout=args.connect_timeout,
                progress=progress,
            )
        _write(Path(args.out), fleet)
    except MissionPlanError as exc:
        print(f"missionplan fly-batch: error: {exc}", file=sys.stderr)
        return exc.exit_code
    for m in fleet.missions:
        if m.error:
            print(f"missionplan fly-batch: error: {m.id}: {m.error}", file=sys.stderr)
    if not args.quiet:
        print(summary_line(fleet))
    return fleet.exit_code


def _warn(message: str) -> None:
    print(f"missionplan fly-batch: warning: {message}", file=sys.stderr)


def _printer(quiet: bool) -> Callable[[str], None] | None:
    """A line per event on a terminal; nothing under --quiet or into a file."""
    if quiet or not sys.stderr.isatty():
        return None
    return lambda line: print(line, file=sys.stderr, flush=True)


def _check(args: argparse.Namespace) -> None:
    if args.speedup <= 0:
        raise BadInput(f"--speedup must be positive, not {args.speedup:g}")
    if args.vehicles == "ardupilot-sitl" and args.speedup != int(args.speedup):
        raise BadInput(f"ArduPilot SITL takes a whole --speedup, not {args.speedup:g}")
    if args.stagger is not None and args.stagger < 0:
        raise BadInput(f"--stagger must not be negative, not {args.stagger:g}")
    if args.timeout is not None and args.timeout <= 0:
        raise BadInput(f"--timeout must be positive, not {args.timeout:g}")


def _planned(out: Path, warn: Callable[[str], None] | None) -> list[dict[str, Any]]:
    """The results lines that were planned within their constraints, in file order."""
    if not (out / RESULTS).is_file():
        raise BadInput(f"no {out / RESULTS}: run missionplan batch --out {out} first")
    docs: list[dict[str, Any]] = []
    for doc in read_results(out / RESULTS):
        if "error" in doc or not doc.get("constraints", {}).get("ok"):
            if warn is not None:
                warn(f"{doc['id']}: not planned within its constraints; not flown")
            continue
        docs.append(doc)
    if not docs:
        raise BadInput(f"no planned mission in {out / RESULTS}")
    return docs


def _home(doc: dict[str, Any]) -> tuple[float, float, float]:
    origin = doc["frame"]["origin"]
    return float(origin["lat"]), float(origin["lon"]), float(doc.get("params", {}).get("home_amsl") or 0.0)


@contextmanager
def _vehicles(
    args: argparse.Namespace, docs: Sequence[dict[str, Any]], progress: Callable[[str], None] | None
) -> Iterator[list[str]]:
    """One vehicle per mission at its home; their URLs, and stopped on leaving."""
    with ExitStack() as stack:
        if args.vehicles == "emulator":
            from sitl.emulator import VehicleEmulator

            urls = []
            for doc in docs:
                # port 0: the kernel picks a free port and the emulator keeps it bound
                emulator = VehicleEmulator("udpin:127.0.0.1:0", args.autopilot, _home(doc), speedup=args.speedup)
                stack.callback(emulator.stop)
                emulator.start()
                urls.append(f"udpout:127.0.0.1:{emulator.port}")
            yield urls
        else:
            yield _start_sitls(stack, docs, int(args.speedup), progress)


def _start_sitls(
    stack: ExitStack, docs: Sequence[dict[str, Any]], speedup: int, progress: Callable[[str], None] | None
) -> list[str]:
    from sitl.launch import SitlError, find_build, missing_build, start_ardupilot

    binary = find_build("ardupilot")
    if binary is None:
        raise NoVehicle(missing_build("ardupilot"))
    instances = list(range(1, len(docs) + 1))  # instance 0 stays free for whoever else runs a SITL
    busy = [i for i in instances if _listening(SITL_PORT + 10 * i)]
    if busy:
        ports = ", ".join(str(SITL_PORT + 10 * i) for i in busy)
        raise NoVehicle(f"SITL instance port(s) {ports} already in use on 127.0.0.1 (another SITL running?)")
    started: list[Any] = [None] * len(docs)
    errors: list[str] = []

    def start(k: int) -> None:
        try:
            started[k] = start_ardupilot(binary, _home(docs[k]), instance=instances[k], speedup=speedup)
        except (SitlError, OSError) as exc:
            errors.append(f"SITL instance {instances[k]}: {exc}")

    if progress:
        progress(f"fly-batch: starting {len(docs)} ArduCopter SITL instances")
    threads = [threading.Thread(target=start, args=(k,), daemon=True) for k in range(len(docs))]
    for thread in threads:  # at once: each takes a while to boot
        thread.start()
    for thread in threads:
        thread.join()
    for sitl in started:
        if sitl is not None:
            stack.callback(sitl.stop)
    if errors:
        raise NoVehicle("; ".join(errors))
    return [sitl.url for sitl in started]


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.settimeout(0.5)
        return sock.connect_ex(("127.0.0.1", port)) == 0


def track_path(out: Path, ident: str) -> Path:
    """OUT/tracks/ID.csv, with an id made safe as a file name."""
    return out / "tracks" / (re.sub(r"[^A-Za-z0-9._-]", "_", ident) + ".csv")


def _write(out: Path, fleet: FleetFlight) -> None:
    try:
        (out / "tracks").mkdir(parents=True, exist_ok=True)
        for m in fleet.missions:
            _write_track(track_path(out, m.id), m)
        (out / "fleet.json").write_text(json.dumps(fleet.to_dict(), indent=2) + "\n")
    except OSError as exc:
        raise BadInput(f"cannot write to {out}: {exc.strerror or exc}") from None


def _write_track(path: Path, flight: MissionFlight) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TRACK_FIELDS)
        for s in flight.samples:
            writer.writerow([f"{s.t:.3f}", f"{s.lat:.7f}", f"{s.lon:.7f}", f"{s.alt_rel:.3f}", f"{s.alt_amsl:.3f}"])


def summary_line(fleet: FleetFlight) -> str:
    landed = sum(m.landed for m in fleet.missions)
    sep = fleet.separation
    text = f"fly-batch: {landed}/{len(fleet.missions)} landed"
    if sep.three_d is None:
        return text + "; no two vehicles airborne together"
    parts = []
    for name, s in (("3-D", sep.three_d), ("horizontal", sep.horizontal), ("vertical", sep.vertical)):
        if s is not None:
            parts.append(f"{name} {s.metres:.1f} m ({s.pair[0]}-{s.pair[1]} at t = {s.t:.1f} s)")
    return text + "; smallest separation: " + ", ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    return run_fly_batch(fly_batch_parser().parse_args(argv))


__all__ = ["fly_batch_parser", "main", "run_fly_batch", "summary_line", "track_path"]

"""The seam for ``missionplan --upload sitl[:px4|:ardupilot]``: an emulator on a free loopback port.

The emulator binds the port itself (port 0: the kernel picks one nothing holds, and it stays held)
and the ground station sends to it, so two runs at once (parallel test workers) cannot meet on one
port, as they could when a port found free was released and bound again later.

The product never imports ``sitl``; the CLI hands this launcher to its vehicle connection, which
calls it when the URL names the emulator and listens where it says.
"""

from __future__ import annotations

import socket
from collections.abc import Callable

from sitl.emulator import DIALECTS, VehicleEmulator


def free_udp_port() -> int:
    """A port free now; another process may bind it once this returns (prefer binding port 0 yourself)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def start_emulator(url: str, home: tuple[float, float]) -> tuple[str, Callable[[], None]]:
    """Start the emulator that ``url`` (``sitl``, ``sitl:px4``, ``sitl:ardupilot``) names at ``home``;
    returns the URL a ground station listens on and the function that stops it."""
    dialect = url.partition(":")[2] or "px4"
    if dialect not in DIALECTS:
        raise ValueError(f"unknown emulator dialect {dialect!r}: use sitl, sitl:px4 or sitl:ardupilot")
    emulator = VehicleEmulator("udpin:127.0.0.1:0", dialect, (home[0], home[1], 0.0)).start()
    return f"udpout:127.0.0.1:{emulator.port}", emulator.stop

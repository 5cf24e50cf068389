"""What the commands show on a terminal while they work: one status line, rewritten in place.

Shared by the main command (``command``) and ``missionplan batch`` (``batch``), so that neither
command's module imports the other.
"""

from __future__ import annotations

import time
from typing import TextIO


class TerminalProgress:
    """One status line on stderr, rewritten in place, at most ten times a second."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.last = 0.0
        self.shown = False

    def __call__(self, message: str) -> None:
        now = time.monotonic()
        if now - self.last >= 0.1:
            self.stream.write(f"\r\033[K{message}")
            self.stream.flush()
            self.last, self.shown = now, True

    def done(self) -> None:
        if self.shown:
            self.stream.write("\r\033[K")
            self.stream.flush()

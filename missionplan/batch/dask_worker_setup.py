"""Preloaded into the workers of the LocalCluster that ``--engine dask`` starts: Ctrl-C in the
terminal reaches every process of the group, and is the driver's to handle (it closes the
cluster); a worker that took it would print Dask's KeyboardInterrupt tracebacks."""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

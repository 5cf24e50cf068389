"""One worker thread that runs the commands' jobs one at a time, in the order they were given.

So ``missionplan plan; missionplan upload; missionplan save out.json`` in one ``--cmd`` works
unattended: each job starts when the one before it has finished, and MAVProxy's loop, which
only queues them, never waits. A job that fails says why in one line and the next one runs
(each job checks what it needs: ``upload`` with no plan says so); nothing reaches MAVProxy's
console as a traceback.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

from missionplan.errors import MissionPlanError


@dataclass(frozen=True)
class Job:
    name: str  # as the user typed it, for messages: "plan", "save out.json"
    run: Callable[[], None]


class JobQueue:
    def __init__(self, say: Callable[[str], None], name: str = "missionplan") -> None:
        self.say = say
        self._jobs: queue.Queue[Job | None] = queue.Queue()
        self._lock = threading.Lock()
        self._waiting: list[str] = []
        self.current: str | None = None
        self.done = 0  # jobs finished, failed or not
        self.failed = 0
        self._idle = threading.Condition(self._lock)
        self._thread = threading.Thread(target=self._loop, name=f"{name} jobs", daemon=True)
        self._thread.start()

    def submit(self, name: str, run: Callable[[], None]) -> None:
        with self._lock:
            self._waiting.append(name)
        self._jobs.put(Job(name, run))

    @property
    def waiting(self) -> list[str]:
        """The jobs not started yet, in order."""
        with self._lock:
            return list(self._waiting)

    def wait_idle(self, timeout: float) -> bool:
        """True once every job submitted so far has finished (within ``timeout`` s)."""
        with self._idle:
            return self._idle.wait_for(lambda: not self._waiting and self.current is None, timeout)

    def stop(self, timeout: float = 5.0) -> None:
        """Finish the job running, drop the others."""
        with self._lock:
            self._waiting.clear()
        self._jobs.put(None)
        self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            with self._lock:
                if job.name not in self._waiting:  # dropped by stop()
                    continue
                self._waiting.remove(job.name)
                self.current = job.name
            try:
                job.run()
            except MissionPlanError as exc:
                self.failed += 1
                self.say(f"missionplan {job.name}: {exc}")
            except Exception as exc:  # a bug of ours must not end the worker, nor show as a traceback
                self.failed += 1
                self.say(f"missionplan {job.name} failed: {type(exc).__name__}: {exc}")
            finally:
                with self._idle:
                    self.current = None
                    self.done += 1
                    self._idle.notify_all()


__all__ = ["Job", "JobQueue"]

"""The MAVProxy module itself (``module load missionplan``): the only part that imports MAVProxy.

``missionplan.init(mpstate)`` builds it. Its hooks, all in MAVProxy's thread: the ``missionplan``
command (queues a job), ``mavlink_packet`` (feeds the bridge the target vehicle's messages),
``idle_task`` (sends what the worker queued, runs what it asked to run here), ``unload``.
"""

from __future__ import annotations

import sys
from typing import Any

from MAVProxy.modules.lib import mp_module  # type: ignore[import-untyped]

from missionplan.frontends.mavproxy.bridge import MavproxyBridge
from missionplan.frontends.mavproxy.plugin import Plugin
from missionplan.frontends.mavproxy.settings import SETTINGS

VERBS = "<city|goal|set|plan|upload|save|status|then>"


def _slipmap() -> Any:
    # needs wx: imported only once the map module is loaded
    from MAVProxy.modules.mavproxy_map import mp_slipmap  # type: ignore[import-untyped]

    return mp_slipmap


class MissionPlanModule(mp_module.MPModule):  # type: ignore[misc]
    def __init__(self, mpstate: Any) -> None:
        super().__init__(
            mpstate, "missionplan", "plan 3D paths over a city's buildings, upload them verified", public=True
        )
        self.bridge = MavproxyBridge(lambda: self.mpstate.master(), url="MAVProxy's link")
        self.plugin = Plugin(
            self.bridge,
            self._say,
            modules=self.mpstate.module,
            click=lambda: self.mpstate.click_location,
            run_command=self.mpstate.input_queue.put,
            slipmap=_slipmap,
        )
        names = " ".join(SETTINGS)
        self.add_command(
            "missionplan",
            self.plugin.command,
            "plan and upload over a city's buildings",
            [VERBS, "city (FILENAME)", "save (FILENAME)", f"set <{names.replace(' ', '|')}>"],
        )

    def _say(self, text: str) -> None:
        # one write with its newline: said from the worker's thread while MAVProxy prints from its
        # own, print()'s separate write of the newline let another line run into ours
        sys.stdout.write(text + "\n")
        sys.stdout.flush()  # MAVProxy's stdout may be a pipe (--non-interactive under a supervisor)

    def mavlink_packet(self, m: Any) -> None:
        self.bridge.on_message(m)

    def idle_task(self) -> None:
        self.bridge.flush()

    def unload(self) -> None:
        self.plugin.stop()
        super().unload()


def init(mpstate: Any, **_kwargs: Any) -> MissionPlanModule:
    return MissionPlanModule(mpstate)

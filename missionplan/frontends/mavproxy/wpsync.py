"""Keep MAVProxy's ``wp`` and ``fence`` modules out of a transfer, then tell ``wp`` the new mission.

Both are ``MissionItemProtocolModule``s (``MAVProxy/modules/lib/mission_item_protocol.py``):
passive unless they run a transfer of their own (``wp list``/``save``/``load``), but then they
take every MISSION_COUNT and MISSION_ITEM of their mission type as theirs and re-request what
they miss every 2 s, which would mix with ours (PX4 ends a download on any request out of
order). While missionplan transfers, ``pause`` ends a transfer of theirs in progress, hides
the transfer messages of their mission type from them (so they neither answer nor call the
mission "stale"), and makes their list and send commands say they are paused; ``resume``
undoes it. ``feed`` then puts the
mission the vehicle holds (read back) into ``wp``'s loader, so ``wp show``, ``wp status`` and
the map show it at once, as ``wp list`` (which fetches it again) does. All run in MAVProxy's
thread (``MavproxyBridge.in_main``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from missionplan.mission.items import Frame, MissionItem

PAUSED = ("request_list_send", "send_all_items")  # what `list`, `save`, `load`, `clear`... go through
TRANSFER = frozenset(
    {"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"}
)


def pause(module: Any, say: Callable[[str], None]) -> Callable[[], None]:
    """Stop ``module``'s own transfers until the returned function is called."""
    name = getattr(module, "name", "wp")
    if getattr(module, "wp_op", None) is not None or getattr(module, "loading_waypoints", False):
        say(f"missionplan: stopped the {name} module's transfer in progress (it would mix with this one)")
    _idle(module)

    def refuse(*_args: Any, **_kwargs: Any) -> None:
        _idle(module)
        say(f"missionplan: the {name} module is paused while missionplan talks to the vehicle; try again after")

    own_type = module.mav_mission_type() if hasattr(module, "mav_mission_type") else 0
    hear = module.mavlink_packet

    def filtered(msg: Any) -> None:
        if msg.get_type() in TRANSFER and getattr(msg, "mission_type", 0) == own_type:
            return  # ours: this module would take it for a transfer of its own
        hear(msg)

    replaced = {"mavlink_packet": filtered, **dict.fromkeys(PAUSED, refuse)}
    shadowed = [attr for attr in replaced if attr in vars(module)]  # already set on the instance: leave them
    for attr, fn in replaced.items():
        if attr not in shadowed:
            setattr(module, attr, fn)

    def resume() -> None:
        for attr in replaced:
            if attr not in shadowed and attr in vars(module):
                delattr(module, attr)

    return resume


def _idle(module: Any) -> None:
    module.wp_op = None
    module.loading_waypoints = False
    module.wp_requested = {}
    module.wp_received = {}
    loader = module.wploader
    loader.expected_count = loader.count()  # else its idle task asks the vehicle for the "missing" ones


def feed(module: Any, held: Sequence[MissionItem], mavlink: Any, target: tuple[int, int]) -> None:
    """Put ``held`` (the vehicle's mission, as read back) into the ``wp`` module's loader."""
    loader = module.wploader
    loader.clear()
    for it in held:
        positional = it.frame != Frame.MISSION
        loader.add(
            mavlink.MAVLink_mission_item_message(
                target[0],
                target[1],
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x / 1e7 if positional else 0.0,
                it.y / 1e7 if positional else 0.0,
                it.z,
                it.mission_type,
            )
        )
    loader.expected_count = len(held)
    loader.last_change = time.time()  # the map redraws the mission when this changes


__all__ = ["feed", "pause"]

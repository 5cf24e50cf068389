"""The mission workflow every front end shares: plan, mission, failsafe-RTL check, upload, verify.

``sequence.run_mission`` does it in the order the CLI shows; ``steps`` holds each step;
``options`` the mission options (end, fence, RTL altitude, ...).

May import planning, safety, mission and the vehicle layer. Must not import a front end
(``missionplan.frontends``, ``missionplan.views``).
"""

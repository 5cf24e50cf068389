"""Flight safety of a planned path: corner stops, the failsafe RTL, the corridor fence, operational volumes.

Each module judges or bounds a path as geometry (ENU metres): ``corners`` where a vehicle cuts a
turn, ``rtl`` where a straight return would go, ``fence`` the corridor the vehicle must stay in,
``volumes`` the 4-D space a flight occupies.

May import ``geo`` and the neutral modules. Must not import ``missionplan.vehicle`` or a front end.
"""

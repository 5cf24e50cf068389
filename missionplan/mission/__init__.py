"""Missions as the autopilots store them: ``items`` (MAVLink mission items from a path), ``files``
(QGroundControl ``.plan`` and ``.waypoints``).

This is what the vehicle layer is handed. May import the neutral modules (``errors``,
``autopilots``); must not import ``missionplan.vehicle``, a planner or a front end.
"""

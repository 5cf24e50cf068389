"""Planning: from a city file and two end points to a checked path, never touching a vehicle.

``pipeline`` is the problem (load a city, build the map, call a planner, prune, check, measure);
``params`` its options; ``endpoints`` where the path starts and ends; ``constraints`` the turn,
range and altitude limits and the pruning under them; ``reroute`` and ``short_legs`` the repairs;
``metrics`` what a path measures; ``terrain`` the altitudes over a DEM.

May import ``geo``, ``missionplan.planners``, ``missionplan.safety``, ``missionplan.mission`` and the
neutral modules (``errors``, ``autopilots``). Must not import ``missionplan.vehicle`` or a front end.
"""

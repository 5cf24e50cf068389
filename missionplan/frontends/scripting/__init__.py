"""The scripting front end for vehicles: ``missionplan.connect(...)`` (``scripting.vehicle``).

``missionplan.plan`` and ``missionplan.load`` come from ``missionplan.planning``; this package adds
the connected vehicle. May import the workflow and everything below it; no other front end.
"""

"""The ways in: the command line (``cli``), the MAVProxy module (``mavproxy``) and the scripting
API's connected vehicle (``scripting``; ``missionplan.plan`` itself is the planning package's).

Each drives the shared workflow (``missionplan.workflow``) and everything below it. They stand
side by side: none imports another, and nothing outside this package imports them.
"""

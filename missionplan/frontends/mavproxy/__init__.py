"""missionplan as a MAVProxy module: ``module load missionplan`` in MAVProxy 1.8.

MAVProxy's loader imports the ``missionplan`` package and calls ``missionplan.init(mpstate)``,
which builds ``module.MissionPlanModule`` (the only part that imports MAVProxy). The rest is
MAVProxy-independent and tested on its own:

- ``link``: the mission protocol over MAVProxy's own vehicle link. ``MavproxyBridge`` is fed
  every message by the module's ``mavlink_packet`` hook and sends from MAVProxy's thread
  (``idle_task``); ``MavproxyLink`` gives ``missionplan.vehicle.protocol.transfer`` the ``Link`` it
  expects; ``MavproxySession`` is the ``Session`` the workflow uploads through.
- ``worker``: one thread running the commands' jobs in the order given, so that ``upload``
  after ``plan`` waits for that plan and MAVProxy's loop never waits for either.
- ``plugin``: the ``missionplan`` commands; ``settings``: their options, with the CLI's names
  and defaults; ``wpsync``: keeping MAVProxy's ``wp`` module out of the way, then telling it
  the new mission; ``draw``: the route and the buildings near it on MAVProxy's map.

Commands (all usable in ``mavproxy.py --cmd "...; ..."``, unattended, before the first heartbeat):

    missionplan city FILE             load a city file, any format --city reads (buildings used, rejected)
    missionplan goal LAT LON [ALT]    the goal; ``missionplan goal click``: the map's last click
    missionplan set [NAME VALUE]      planner and mission options (the CLI's), shown as a table
    missionplan plan                  plan from the vehicle's home to the goal; the report
    missionplan upload                upload through MAVProxy's link, read back and compare
    missionplan save FILE             .json (the --json document), .plan, .waypoints, .geojson (volumes)
    missionplan status                city, goal, last plan, last upload, the jobs waiting
    missionplan then COMMAND...       a MAVProxy command, once the jobs before it are done
"""

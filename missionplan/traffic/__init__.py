"""Many vehicles, one sky: when a mission's vehicle is where (``timing``), the 4-D volumes it
reserves (``intents``, ASTM F3548 operational intents) and where reservations meet (``conflicts``).

The planning side: it reads plans, never the vehicle link or a front end. ``missionplan batch
--deconflict`` (``batch.deconflict``) resolves the conflicts; ``workflow.fleet`` flies the missions
together.
"""

"""The ground: DEM files (``dem``), the bilinear ground grid (``ground``), the column map's floors
and ceilings over it (``columns``, with its C kernel ``_terrain``) and exact clearance to it
(``clearance``). Part of ``geo``: it imports nothing of ``missionplan``.
"""

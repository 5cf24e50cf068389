"""The paper's comparative study: synthetic cities (``citygen``), its six scenarios (``scenarios``),
the comparison runs (``compare``) and their figures (``figures``).

May import planning and ``missionplan.batch`` (its runs are batch work); no vehicle, no front end.
"""

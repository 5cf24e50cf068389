"""``python -m missionplan.batch``: the batch command on its own (also ``missionplan batch``)."""

from missionplan.batch.cli import main

raise SystemExit(main())

"""``python -m missionplan.batch``: the batch command on its own (also ``missionplan batch``)."""

from missionplan.frontends.cli.batch import main

raise SystemExit(main())

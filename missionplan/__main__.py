from missionplan.cli import main

raise SystemExit(main())

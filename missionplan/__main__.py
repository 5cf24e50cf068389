from missionplan.cli.command import main

raise SystemExit(main())

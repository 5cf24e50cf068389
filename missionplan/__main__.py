from missionplan.frontends.cli.command import main

raise SystemExit(main())

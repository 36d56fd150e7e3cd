from weatherfit.cli import main

raise SystemExit(main())

from selfevo_lite.cli import main

raise SystemExit(main())

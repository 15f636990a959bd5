from mavtraj.cli import main

raise SystemExit(main())

"""``python -m ocp ...`` is ``cycleopt ...``."""

from ocp.app.cli import main

raise SystemExit(main())

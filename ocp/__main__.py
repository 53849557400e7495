"""``python -m ocp ...`` is ``cycleopt ...``."""

import sys

try:
    from ocp.app.cli import entry
except KeyboardInterrupt:  # Ctrl-C while the first modules are imported
    print("interrupted", file=sys.stderr)
    raise SystemExit(130) from None

entry()

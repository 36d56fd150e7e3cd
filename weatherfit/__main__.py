"""``python -m weatherfit``: see :mod:`weatherfit.cli`."""
from weatherfit.cli import main

raise SystemExit(main())

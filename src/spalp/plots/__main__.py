"""``python -m spalp.plots RUN_OR_SWEEP_DIR [--out DIR]``."""

from spalp.plots.cli import main

raise SystemExit(main())

"""``python -m runner``: the command line (see runner.cli)."""

import sys

from runner.cli import main

sys.exit(main())

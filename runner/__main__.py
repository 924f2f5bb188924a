"""``python -m runner``: the command line (see runner.cli)."""

from .common.process import console_main

console_main()

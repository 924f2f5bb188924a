"""``python -m runner``: the command line (see runner.cli)."""

from .cli import console_main

console_main()

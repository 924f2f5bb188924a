"""``python -m runner`` and the ``auvtf`` console script: the command line (see runner.cli).

Ctrl-C is handled from here on: the SIGINT handler of ``runner.common.interrupt`` (which only
sets a flag) is installed before anything heavy is imported, so an interrupt during the imports
(numpy turns a KeyboardInterrupt into an ImportError) ends in the same one line and exit status
130 as one at any later moment (``runner.cli.main``).
"""

from __future__ import annotations

from typing import NoReturn

from .common import interrupt


def main() -> NoReturn:
    interrupt.install()
    interrupt.event("start")
    try:
        from .cli import console_main
    except BaseException:
        if not interrupt.pending():
            raise
        _exit_interrupted()
    console_main()


def _exit_interrupted() -> NoReturn:
    """An interrupt during the imports: the one line, exit 130 (without pythonfmu's destructors)."""
    import sys

    from .common.process import exit_process
    interrupt.ignore()
    print(interrupt.AT_START, file=sys.stderr)
    exit_process(130)


if __name__ == "__main__":
    main()

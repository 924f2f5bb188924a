"""Ctrl-C (SIGINT) in the runner: stop at the next safe point, one line, exit status 130.

Python's default handler raises KeyboardInterrupt wherever the program happens to be: inside an
import (numpy turns it into a misleading ImportError), inside the ``finally`` that removes a
temporary file, between writing a result and renaming it. ``install()`` (``runner.__main__``
calls it first, before anything heavy is imported) replaces it by a handler that only sets
``FLAG[0]``; the runner acts on the flag where that is safe:

- ``check(message)`` raises ``Interrupted(message)`` if an interrupt is pending; the commands
  call it between their stages, the FMU build between FMUs;
- the master's stepping loop reads ``FLAG[0]`` (the same list) once per communication point and
  keeps the rows computed so far (``runner.cosim.master``);
- ``commit()`` is a command's point of no return: its results are complete in temporary files
  and about to be renamed to their final names. An interrupt that arrived before raises there
  (the caller keeps the rows as ``.partial`` files, no final file is touched); from then on
  SIGINT is ignored and the command completes normally (exit 0): an interrupt that comes after
  the results are in place is too late to undo them;
- the command line turns ``Interrupted``, and any other exception raised while an interrupt is
  pending, into one line on stderr and exit status 130 (``runner.cli.main``).

A second SIGINT in the process that installed the handler raises KeyboardInterrupt at once (for
an FMU that hangs), unless the process is inside ``shielded()`` (writing the partial files).
Processes forked from it (the study's workers) inherit the handler, but there every SIGINT only
sets the flag: the parent forwards its own interrupt to them, and a Ctrl-C in the terminal
reaches both.

Test hook (nothing happens unless the variables are set; ``tests/test_interrupt.py``):
``AUVTF_TEST_EVENTS=PATH`` appends one line per event to PATH (a file or a pipe, e.g.
``/dev/fd/N``), from every process of the command: ``start``, ``imported ...``, ``rows K
<run>``, ``writing``, ``committing`` ... (the names are where ``event`` is called) and
``sigint`` when the handler receives the first interrupt. ``AUVTF_TEST_HOLD=EVENT`` makes a
process that emits exactly EVENT wait there until an interrupt has arrived (at most
``HOLD_TIMEOUT`` seconds), so a test can send SIGINT at that event without racing the program.

Imports only the standard library.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator, List, Optional

from .errors import Interrupted

#: ``FLAG[0]`` is True once an interrupt has arrived (shared with the master's stepping loop).
FLAG: List[bool] = [False]
#: What the command line prints for an interrupt that did not come with its own message.
DEFAULT_MESSAGE = "interrupted"
#: Where an interrupt during start-up (imports, parsing the command line) leaves things.
AT_START = "interrupted at start-up; nothing written"

EVENTS_ENV = "AUVTF_TEST_EVENTS"
HOLD_ENV = "AUVTF_TEST_HOLD"
#: Longest wait of a held event for the interrupt (then the program goes on).
HOLD_TIMEOUT = 60.0

_owner: Optional[int] = None        # pid of the process that installed the handler
_shield = [0]                       # depth of shielded() sections
_events_fd: Optional[int] = None   # opened once (forked workers share the parent's)


def _handler(signum: int, frame: Any) -> None:
    if not FLAG[0]:
        FLAG[0] = True
        if os.getpid() == _owner:
            event("sigint")
        return
    if os.getpid() == _owner and not _shield[0]:
        raise KeyboardInterrupt


def install() -> None:
    """Handle SIGINT by the flag from now on, in this process (the command line's entry point)."""
    global _owner
    _owner = os.getpid()
    signal.signal(signal.SIGINT, _handler)


def installed() -> bool:
    """True in the process that called ``install`` and in processes forked from it."""
    return _owner is not None and signal.getsignal(signal.SIGINT) is _handler


def pending() -> bool:
    """An interrupt has arrived."""
    return FLAG[0]


def check(message: str = DEFAULT_MESSAGE) -> None:
    """Raise ``Interrupted(message)`` if an interrupt has arrived."""
    if FLAG[0]:
        raise Interrupted(message)


def commit(message: str = "interrupted before the results were written") -> None:
    """The point of no return of a command (see the module docstring): raise ``Interrupted`` if
    an interrupt is pending, else ignore SIGINT from now on (in the process that installed the
    handler; a forked worker goes on serving tasks and only checks)."""
    event("committing")
    check(message)
    if os.getpid() == _owner:
        ignore()


def ignore() -> None:
    """Ignore SIGINT from now on (the process is about to finish: the line is being printed, the
    exit callbacks run). No-op outside the main thread."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def shielded() -> Iterator[None]:
    """Within the block a further SIGINT only sets the flag, never raises (writing what an
    interrupted command keeps)."""
    _shield[0] += 1
    try:
        yield
    finally:
        _shield[0] -= 1


@contextmanager
def flag_for_run() -> Iterator[List[bool]]:
    """The interrupt flag for a stepping loop: ``FLAG`` itself.

    Under the command line (``install`` was called, here or in the parent of a forked worker)
    the handler is already in place. A library caller gets the handler for the duration of the
    block (the previous one is restored and the flag cleared afterwards); outside the main
    thread no handler can be installed, and the flag stays as it is.
    """
    if installed() or threading.current_thread() is not threading.main_thread():
        yield FLAG
        return
    previous = signal.signal(signal.SIGINT, _library_handler)
    try:
        yield FLAG
    finally:
        signal.signal(signal.SIGINT, previous)
        FLAG[0] = False


def _library_handler(signum: int, frame: Any) -> None:
    """``flag_for_run``'s handler: the first SIGINT sets the flag, a second raises at once."""
    if FLAG[0]:
        raise KeyboardInterrupt
    FLAG[0] = True


# --------------------------------------------------------------------------- test hook

def event(name: str) -> None:
    """Record the event ``name`` for a test (``AUVTF_TEST_EVENTS``) and hold there if it is
    ``AUVTF_TEST_HOLD``; nothing if the variables are not set."""
    global _events_fd
    path = os.environ.get(EVENTS_ENV)
    if not path:
        return
    if _events_fd is None:
        try:
            _events_fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError:
            _events_fd = -1
    if _events_fd >= 0:
        try:
            os.write(_events_fd, f"{name}\n".encode("utf-8", "replace"))
        except OSError:
            pass
    if os.environ.get(HOLD_ENV) == name:
        deadline = time.monotonic() + HOLD_TIMEOUT
        while not FLAG[0] and time.monotonic() < deadline:
            time.sleep(0.002)


def with_events(progress: Optional[Callable[[int, int], None]], label: str
                ) -> Optional[Callable[[int, int], None]]:
    """``progress`` that also records ``rows DONE <label>`` events; ``progress`` itself (None
    stays None) when no test records events."""
    if not os.environ.get(EVENTS_ENV):
        return progress

    def report(done: int, total: int) -> None:
        event(f"rows {done} {label}")
        if progress is not None:
            progress(done, total)

    return report

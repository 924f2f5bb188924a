"""How the runner's processes end: without the library destructors of pythonfmu 0.7.0.

pythonfmu's binary keeps the embedded interpreter's state in a namespace-scope shared_ptr and
also resets it from an ``__attribute__((destructor))`` function; at process exit both run, in
an order that can free the state twice ("corrupted double-linked list", SIGABRT) after all
results were written (found with valgrind by the benchmark suite; intermittent, depends on the
heap layout). A host that loaded a pythonfmu FMU therefore ends by flushing, running the Python
exit callbacks, and leaving with ``os._exit``, which skips the C++ static destructors.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from typing import NoReturn


def exit_process(status: int) -> NoReturn:
    """Flush, run the ``atexit`` callbacks (temporary directories), then ``os._exit(status)``.

    SIGINT is ignored from here on: the exit status is decided, and a Ctrl-C now would only
    interrupt the exit callbacks (a traceback, temporary directories left behind).
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)

"""Small utilities every layer of the runner may use: the error types (one exit status each),
the progress bar, text tables, how a runner process exits, Ctrl-C (``interrupt``: a flag acted on
at safe points), files written atomically (``files``), times in messages (``times``).

Imports only the standard library: never ``runner.cosim``, ``runner.study``, ``runner.checks``
or ``runner.cli``.
"""

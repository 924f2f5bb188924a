"""Small utilities every layer of the runner may use: the error types (one exit status each),
the progress bar, text tables, how a runner process exits.

Imports only the standard library: never ``runner.cosim``, ``runner.study``, ``runner.checks``
or ``runner.cli``.
"""

"""Checks of the FMUs' outputs and robustness: ``validate`` (a result against a reference,
strictly) and ``fuzz`` (random inputs and call sequences in child processes).

Imports ``runner.common``, ``runner.cosim`` and the core: never ``runner.study`` or ``runner.cli``.
Keep this file free of imports: the fuzz children (``python -m runner.checks.fuzz --child``)
load only the standard library, fmpy and ``runner.common``, never the core.
"""

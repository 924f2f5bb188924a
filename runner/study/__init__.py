"""The paper's study: ``compare`` (runs, metrics, figures, report), the metrics, the figures, the
report, the actuator floor, the command line's run summary and the README's measured tables.

Imports ``runner.common``, ``runner.cosim`` and the core: never ``runner.checks`` or ``runner.cli``.
"""

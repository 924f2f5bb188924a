"""The fmpy runner: scenarios (TOML), the co-simulation master, result files, command line.

``python -m runner build|run|info`` (or the ``auvtf`` console script); see ``runner.cli``.
Modules: ``scenarios`` (load SCENARIO arguments), ``master`` (``simulate``: the FMI master),
``results`` (atomic CSV/JSON writing, ``read_csv``), ``params`` (parameter names and types),
``errors`` (UsageError, SimulationError).
"""

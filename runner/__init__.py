"""The fmpy runner: co-simulation of the FMUs, the paper's study, checks, and the command line.

``python -m runner COMMAND`` (or the ``auvtf`` console script); see ``runner.cli``. Layers, each
importing only those below it (``tests/test_architecture.py`` holds the code to this):

- ``runner.cli``: the command line; uses every package, and nothing imports it but
  ``runner.__main__`` (the entry point, which installs the SIGINT handler of
  ``runner.common.interrupt`` before it imports the command line).
- ``runner.campaign``: many co-simulations on Dask (campaign files, draws, the engine, the
  results table, the report); uses ``runner.study`` (metrics, figure conventions), ``runner.cosim``
  and ``runner.common``, never ``runner.checks``.
- ``runner.study`` (compare, metrics, plots, report, actuator floor, README tables) and
  ``runner.checks`` (validate against references, fuzz the FMUs): each uses ``runner.cosim``,
  neither uses the other.
- ``runner.cosim``: scenarios, parameters, faults, the fmpy master, result files, the OSP export,
  the libcosim engine, building the FMUs, the plant's attitude error and the acceptance bound.
- ``runner.common``: errors, progress bar, text tables, process exit, Ctrl-C (interrupt), atomic
  files, times in messages; no other runner package.

Beneath them all the core, ``auvtf`` (``fmu_src/auvtf``), which imports nothing of the runner.
"""

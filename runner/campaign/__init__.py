"""Campaigns: many co-simulations of one base scenario (Monte Carlo draws, grids) on Dask.

``spec`` (the campaign file, checked key by key), ``draws`` (the distributions), ``plan`` (each
run's parameters, seed, scenario text and content key), ``toml_text`` (scenario documents as
TOML that reads back exactly), ``engine`` (Dask distributed: a loopback LocalCluster or an
existing cluster, the FMUs shipped to the workers, one task per co-simulation), ``store`` (one
file per finished run, the Parquet/CSV table), ``report`` (report.md, figures, replay files)
and ``command`` (``python -m runner campaign``). The studies (``studies/``) run their sweeps on
the same engine.

Imports ``runner.common``, ``runner.cosim``, ``runner.study``, the core and third-party packages
(dask/distributed, pyarrow): never ``runner.checks`` or ``runner.cli``. The core never imports
this package (nor dask).
"""

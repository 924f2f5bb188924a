"""Co-simulation: scenarios (TOML) and parameters, fault injection, the fmpy master, result
files, the exported system (``system``) as libcosim's OSP XML (``osp``) and as an SSP archive
(``ssp``) with their engines (``libcosim_engine``, ``ssp_engine``), where the FMUs are and how
they are built, and the plant's attitude error with its acceptance bound.

Imports only ``runner.common``, the core (``auvtf``) and third-party packages: never
``runner.study``, ``runner.checks`` or ``runner.cli``.
"""

"""auvtf: REMUS100 attitude models and controllers of the transverse-function / IT2-FLS paper.

Pure Python (math, random); no FMI imports. The FMU scripts and the runner build on it.

The hot modules may run compiled (mypyc, built by ``build_fmu.py`` from these same sources,
bit-identical results): ``CORE`` says which variant this process runs (``auvtf.compiled``).
"""

from .compiled import activate as _activate

__version__ = "0.1.0"

#: The variant of the core this process runs (compiled or pure Python, and why).
CORE = _activate(__path__)

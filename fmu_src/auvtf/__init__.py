"""auvtf: REMUS100 attitude models and controllers of the transverse-function / IT2-FLS paper.

Pure Python (math, random); no FMI imports. The FMU scripts and the runner build on it.
"""

__version__ = "0.1.0"

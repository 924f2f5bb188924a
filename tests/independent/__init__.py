"""Independent reference implementations, written from the specification for the tests.

Each module here restates one part of the specification (the plant's equations of motion, the
three controllers' laws) in a different formulation from the core in ``fmu_src/auvtf``: numpy
matrices, scipy's matrix exponential and rotations, a general ODE solver. None of them imports
the core; the tests compare the core's public models with them.
"""

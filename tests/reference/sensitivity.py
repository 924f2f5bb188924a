"""How far last-ulp floating-point differences carry through a closed-loop run (evidence for the
default tolerances of ``python -m runner validate``).

A fresh run on the machine that wrote the references is bit-identical to them (same code, same
Python: the core is pure-Python float arithmetic, IEEE-754 deterministic). On another machine the
only legitimate source of difference is the C math library: ``sin``, ``cos``, ``atan2``, ``exp``
(and ``pow`` behind ``**``) are not required to be correctly rounded and may differ in the last
ulp between libm versions. This script measures how such differences grow over the 800 s / 1000 s
runs, for both scenarios and all three controllers, with the in-process core
(``auvtf.closed_loop.simulate``, bit-identical to the FMU co-simulation):

- ``libm``: every call of ``math.sin/cos/atan2/exp`` in the core returns its result moved by one
  ulp, up or down at random (seeds 1 .. ``--seeds``; the worst seed is reported). Real libm
  differences touch a small fraction of the arguments, so this is a pessimistic model of a
  foreign libm.
- ``param``: the plant's pitch inertia ``Jy`` moved by one ulp (a 1.1e-16 relative change of one
  input, to see whether the loop amplifies a single perturbation).

For each case it prints, per perturbation, the largest |deviation| over all signals (over the run
and over its last 10 %, to show whether it keeps growing), and the worst ratio |dev| / (atol + rtol |ref|) for candidate (rtol, atol) pairs (<= 1 passes), on the
references' decimated grid and on the full grid. Usage::

    python tests/reference/sensitivity.py [--seeds N] [--scenario S ...] [--controller C ...]
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import types
from typing import Callable, Dict, Iterator, List, Sequence, Tuple

import numpy as np

from auvtf.closed_loop import simulate
from auvtf.plant import PlantParams
from auvtf.registry import CONTROLLERS
from runner.cosim import scenarios

#: (rtol, atol) pairs whose worst dev/tol ratio is reported.
CANDIDATES: Tuple[Tuple[float, float], ...] = ((1e-12, 1e-14), (1e-10, 1e-12), (1e-9, 1e-12),
                                               (1e-9, 1e-10), (1e-9, 1e-9))
#: The core's modules that call libm through ``math``.
CORE_MODULES = ("auvtf.so3", "auvtf.transverse", "auvtf.it2fls", "auvtf.proposed", "auvtf.comparison",
                "auvtf.controller", "auvtf.plant", "auvtf.scenario", "auvtf.signals")
LIBM_FUNCTIONS = ("sin", "cos", "atan2", "exp")
DECIMATION = 10


def _one_ulp_off(fn: Callable[..., float], rng: random.Random) -> Callable[..., float]:
    """``fn`` with its result moved one ulp towards +inf or -inf at random."""
    def wrapped(*args: float) -> float:
        y = fn(*args)
        return math.nextafter(y, math.inf if rng.random() < 0.5 else -math.inf)
    return wrapped


class _ForeignLibm:
    """Context manager: the core's modules see a ``math`` whose libm functions are 1 ulp off."""

    def __init__(self, seed: int) -> None:
        rng = random.Random(seed)
        fake = types.SimpleNamespace(**{n: getattr(math, n) for n in dir(math) if not n.startswith("_")})
        for name in LIBM_FUNCTIONS:
            setattr(fake, name, _one_ulp_off(getattr(math, name), rng))
        self.fake = fake
        self.saved: Dict[str, object] = {}

    def __enter__(self) -> "_ForeignLibm":
        for name in CORE_MODULES:
            module = sys.modules.get(name) or __import__(name, fromlist=["_"])
            if hasattr(module, "math"):
                self.saved[name] = module.math
                module.math = self.fake  # type: ignore[attr-defined]
        return self

    def __exit__(self, *exc: object) -> None:
        for name, original in self.saved.items():
            sys.modules[name].math = original  # type: ignore[attr-defined]


def _arrays(cols: Dict[str, List[float]]) -> Dict[str, np.ndarray]:
    return {n: np.asarray(v, dtype=np.float64) for n, v in cols.items()}


def worst_ratio(base: Dict[str, np.ndarray], other: Dict[str, np.ndarray], rtol: float, atol: float,
                rows: slice) -> Tuple[float, str, float]:
    """Largest |dev| / (atol + rtol |ref|) over all signals and the given rows: (ratio, signal, t)."""
    best = (0.0, "", 0.0)
    for name, ref in base.items():
        if name == "time":
            continue
        dev = np.abs(other[name][rows] - ref[rows])
        ratio = dev / (atol + rtol * np.abs(ref[rows]))
        i = int(np.argmax(ratio))
        if ratio[i] > best[0]:
            best = (float(ratio[i]), name, float(base["time"][rows][i]))
    return best


def max_deviation(base: Dict[str, np.ndarray], other: Dict[str, np.ndarray],
                  rows: slice = slice(None)) -> Tuple[float, str, float]:
    """Largest |dev| over all signals and the given rows: (dev, signal, t)."""
    best = (0.0, "", 0.0)
    for name, ref in base.items():
        dev = np.abs(other[name][rows] - ref[rows])
        i = int(np.argmax(dev))
        if dev[i] > best[0]:
            best = (float(dev[i]), name, float(base["time"][rows][i]))
    return best


def cases(scenario_names: Sequence[str], controllers: Sequence[str]) -> Iterator[Tuple[str, str]]:
    for s in scenario_names:
        for c in controllers:
            yield s, c


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="libm perturbation seeds 1 .. N (default: 5)")
    parser.add_argument("--scenario", action="append", default=None, choices=scenarios.bundled_names())
    parser.add_argument("--controller", action="append", default=None, choices=list(CONTROLLERS))
    args = parser.parse_args(argv)
    header = ["case", "perturbation", "max |dev| (signal, t)", "max |dev|, last 10 %"] + [f"rtol {r:g} atol {a:g}" for r, a in CANDIDATES]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for scenario_name, controller in cases(args.scenario or scenarios.bundled_names(),
                                           args.controller or list(CONTROLLERS)):
        spec = scenarios.load(scenario_name)
        sc = spec.scenario
        cover = spec.controller_overrides(controller)
        pover = spec.plant_overrides()
        base = _arrays(simulate(sc, controller, cover, pover))
        libm = []
        for seed in range(1, args.seeds + 1):
            with _ForeignLibm(seed):
                libm.append(_arrays(simulate(sc, controller, cover, pover)))
        jy = pover.get("Jy", PlantParams().Jy)
        param = [_arrays(simulate(sc, controller, cover, dict(pover, Jy=math.nextafter(jy, math.inf))))]
        for label, others in ((f"libm (worst of {args.seeds} seeds)", libm), ("param (Jy + 1 ulp)", param)):
            dev, name, t = max(max_deviation(base, other) for other in others)
            tail = slice(int(0.9 * len(base["time"])), None)
            late = max(max_deviation(base, other, tail)[0] for other in others)
            cells = [f"{scenario_name}/{controller}", label, f"{dev:.2g} ({name}, {t:g} s)", f"{late:.2g}"]
            for rtol, atol in CANDIDATES:
                full = max(worst_ratio(base, o, rtol, atol, slice(None))[0] for o in others)
                grid = max(worst_ratio(base, o, rtol, atol, slice(None, None, DECIMATION))[0] for o in others)
                cells.append(f"{grid:.2g} / {full:.2g}")
            print("| " + " | ".join(cells) + " |", flush=True)
    print(f"\nratio cells: worst |dev| / (atol + rtol |ref|) on the 1-in-{DECIMATION} grid / on the full grid")
    return 0


if __name__ == "__main__":
    sys.exit(main())

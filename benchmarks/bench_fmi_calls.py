"""Per-call cost of FMI get/set/doStep: pythonfmu's default slave versus the project's FmuBase.

    python benchmarks/bench_fmi_calls.py

Builds the two test fixtures (16 Real inputs, 12 Real outputs) and times fmpy's convenience calls
and the raw fmi2GetReal/fmi2SetReal with prebuilt ctypes arrays.
"""
from __future__ import annotations

import itertools
import math
import sys
import tempfile
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT / "fmu_src", ROOT, ROOT / "tests"):
    sys.path.insert(0, str(p))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import fmi2Real, fmi2ValueReference  # noqa: E402

from build_fmu import build_fmu as build_one  # noqa: E402
from fmi_host import Instance  # noqa: E402

FIXTURES = ROOT / "tests" / "fixtures"
PLAIN = FIXTURES / "GluePlainFmu.py"
GLUE = ROOT / "fmu_src" / "auvtf_fmi"


def build(script: Path, out: Path, packages=(GLUE,), **kw):
    return build_one(script, out, packages=packages, log=None, **kw)


def _interleaved_us(fns: dict, n: int = 2000, rounds: int = 9) -> dict:
    """Best-of-rounds cost per call in microseconds; alternating the candidates limits the
    effect of load from other processes."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(rounds):
        for key, fn in fns.items():
            best[key] = min(best[key], timeit.timeit(fn, number=n) / n * 1e6)
    return best


def bench_get_set(demo_unzipped, tmp_path) -> dict:
    plain_fmu = build(PLAIN, tmp_path, packages=(), options={})[0]
    pdir = tmp_path / "plain"
    extract(str(plain_fmu), unzipdir=str(pdir))
    plain = Instance(str(pdir), read_model_description(str(plain_fmu)), name="plain")
    glue = Instance(*demo_unzipped, name="glue")
    try:
        fns, keep = {}, []
        for label, i, vin, vout in (
            ("pythonfmu default", plain, plain.vrs("u", 16), plain.vrs("y", 12)),
            ("FmuBase", glue, list(range(16)), glue.vrs("y", 11) + [glue.var["acc"].valueReference]),
        ):
            i.init()
            f, vals = i.fmu, [0.5] * 16
            cin, cout = (fmi2ValueReference * 16)(*vin), (fmi2ValueReference * 12)(*vout)
            cval, cres = (fmi2Real * 16)(*vals), (fmi2Real * 12)()
            keep.append((cin, cout, cval, cres))
            fns[label, "get"] = lambda f=f, vout=vout: f.getReal(vout)
            fns[label, "set"] = lambda f=f, vin=vin, vals=vals: f.setReal(vin, vals)
            # Time must advance: FmuBase rejects a doStep that starts before the previous one ended.
            fns[label, "step"] = lambda f=f, k=itertools.count(): f.doStep(next(k) * 0.1, 0.1)
            fns[label, "raw get"] = lambda f=f, c=cout, r=cres: f.fmi2GetReal(f.component, c, 12, r)
            fns[label, "raw set"] = lambda f=f, c=cin, v=cval: f.fmi2SetReal(f.component, c, 16, v)
        us = _interleaved_us(fns)
        cols = ("get", "set", "step", "raw get", "raw set")
        print("                   getReal(12) setReal(16) doStep  raw get  raw set   [us/call, best of 9]")
        for label in ("pythonfmu default", "FmuBase"):
            print(f"{label:18s}" + "".join(f"{us[label, c]:9.2f}" for c in cols))
        return us
    finally:
        plain.close()
        glue.close()


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demo = build(FIXTURES / "GlueDemoFmu.py", tmp / "demo")[0]
        unzip = tmp / "demo_unzip"
        extract(str(demo), unzipdir=str(unzip))
        bench_get_set((str(unzip), read_model_description(str(demo))), tmp)


if __name__ == "__main__":
    main()

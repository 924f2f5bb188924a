"""Fuzzing the FMUs through fmpy: randomized inputs and call sequences, host crashes isolated.

    python -m runner fuzz [--cases N] [--seed S] [--fmu NAME ...] [--fmu-dir DIR] [--jobs J]
                          [--batch B] [--case-timeout SECONDS] [--json FILE] [--no-build]

Each case is a deterministic function of (seed, FMU, case number): a fresh instance, then a random
mix of parameter sets (valid and invalid), life-cycle calls in and out of order, input sets (valid
values, NaN, +-inf, 1e300, denormals, random 3x3 matrices for R), doSteps with valid, negative,
zero, huge, non-finite steps and times, get/set state at random points (own states, serialized
round trips, states of another FMU, corrupted and version-bumped serializations), illegal value
references, fmi2Reset and fmi2Terminate at random points; at the end fmi2Reset and a plain
initialization and three steps must work again. Only memory-safe calls are made (valid pointers,
live FMU states): everything a conforming host can do, not what would crash any C library.

Cases run in batches in child processes (``python -m runner.checks.fuzz --child``) that report each
finished case to a file. A child that dies (signal or non-zero exit) crashed the host on the first
case it did not report; that case is re-run alone in a fresh child (reproducible or not) and the
batch resumes after it. A child that reports nothing for ``--case-timeout`` seconds is killed and
counted as a hang the same way.

Counted per FMU (the anomalies must all be 0): ``host_crashes``, ``hangs``, ``exit_crashes`` (a
child that died at interpreter exit, after every case of its batch had finished and been
reported: not attributable to a case, so not re-run), ``fatal_status`` and
``error_status`` (calls returning fmi2Fatal / fmi2Error: the glue never lets pythonfmu return
them), ``nonfinite_outputs`` (a non-finite value read from an output), ``nonfinite_accepted`` (a
doStep returned OK while a Real input or parameter held a non-finite value: "accepted
silently"), ``silent_rejections`` (a non-OK doStep without an error log line),
``rejected_changed_outputs`` (a rejected doStep changed an output), ``own_state_refused``,
``restore_mismatch`` (after restoring an own state the values differ from those at the save),
``replay_mismatch`` (the step after a restore differs from the one made right after the save),
``foreign_state_accepted`` (a state of another FMU, format version or build was accepted),
``not_recovered`` (fmi2Reset did not bring the instance back). For information: cases, FMI
calls, accepted and rejected steps, ``nonfinite_rejected`` (rejected doSteps while an input or
parameter was non-finite: the denominator of ``nonfinite_accepted``), saved, restored and
refused states.

The child imports only the standard library, fmpy and ``runner.common`` (never the core ``auvtf``),
so the FMUs run their own embedded code.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, create_string_buffer
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from ..common import interrupt
from ..common.tables import text_table

FMU_NAMES = ("AuvPlant", "TransverseFuzzyController", "QuatTransverseController", "ObserverAuxController",
             "TorqueSaturation", "ScenarioSignals")
INFO = ("cases", "calls", "steps_ok", "steps_rejected", "nonfinite_rejected", "states_saved", "states_restored",
        "states_refused")
ANOMALIES = ("host_crashes", "hangs", "exit_crashes", "fatal_status", "error_status", "nonfinite_outputs",
             "nonfinite_accepted", "silent_rejections", "rejected_changed_outputs", "own_state_refused",
             "restore_mismatch", "replay_mismatch", "foreign_state_accepted", "not_recovered")
_CASE_COUNTERS = INFO[1:] + ANOMALIES[3:]
_OK, _DISCARD, _ERROR, _FATAL = 0, 2, 3, 4
_MAX_FINDINGS = 20

SPECIAL = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308,
           5e-324, -5e-324, 1e-310, 2.2250738585072014e-308, 0.0, -0.0, 1e20, -1e20)
NONFINITE = (math.nan, math.inf, -math.inf)


# =========================================================================== child: one FMU loaded

class _Sink:
    """The FMI logger of a child process: messages kept per instance name.

    fmpy's printf proxy (``addLoggerProxy``) forwards to one process-wide Python logger (the last
    one registered), so every instance of every FMU in the process shares this one.
    """

    _shared: Optional["_Sink"] = None

    def __init__(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        self.by_instance: Dict[str, List[Tuple[int, str]]] = {}
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self.callbacks = cb

    @classmethod
    def shared(cls) -> "_Sink":
        if cls._shared is None:
            cls._shared = cls()
        return cls._shared

    def _log(self, env: Any, instance: Optional[bytes], status: int, category: Any,
             message: Optional[bytes]) -> None:
        name = (instance or b"").decode("utf-8", "replace")
        self.by_instance.setdefault(name, []).append((status, (message or b"").decode("utf-8", "replace")))

    def of(self, instance: str) -> List[Tuple[int, str]]:
        """The (live) message list of an instance name."""
        return self.by_instance.setdefault(instance, [])


class Target:
    """One FMU loaded once per child: library, variable tables (no auvtf import)."""

    def __init__(self, path: Path, unzip_root: str) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.path = path
        self.md = read_model_description(str(path))
        self.model = self.md.coSimulation.modelIdentifier
        unzip = tempfile.mkdtemp(prefix=f"{self.model}_", dir=unzip_root)
        extract(str(path), unzipdir=unzip)
        self.uri = Path(unzip, "resources").as_uri().encode()
        self.guid = self.md.guid.encode()
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip, modelIdentifier=self.model,
                             instanceName="fuzz")
        # fmpy's private table: no public API gives its raw FMI functions (its methods raise on Discard and worse).
        self.F = self.fmu._functions
        self.sink = _Sink.shared()
        self.leaked = False                 # an instance could not be freed (after fmi2Fatal)
        mv = self.md.modelVariables
        self.vars = {v.name: v for v in mv}
        self.real_inputs = [v for v in mv if v.causality == "input" and v.type == "Real"]
        self.real_outputs = [v for v in mv if v.causality == "output" and v.type == "Real"]
        self.params = [v for v in mv if v.causality == "parameter"]
        self.real_params = [v for v in self.params if v.type == "Real"]
        self.in_vrs = [v.valueReference for v in self.real_inputs]
        self.out_vrs = [v.valueReference for v in self.real_outputs]
        self.par_vrs = [v.valueReference for v in self.real_params]
        self.all_vrs = [v.valueReference for v in mv]
        self.kind = ("controller" if "R11" in self.vars and self.vars["R11"].causality == "input" else
                     "plant" if "tau_d_x" in self.vars else
                     "saturation" if "tau_y_cmd" in self.vars else "signals")

    # -- raw FMI calls (status codes, never exceptions) ------------------------------------------
    def instantiate(self, name: str) -> Any:
        cb = byref(self.sink.callbacks)
        return self.F["fmi2Instantiate"](name.encode(), 1, self.guid, self.uri, cb, 0, 1)

    def free(self, c: Any) -> None:
        self.F["fmi2FreeInstance"](c)

    def set_real(self, c: Any, vrs: Sequence[int], values: Sequence[float]) -> int:
        n = len(vrs)
        return self.F["fmi2SetReal"](c, (c_uint * n)(*vrs), n, (c_double * n)(*values))

    def get_real(self, c: Any, vrs: Sequence[int]) -> Tuple[int, List[float]]:
        n = len(vrs)
        buf = (c_double * n)()
        st = self.F["fmi2GetReal"](c, (c_uint * n)(*vrs), n, buf)
        return st, list(buf)

    def set_integer(self, c: Any, vrs: Sequence[int], values: Sequence[int]) -> int:
        n = len(vrs)
        return self.F["fmi2SetInteger"](c, (c_uint * n)(*vrs), n, (c_int * n)(*values))

    def get_integer(self, c: Any, vrs: Sequence[int]) -> int:
        n = len(vrs)
        return self.F["fmi2GetInteger"](c, (c_uint * n)(*vrs), n, (c_int * n)())

    def set_boolean(self, c: Any, vrs: Sequence[int], values: Sequence[int]) -> int:
        n = len(vrs)
        return self.F["fmi2SetBoolean"](c, (c_uint * n)(*vrs), n, (c_int * n)(*values))

    def get_boolean(self, c: Any, vrs: Sequence[int]) -> int:
        n = len(vrs)
        return self.F["fmi2GetBoolean"](c, (c_uint * n)(*vrs), n, (c_int * n)())

    def set_string(self, c: Any, vrs: Sequence[int], values: Sequence[str]) -> int:
        n = len(vrs)
        return self.F["fmi2SetString"](c, (c_uint * n)(*vrs), n, (c_char_p * n)(*[v.encode() for v in values]))

    def get_string(self, c: Any, vrs: Sequence[int]) -> int:
        n = len(vrs)
        return self.F["fmi2GetString"](c, (c_uint * n)(*vrs), n, (c_char_p * n)())

    def do_step(self, c: Any, t: float, h: float) -> int:
        return self.F["fmi2DoStep"](c, t, h, 1)

    def setup(self, c: Any, start: float) -> int:
        return self.F["fmi2SetupExperiment"](c, 0, 0.0, start, 0, 0.0)

    def call(self, c: Any, name: str) -> int:
        return self.F[name](c)

    def get_state(self, c: Any) -> Tuple[int, Any]:
        from fmpy.fmi2 import fmi2FMUstate
        state = fmi2FMUstate()
        return self.F["fmi2GetFMUstate"](c, byref(state)), state

    def set_state(self, c: Any, state: Any) -> int:
        return self.F["fmi2SetFMUstate"](c, state)

    def free_state(self, c: Any, state: Any) -> int:
        return self.F["fmi2FreeFMUstate"](c, byref(state))

    def serialize(self, c: Any, state: Any) -> Tuple[int, bytes]:
        size = c_size_t()
        st = self.F["fmi2SerializedFMUstateSize"](c, state, byref(size))
        if st:
            return st, b""
        buf = create_string_buffer(size.value)
        return self.F["fmi2SerializeFMUstate"](c, state, buf, size), buf.raw

    def deserialize(self, c: Any, data: bytes) -> Tuple[int, Any]:
        from fmpy.fmi2 import fmi2FMUstate
        state = fmi2FMUstate()
        buf = create_string_buffer(data, size=len(data))
        return self.F["fmi2DeSerializeFMUstate"](c, buf, len(data), byref(state)), state


# =========================================================================== child: random values

def fuzz_value(rng: random.Random) -> float:
    """A Real value: ordinary magnitudes 60 %, special values (NaN, inf, 1e300, denormals...) 40 %."""
    if rng.random() < 0.6:
        return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-3, 2)
    return rng.choice(SPECIAL)


def random_rotation(rng: random.Random) -> List[List[float]]:
    """A uniformly random rotation (from a random unit quaternion), rows as lists."""
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(x * x for x in q)) or 1.0
    w, x, y, z = (v / n for v in q)
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def fuzz_matrix(rng: random.Random) -> List[float]:
    """Nine entries of a 3x3 matrix: rotations, perturbed, scaled, reflected, random, degenerate."""
    r = random_rotation(rng)
    kind = rng.randrange(8)
    if kind == 1:
        e = 10.0 ** rng.uniform(-16, -1)
        r = [[a + e * rng.gauss(0.0, 1.0) for a in row] for row in r]
    elif kind == 2:
        r = [[rng.gauss(0.0, 1.0) for _ in range(3)] for _ in range(3)]
    elif kind == 3:
        r = [[-a for a in row] for row in r]
    elif kind == 4:
        r = [[0.0] * 3 for _ in range(3)]
    elif kind == 5:
        r[rng.randrange(3)][rng.randrange(3)] = fuzz_value(rng)
    elif kind == 6:
        s = 1.0 + 10.0 ** rng.uniform(-14, -2)
        r = [[s * a for a in row] for row in r]
    elif kind == 7:
        r = [list(col) for col in zip(*r)]
    return [a for row in r for a in row]


def fuzz_step(rng: random.Random) -> float:
    """A communication step: mostly valid, else zero, negative, tiny, huge or non-finite."""
    u = rng.random()
    if u < 0.55:
        return 0.1
    if u < 0.75:
        return rng.uniform(1e-3, 2.0)
    return rng.choice((0.0, -0.0, -0.1, -1e300, 5e-324, 1e-300, 1e-12, 1e300, 1e7, 3000.0, 1e6,
                       math.inf, -math.inf, math.nan))


def fuzz_string(rng: random.Random) -> str:
    """A random (valid UTF-8) string, printf specials and separators included."""
    alphabet = "abcdefgz019 .;-+%sdnx\\\"'é∞\t"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 24)))


def valid_setpoints(rng: random.Random) -> str:
    """A well-formed ScenarioSignals setpoints schedule."""
    t = 0.0
    parts = []
    for _ in range(rng.randint(1, 4)):
        t += rng.uniform(0.5, 50.0)
        parts.append(f"{t!r} {rng.uniform(-1.5, 1.5)!r} {rng.uniform(-3, 3)!r}")
    return "; ".join(parts)


def _same(a: Sequence[float], b: Sequence[float]) -> bool:
    """Bit-identical float sequences (NaN equal to NaN of the same bits)."""
    return len(a) == len(b) and all(struct.pack("<d", x) == struct.pack("<d", y) for x, y in zip(a, b))


# =========================================================================== child: one case

@dataclass
class _Saved:
    """An FMU state this case saved, with what it must reproduce."""

    state: Any
    values: List[float]
    t: Optional[float]
    next_step: Optional[Tuple[List[float], float, float, int, List[float]]] = None


@dataclass
class CaseResult:
    """Counters and findings of one case."""

    counts: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(_CASE_COUNTERS, 0))
    findings: List[str] = field(default_factory=list)

    def flag(self, counter: str, text: str) -> None:
        self.counts[counter] += 1
        if len(self.findings) < _MAX_FINDINGS:
            self.findings.append(f"{counter}: {text}")


class _Dead(Exception):
    """The instance returned fmi2Fatal: pythonfmu has destroyed it; the case stops here."""


class Case:
    """One fuzz case on a Target (see the module docstring); ``run()`` returns its CaseResult."""

    def __init__(self, target: Target, seed: int, index: int, foreign: Dict[str, Any]) -> None:
        self.tg = target
        self.rng = random.Random(f"{seed}/{target.model}/{index}")
        self.index = index
        self.foreign = foreign
        self.res = CaseResult()
        self.c: Any = None
        self.t: Optional[float] = 0.0      # where the next valid step starts (None: unknown)
        self.saved: List[_Saved] = []
        self.last_saved: Optional[_Saved] = None
        self.name = f"case{index}"
        self.log = target.sink.of(self.name)

    # -- bookkeeping ------------------------------------------------------------------------------
    def _status(self, what: str, st: int) -> int:
        self.res.counts["calls"] += 1
        if st == _FATAL:
            self.res.flag("fatal_status", f"{what} returned fmi2Fatal; log: {self._last_log()}")
            raise _Dead()
        if st == _ERROR:
            self.res.flag("error_status", f"{what} returned fmi2Error; log: {self._last_log()}")
        return st

    def _last_log(self) -> str:
        return self.log[-1][1][:300] if self.log else "(none)"

    def values(self) -> List[float]:
        """Real inputs, outputs and parameters, read back."""
        st, v = self.tg.get_real(self.c, self.tg.in_vrs + self.tg.out_vrs + self.tg.par_vrs)
        self._status("fmi2GetReal", st)
        return v

    def outputs(self) -> List[float]:
        st, v = self.tg.get_real(self.c, self.tg.out_vrs)
        self._status("fmi2GetReal(outputs)", st)
        for var, x in zip(self.tg.real_outputs, v):
            if not math.isfinite(x):
                self.res.flag("nonfinite_outputs", f"output {var.name} = {x!r}")
        return v

    # -- building blocks ----------------------------------------------------------------------------
    def plausible_inputs(self) -> List[float]:
        rng, kind = self.rng, self.tg.kind
        if kind == "controller":
            r = [a for row in random_rotation(rng) for a in row]
            return (r + [rng.uniform(-0.5, 0.5) for _ in range(3)] + [rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)]
                    + [rng.uniform(-15, 15), rng.uniform(-15, 15)])
        if kind == "plant":
            return [rng.uniform(-15, 15), rng.uniform(-15, 15)] + [rng.uniform(-0.5, 0.5) for _ in range(3)]
        return [rng.uniform(-30, 30) for _ in self.tg.in_vrs]

    def set_inputs(self, values: Sequence[float]) -> None:
        if self.tg.in_vrs:
            self._status("fmi2SetReal", self.tg.set_real(self.c, self.tg.in_vrs, values))

    def step(self, t: float, h: float, record: bool = True) -> int:
        """doStep with the invariant checks of the module docstring."""
        before = self.values()
        ni, no = len(self.tg.in_vrs), len(self.tg.out_vrs)
        ins, outs0, pars = before[:ni], before[ni:ni + no], before[ni + no:]
        n_log = len(self.log)
        st = self._status("fmi2DoStep", self.tg.do_step(self.c, t, h))
        outs = self.outputs()
        bad = [v.name for v, x in zip(self.tg.real_inputs + self.tg.real_params, ins + pars)
               if not math.isfinite(x)]
        call = f"doStep(t={t!r}, h={h!r})"
        if st == _OK:
            self.res.counts["steps_ok"] += 1
            if bad:
                self.res.flag("nonfinite_accepted", f"{call} returned OK with {bad[0]} not finite")
            self.t = t + h
        else:
            self.res.counts["steps_rejected"] += 1
            if bad:
                self.res.counts["nonfinite_rejected"] += 1
            if not any(s >= _ERROR for s, _ in self.log[n_log:]):
                self.res.flag("silent_rejections", f"{call} returned {st} without an error log line")
            if not _same(outs0, outs):
                self.res.flag("rejected_changed_outputs", f"{call} returned {st} but changed outputs")
        if record and self.last_saved is not None and self.last_saved.next_step is None:
            self.last_saved.next_step = (ins, t, h, st, outs)
        self.last_saved = None
        return st

    def initialize(self, params: bool) -> None:
        """setupExperiment, (random) parameters, enter and exit initialization mode."""
        rng = self.rng
        start = 0.0 if rng.random() < 0.9 else rng.choice((rng.uniform(-10, 10), math.nan, math.inf))
        self._status("fmi2SetupExperiment", self.tg.setup(self.c, start))
        self.t = start if math.isfinite(start) else None
        if params:
            self.fuzz_parameters()
        self._status("fmi2EnterInitializationMode", self.tg.call(self.c, "fmi2EnterInitializationMode"))
        if params and rng.random() < 0.2:
            self.fuzz_parameters()
        self._status("fmi2ExitInitializationMode", self.tg.call(self.c, "fmi2ExitInitializationMode"))

    def fuzz_parameters(self) -> None:
        rng = self.rng
        for v in self.tg.params:
            if rng.random() > 0.25:
                continue
            vr = [v.valueReference]
            if v.type == "Real":
                start = float(v.start) if v.start is not None else 0.0
                x = start * rng.uniform(0.5, 2.0) if rng.random() < 0.5 else fuzz_value(rng)
                self._status("fmi2SetReal(parameter)", self.tg.set_real(self.c, vr, [x]))
            elif v.type == "Integer":
                x = rng.choice((rng.randint(-3, 20), 0, 1, 1000, 1001, 2 ** 31 - 1, -2 ** 31))
                self._status("fmi2SetInteger(parameter)", self.tg.set_integer(self.c, vr, [x]))
            elif v.type == "Boolean":
                self._status("fmi2SetBoolean(parameter)", self.tg.set_boolean(self.c, vr, [rng.randint(0, 1)]))
            elif v.type == "String":
                if v.name == "setpoints" and rng.random() < 0.6:
                    text = valid_setpoints(rng)
                else:
                    text = rng.choice((fuzz_string(rng), str(v.start or ""), "free", "locked", "euler",
                                       "freeze", "1 2", "5 nan 0", "1e400 0 0", ";;;"))
                self._status("fmi2SetString(parameter)", self.tg.set_string(self.c, vr, [text]))

    # -- operations of the main loop ----------------------------------------------------------------
    def op_valid_step(self) -> None:
        self.set_inputs(self.plausible_inputs())
        t = self.t if self.t is not None else 0.0
        self.step(t, 0.1 if self.rng.random() < 0.8 else self.rng.uniform(1e-3, 1.0))

    def op_fuzz_inputs(self) -> None:
        rng = self.rng
        if not self.tg.in_vrs:
            return
        vals = self.plausible_inputs()
        for i in rng.sample(range(len(vals)), rng.randint(1, min(4, len(vals)))):
            vals[i] = fuzz_value(rng)
        self.set_inputs(vals)
        self.step(self.t if self.t is not None else 0.0, 0.1)

    def op_matrix(self) -> None:
        if self.tg.kind != "controller":
            return self.op_fuzz_inputs()
        vals = self.plausible_inputs()
        vals[0:9] = fuzz_matrix(self.rng)
        self.set_inputs(vals)
        self.step(self.t if self.t is not None else 0.0, 0.1)

    def op_fuzz_time(self) -> None:
        rng = self.rng
        base = self.t if self.t is not None else 0.0
        u = rng.random()
        t = (base if u < 0.4 else base - rng.uniform(1e-6, 10.0) if u < 0.6 else base + rng.uniform(0.0, 10.0)
             if u < 0.8 else rng.choice((math.nan, math.inf, -math.inf, -1e300, 1e300, base - 1e-12,
                                         base + 1e-12)))
        self.step(t, fuzz_step(rng))

    def op_get_set_garbage(self) -> None:
        rng, tg, c = self.rng, self.tg, self.c
        pool = tg.all_vrs + [10 ** 6, 2 ** 32 - 1, len(tg.all_vrs)]
        vrs = [rng.choice(pool) for _ in range(rng.randint(0, 5))]
        which = rng.randrange(7)
        if which == 0:
            st, v = tg.get_real(c, vrs)
            self._status("fmi2GetReal(garbage)", st)
        elif which == 1:
            self._status("fmi2SetReal(garbage)", tg.set_real(c, vrs, [fuzz_value(rng) for _ in vrs]))
        elif which == 2:
            self._status("fmi2GetInteger(garbage)", tg.get_integer(c, vrs))
        elif which == 3:
            self._status("fmi2SetInteger(garbage)", tg.set_integer(c, vrs, [rng.randint(-9, 9) for _ in vrs]))
        elif which == 4:
            self._status("fmi2GetString(garbage)", tg.get_string(c, vrs))
        elif which == 5:
            self._status("fmi2SetString(garbage)", tg.set_string(c, vrs, [fuzz_string(rng) for _ in vrs]))
        else:
            self._status("fmi2SetBoolean(garbage)", tg.set_boolean(c, vrs, [1 for _ in vrs]))
        self.outputs()

    def op_parameter_after_init(self) -> None:
        self.fuzz_parameters()
        self.outputs()

    def op_save(self) -> None:
        st, state = self.tg.get_state(self.c)
        if self._status("fmi2GetFMUstate", st) == _OK:
            s = _Saved(state, self.values(), self.t)
            self.saved.append(s)
            self.last_saved = s
            self.res.counts["states_saved"] += 1

    def _check_restored(self, s: _Saved, via: str) -> None:
        if not _same(self.values(), s.values):
            self.res.flag("restore_mismatch", f"values after {via} differ from those at the save")
        self.t = s.t
        if s.next_step is not None and self.rng.random() < 0.7:
            ins, t, h, st0, outs0 = s.next_step
            if self.tg.in_vrs:
                self._status("fmi2SetReal", self.tg.set_real(self.c, self.tg.in_vrs, ins))
            st = self.step(t, h, record=False)
            if st != st0 or not _same(self.outputs(), outs0):
                self.res.flag("replay_mismatch", f"the step doStep(t={t!r}, h={h!r}) after {via} gave status "
                                                 f"{st} (was {st0}) or other outputs")

    def _set_state(self, state: Any) -> bool:
        """setFMUstate; True if accepted (no 'setFMUstate failed' line)."""
        n_log = len(self.log)
        self._status("fmi2SetFMUstate", self.tg.set_state(self.c, state))
        refused = any("setFMUstate failed" in m for _, m in self.log[n_log:])
        self.res.counts["states_refused" if refused else "states_restored"] += 1
        return not refused

    def op_restore(self) -> None:
        if not self.saved:
            return self.op_save()
        s = self.rng.choice(self.saved)
        if not self._set_state(s.state):
            self.res.flag("own_state_refused", f"own state refused: {self._last_log()}")
            return
        self._check_restored(s, "setFMUstate")

    def op_serialize_round_trip(self) -> None:
        if not self.saved:
            return self.op_save()
        s = self.rng.choice(self.saved)
        st, data = self.tg.serialize(self.c, s.state)
        if self._status("fmi2SerializeFMUstate", st) != _OK:
            return
        st, state = self.tg.deserialize(self.c, data)
        if self._status("fmi2DeSerializeFMUstate", st) != _OK:
            return
        accepted = self._set_state(state)
        self._status("fmi2FreeFMUstate", self.tg.free_state(self.c, state))
        if not accepted:
            self.res.flag("own_state_refused", f"own serialized state refused: {self._last_log()}")
            return
        self._check_restored(s, "serialize/deserialize/setFMUstate")

    def _expect_refused(self, state: Any, what: str) -> None:
        before = self.values()
        if self._set_state(state):
            self.res.flag("foreign_state_accepted", f"{what} was accepted")
        elif not _same(self.values(), before):
            self.res.flag("restore_mismatch", f"refusing {what} changed the instance's values")
        self.outputs()

    def op_foreign_state(self) -> None:
        rng = self.rng
        which = rng.randrange(3) if self.saved else 0
        if which == 0:
            self._expect_refused(self.foreign["state"], f"a state of {self.foreign['model']}")
            return
        st, data = self.tg.serialize(self.c, rng.choice(self.saved).state)
        if self._status("fmi2SerializeFMUstate", st) != _OK:
            return
        if which == 1:
            doc = json.loads(data.decode())
            key = rng.choice(("version", "guid", "model", "format"))
            doc[key] = {"version": 99, "guid": "00000000-0000-0000-0000-000000000000",
                        "model": self.foreign["model"], "format": "other"}[key]
            data, what = json.dumps(doc).encode(), f"a state with another {key}"
        else:
            data = (self.foreign["bytes"] if rng.random() < 0.3 else
                    data[:rng.randrange(len(data))] if rng.random() < 0.5 else
                    bytes(rng.randrange(256) for _ in range(rng.randint(0, 64))))
            what = "corrupted serialized bytes"
        st, state = self.tg.deserialize(self.c, data)
        if self._status("fmi2DeSerializeFMUstate", st) == _OK:
            self._expect_refused(state, what)
            self._status("fmi2FreeFMUstate", self.tg.free_state(self.c, state))

    def op_mutated_state(self) -> None:
        """A state of this FMU with one entry changed: refused, or accepted and then safe."""
        if not self.saved:
            return self.op_save()
        rng = self.rng
        st, data = self.tg.serialize(self.c, rng.choice(self.saved).state)
        if self._status("fmi2SerializeFMUstate", st) != _OK:
            return
        doc = json.loads(data.decode())
        if "values" not in doc:
            return
        k = rng.randrange(len(doc["values"]))
        if isinstance(doc["values"][k], float):
            doc["values"][k] = rng.choice((math.nan, math.inf, 1e300, "text", None))
        else:
            doc["values"][k] = rng.choice((None, 1.5, "x", [1]))
        st, state = self.tg.deserialize(self.c, json.dumps(doc).encode())
        if self._status("fmi2DeSerializeFMUstate", st) == _OK:
            if self._set_state(state):
                t_end = doc.get("t_end")
                self.t = t_end if isinstance(t_end, float) else doc.get("start_time", 0.0)
            self._status("fmi2FreeFMUstate", self.tg.free_state(self.c, state))
            self.outputs()

    def op_free_state(self) -> None:
        if self.saved:
            s = self.saved.pop(self.rng.randrange(len(self.saved)))
            self._status("fmi2FreeFMUstate", self.tg.free_state(self.c, s.state))

    def op_reset(self) -> None:
        self._status("fmi2Reset", self.tg.call(self.c, "fmi2Reset"))
        self.initialize(params=self.rng.random() < 0.3)

    def op_terminate(self) -> None:
        self._status("fmi2Terminate", self.tg.call(self.c, "fmi2Terminate"))
        self.last_saved = None
        self.step(self.t if self.t is not None else 0.0, 0.1)

    def op_out_of_order(self) -> None:
        name = self.rng.choice(("fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                                "fmi2SetupExperiment"))
        st = self.tg.setup(self.c, 0.0) if name == "fmi2SetupExperiment" else self.tg.call(self.c, name)
        self._status(name, st)
        self.outputs()

    OPS: Tuple[Tuple[str, float], ...] = (
        ("op_valid_step", 30), ("op_fuzz_inputs", 12), ("op_matrix", 8), ("op_fuzz_time", 10),
        ("op_get_set_garbage", 4), ("op_parameter_after_init", 2), ("op_save", 8), ("op_restore", 7),
        ("op_serialize_round_trip", 4), ("op_foreign_state", 4), ("op_mutated_state", 2),
        ("op_free_state", 2), ("op_reset", 2), ("op_terminate", 1), ("op_out_of_order", 2))

    # -- the case ---------------------------------------------------------------------------------
    def run(self) -> CaseResult:
        tg, rng = self.tg, self.rng
        self.c = tg.instantiate(self.name)
        if not self.c:
            self.res.flag("fatal_status", f"fmi2Instantiate failed; log: {self._last_log()}")
            return self.res
        names, weights = zip(*self.OPS)
        try:
            if rng.random() < 0.1:                      # calls before initialization
                for _ in range(rng.randint(1, 3)):
                    getattr(self, rng.choice(("op_valid_step", "op_save", "op_get_set_garbage",
                                              "op_out_of_order")))()
            self.initialize(params=rng.random() < 0.3)
            self.last_saved = None
            for _ in range(rng.randint(10, 40)):
                name = rng.choices(names, weights)[0]
                getattr(self, name)()
                if name != "op_save":
                    self.last_saved = None      # only the step right after a save is replayed
            self.recover()
        except _Dead:
            self.tg.leaked = True                        # pythonfmu destroyed the instance: leak it
            return self.res
        for s in self.saved:
            tg.free_state(self.c, s.state)
        tg.free(self.c)
        return self.res

    def recover(self) -> None:
        """fmi2Reset, default initialization and three plain steps must work."""
        tg = self.tg
        ok = self._status("fmi2Reset", tg.call(self.c, "fmi2Reset")) == _OK
        ok &= self._status("fmi2SetupExperiment", tg.setup(self.c, 0.0)) == _OK
        ok &= self._status("fmi2EnterInitializationMode", tg.call(self.c, "fmi2EnterInitializationMode")) == _OK
        ok &= self._status("fmi2ExitInitializationMode", tg.call(self.c, "fmi2ExitInitializationMode")) == _OK
        self.last_saved = None
        for k in range(3):
            self.set_inputs(self.plausible_inputs())
            ok &= self.step(0.1 * k, 0.1, record=False) == _OK
        if not ok:
            self.res.flag("not_recovered", f"after fmi2Reset: {self._last_log()}")


def shutdown_native(fmu: Any) -> None:
    """Release pythonfmu's native PyState of a library whose instances are all freed, and unload it.

    Works around pythonfmu 0.7.0's use after free at process exit (see ``child_main``); a library
    without the exported ``finalizePythonInterpreter`` (another exporter) is only unloaded.
    """
    finalize = getattr(fmu.dll, "finalizePythonInterpreter", None)
    if finalize is not None:
        finalize.restype = None
        finalize.argtypes = []
        finalize()
    fmu.freeLibrary()


def foreign_material(path: Path, unzip_root: str) -> Dict[str, Any]:
    """A live FMU state and its serialization from another FMU (kept for the whole child)."""
    other = Target(path, unzip_root)
    c = other.instantiate("foreign")
    other.setup(c, 0.0)
    other.call(c, "fmi2EnterInitializationMode")
    other.call(c, "fmi2ExitInitializationMode")
    other.do_step(c, 0.0, 0.1)
    _, state = other.get_state(c)
    _, data = other.serialize(c, state)
    return {"model": other.model, "state": state, "bytes": data, "target": other, "component": c}


def child_main(argv: Sequence[str]) -> int:
    """Run cases [start, stop) of one FMU; one JSON line per finished case to the report file."""
    ap = argparse.ArgumentParser(prog="python -m runner.checks.fuzz --child")
    ap.add_argument("--child", action="store_true")
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--other", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--start", type=int, required=True)
    ap.add_argument("--stop", type=int, required=True)
    ap.add_argument("--report", required=True)
    ap.add_argument("--tmp", default=None, help="directory for the extracted FMUs (default: a new one)")
    a = ap.parse_args(argv)
    root = a.tmp or tempfile.mkdtemp(prefix="auvtf_fuzz_")
    os.makedirs(root, exist_ok=True)
    try:
        target = Target(Path(a.fmu), root)
        foreign = foreign_material(Path(a.other), root)
        with open(a.report, "a", encoding="utf-8") as out:
            for i in range(a.start, a.stop):
                t0 = time.perf_counter()
                res = Case(target, a.seed, i, foreign).run()
                target.sink.by_instance.pop(f"case{i}", None)
                out.write(json.dumps({"case": i, "counts": res.counts, "findings": res.findings,
                                      "seconds": time.perf_counter() - t0}) + "\n")
                out.flush()
        # Leave nothing behind, then shut pythonfmu's native side down before the process exits.
        # pythonfmu 0.7.0 bug: its __attribute__((destructor)) finalizePythonInterpreter (run by
        # _dl_fini at exit) resets the shared_ptr<PyState> that the C++ static destructors (run
        # earlier by exit()) have already freed: a use after free that corrupts the heap
        # depending on its layout ("corrupted double-linked list", SIGABRT after every case had
        # finished; valgrind: "Invalid read ... in finalizePythonInterpreter ... free'd by
        # __run_exit_handlers"). It hits a library still loaded at exit (dlclose does not unload
        # the first pythonfmu library of a process: the later ones bind to its C++ unique
        # symbols). Calling the exported function now releases PyState in order; the calls at
        # exit then find an empty pointer.
        other, c = foreign["target"], foreign["component"]
        other.free_state(c, foreign["state"])
        other.free(c)
        for t in (other, target):
            if not t.leaked:
                shutdown_native(t.fmu)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


# =========================================================================== parent: scheduling

@dataclass
class FmuReport:
    """Totals of one FMU."""

    model: str
    counts: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(INFO + ANOMALIES, 0))
    findings: List[str] = field(default_factory=list)
    crashes: List[Dict[str, Any]] = field(default_factory=list)
    case_seconds: float = 0.0
    wall_seconds: float = 0.0

    @property
    def anomalies(self) -> int:
        return sum(self.counts[k] for k in ANOMALIES)


@dataclass
class _Task:
    model: str
    start: int
    stop: int
    isolate: Optional[int] = None        # re-running one case alone: index into FmuReport.crashes


def _child_command(fmu: Path, other: Path, seed: int, start: int, stop: int, report: Path) -> List[str]:
    """The child's command line; it extracts the FMUs beside its report (the parent's directory,
    removed at the end even if the child crashed)."""
    return [sys.executable, "-m", "runner.checks.fuzz", "--child", "--fmu", str(fmu), "--other", str(other),
            "--seed", str(seed), "--start", str(start), "--stop", str(stop), "--report", str(report),
            "--tmp", str(report.with_suffix(".fmus"))]


def _child_env() -> Dict[str, str]:
    """The environment of a child: this process's, with the repository importable and Python's
    fault handler on (a crashing child prints the Python stack it died in to its stderr, which
    the report keeps); without the interrupt test hook's variables (the parent's events only)."""
    root = str(Path(__file__).resolve().parents[2])       # the directory that holds runner/
    path = os.environ.get("PYTHONPATH", "")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root] + ([path] if path else [])),
               PYTHONFAULTHANDLER="1")
    for name in (interrupt.EVENTS_ENV, interrupt.HOLD_ENV):
        env.pop(name, None)
    return env


@dataclass
class _Child:
    """A running child process: its batch, the report file it appends to, when it last reported."""

    task: _Task
    proc: subprocess.Popen
    report: Path
    last: float
    seen: int = 0


class _Campaign:
    """``run_fuzz``'s state: the queue of batches, the running children, the reports per FMU."""

    def __init__(self, fmu_dir: Path, models: Sequence[str], cases: int, seed: int, jobs: int, batch: int,
                 case_timeout: float, progress: Optional[Callable[[str], None]]) -> None:
        from ..common.errors import UsageError
        self.paths = {m: fmu_dir / f"{m}.fmu" for m in models}
        for p in self.paths.values():
            if not p.is_file():
                raise UsageError(f"FMU not found: {p} (build it with `python -m runner build`)")
        self.others = {}
        for m in models:
            cand = [n for n in FMU_NAMES if n != m and (fmu_dir / f"{n}.fmu").is_file()]
            if not cand:
                raise UsageError(f"fuzzing {m} needs another FMU in {fmu_dir} for foreign states")
            self.others[m] = fmu_dir / f"{cand[0]}.fmu"
        self.models, self.cases, self.seed = tuple(models), cases, seed
        self.jobs, self.case_timeout, self.progress = jobs, case_timeout, progress
        self.reports = {m: FmuReport(m) for m in models}
        self.queue = [_Task(m, a, min(a + batch, cases)) for m in models for a in range(0, cases, batch)]
        self.started: Dict[str, Optional[float]] = {m: None for m in models}
        self.finished = {m: 0.0 for m in models}
        self.running: List[_Child] = []
        self.serial = 0
        self.announced: set = set()
        self.work: Optional[Path] = None

    def run(self) -> List[FmuReport]:
        """Every batch, ``jobs`` children at a time; the reports in the order of ``models``.

        Interrupted (``runner.common.interrupt``): the children are killed, the temporary
        directory removed, and ``Interrupted`` carries the reports of the cases finished so far
        (``reports``, ``cases_done``)."""
        self.work = Path(tempfile.mkdtemp(prefix="auvtf_fuzz_reports_"))
        try:
            interrupt.event("fuzzing")
            while self.queue or self.running:
                if interrupt.pending():
                    raise self._interrupted()
                while self.queue and len(self.running) < self.jobs:
                    self._start(self.queue.pop(0))
                time.sleep(0.05)
                self.running = [c for c in self.running if not self._poll(c)]
        finally:
            for c in self.running:
                c.proc.kill()
                c.proc.wait()
            shutil.rmtree(self.work, ignore_errors=True)
        for m in self.models:
            if self.started[m] is not None:
                self.reports[m].wall_seconds = self.finished[m] - self.started[m]
        return [self.reports[m] for m in self.models]

    def _interrupted(self) -> "Interrupted":
        from ..common.errors import Interrupted
        done = sum(r.counts["cases"] for r in self.reports.values())
        anomalies = sum(r.anomalies for r in self.reports.values())
        exc = Interrupted(f"interrupted after {done} of {self.cases * len(self.models)} cases "
                          f"({anomalies} anomalies so far)")
        exc.reports = [self.reports[m] for m in self.models]     # type: ignore[attr-defined]
        exc.cases_done = done                                     # type: ignore[attr-defined]
        return exc

    def _start(self, task: _Task) -> None:
        """A child for ``task``, in a process group of its own (a Ctrl-C in the terminal reaches
        only this process, which then stops the children)."""
        assert self.work is not None
        self.serial += 1
        report = self.work / f"{task.model}.{self.serial}.jsonl"
        report.touch()
        with open(self.work / f"{task.model}.{self.serial}.stderr", "wb") as err:
            proc = subprocess.Popen(_child_command(self.paths[task.model], self.others[task.model], self.seed,
                                                   task.start, task.stop, report),
                                    env=_child_env(), stdout=subprocess.DEVNULL, stderr=err, process_group=0)
        if self.started[task.model] is None:
            self.started[task.model] = time.perf_counter()
        self.running.append(_Child(task, proc, report, time.perf_counter()))
        interrupt.event(f"started {task.model} {task.start}..{task.stop}")

    def _poll(self, c: _Child) -> bool:
        """Take in what a child reported; True once it has ended (or was killed as hung)."""
        lines = c.report.read_text(encoding="utf-8").splitlines()
        now = time.perf_counter()
        if len(lines) > c.seen:
            c.last, c.seen = now, len(lines)
        code = c.proc.poll()
        if code is None and now - c.last < self.case_timeout:
            return False
        if code is None:
            c.proc.kill()
            c.proc.wait()
        if interrupt.pending():        # stopped by the interrupt (or the terminal's): not a finding
            self.running.remove(c)
            raise self._interrupted()
        self._ended(c.task, code, [json.loads(x) for x in lines],
                    c.report.with_suffix(".stderr").read_text("utf-8", "replace"))
        return True

    def _ended(self, task: _Task, code: Optional[int], done: List[Dict[str, Any]], stderr: str) -> None:
        """Count a child that ended: its cases, a crash or hang on the first case it did not report
        (re-run alone, then the rest of the batch), a crash at exit."""
        rep = self.reports[task.model]
        if task.isolate is None:
            for d in done:
                _merge(rep, d)
        next_case = task.start + len(done)
        if task.isolate is not None:
            # Reproduced if the case itself did not finish again (a crash at exit is not).
            rep.crashes[task.isolate]["reproducible"] = next_case < task.stop
        elif next_case == task.stop and code != 0:
            # Every case of the batch finished and was reported: the child died at exit.
            rep.counts["exit_crashes"] += 1
            rep.crashes.append({"case": None, "after_case": task.stop - 1, "kind": "exit crash",
                                "exit": code, "stderr": stderr[-2000:], "reproducible": None})
            self._say(f"{task.model}: the child died at exit (exit {code}) after cases "
                      f"{task.start}..{task.stop - 1} had all finished")
        elif next_case < task.stop:
            kind = "hang" if code is None else "crash"
            rep.counts["host_crashes" if kind == "crash" else "hangs"] += 1
            rep.counts["cases"] += 1
            rep.crashes.append({"case": next_case, "kind": kind, "exit": code,
                                "stderr": stderr[-2000:], "reproducible": None})
            self._say(f"{task.model}: case {next_case}: host {kind} (exit {code}); re-running it alone")
            self.queue.insert(0, _Task(task.model, next_case, next_case + 1, len(rep.crashes) - 1))
            if next_case + 1 < task.stop:
                self.queue.append(_Task(task.model, next_case + 1, task.stop))
        self.finished[task.model] = time.perf_counter()
        if rep.counts["cases"] >= self.cases and task.model not in self.announced:
            self.announced.add(task.model)
            self._say(f"{task.model}: {rep.counts['cases']} cases, {rep.anomalies} anomalies, "
                      f"{self.finished[task.model] - (self.started[task.model] or 0.0):.1f} s")

    def _say(self, line: str) -> None:
        if self.progress:
            self.progress(line)


def run_fuzz(fmu_dir: Path, models: Sequence[str], cases: int, seed: int, jobs: int = 0, batch: int = 200,
             case_timeout: float = 60.0, progress: Optional[Callable[[str], None]] = None) -> List[FmuReport]:
    """Fuzz each FMU of ``models`` with ``cases`` cases; child processes, ``jobs`` at a time.

    Raises ``Interrupted`` (with the reports so far) when interrupted (``runner.common.interrupt``).
    """
    jobs = jobs or max(1, os.cpu_count() or 1)
    return _Campaign(fmu_dir, models, cases, seed, jobs, batch, case_timeout, progress).run()


def _merge(rep: FmuReport, case: Mapping[str, Any]) -> None:
    rep.counts["cases"] += 1
    for key, value in case["counts"].items():
        rep.counts[key] = rep.counts.get(key, 0) + value
    rep.case_seconds += case.get("seconds", 0.0)
    for f in case["findings"]:
        if len(rep.findings) < 50:
            rep.findings.append(f"case {case['case']}: {f}")


def format_reports(reports: Sequence[FmuReport], seed: int) -> List[str]:
    """The text report: one row per FMU, then the findings."""
    cols = ("cases", "host_crashes", "hangs", "exit_crashes", "fatal_status", "nonfinite_outputs",
            "nonfinite_accepted", "nonfinite_rejected", "silent_rejections", "steps_ok", "steps_rejected",
            "states_restored", "states_refused")
    head = ("FMU",) + tuple(c.replace("_", " ") for c in cols) + ("other anomalies", "wall s")
    rows = [head]
    for r in reports:
        others = sum(r.counts[k] for k in ANOMALIES if k not in cols)
        rows.append((r.model,) + tuple(str(r.counts[c]) for c in cols) + (str(others), f"{r.wall_seconds:.1f}"))
    lines = [f"fuzz: seed {seed}"]
    lines += text_table(rows, align="l" + "r" * (len(head) - 1))
    for r in reports:
        for c in r.crashes:
            if c["case"] is None:
                lines.append(f"  {r.model}: the child died at exit (exit {c['exit']}) after all its cases up "
                             f"to {c['after_case']} had finished: {c['stderr'].strip()[-120:]}")
            else:
                lines.append(f"  {r.model}: case {c['case']}: host {c['kind']} (exit {c['exit']}, "
                             f"reproducible: {c['reproducible']})")
        for f in r.findings[:10]:
            lines.append(f"  {r.model}: {f}")
    total = sum(r.anomalies for r in reports)
    lines.append("  result: " + ("no anomalies" if total == 0 else f"{total} anomalies"))
    return lines


def report_json(reports: Sequence[FmuReport], seed: int, cases: int,
                run: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The report as a JSON document; ``run``: how the campaign ran (jobs, wall time, date)."""
    return {"seed": seed, "cases_per_fmu": cases, **(run or {}),
            "fmus": {r.model: {"counts": r.counts, "anomalies": r.anomalies, "crashes": r.crashes,
                               "findings": r.findings, "wall_seconds": r.wall_seconds,
                               "case_seconds": r.case_seconds} for r in reports}}


# =========================================================================== command line

def setup_parser(p: argparse.ArgumentParser) -> None:
    """Arguments of ``python -m runner fuzz`` (the command line adds --fmu-dir and --no-build, as
    for every command that runs FMUs)."""
    p.add_argument("--cases", type=int, default=1000, metavar="N", help="cases per FMU (default: 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the case generator (default: 0)")
    p.add_argument("--fmu", action="append", choices=list(FMU_NAMES), metavar="NAME", default=None,
                   help=f"FMU to fuzz (repeatable; default: all of {', '.join(FMU_NAMES)})")
    p.add_argument("--jobs", type=int, default=0, metavar="J", help="child processes at a time (default: CPUs)")
    p.add_argument("--batch", type=int, default=200, metavar="B", help="cases per child process (default: 200)")
    p.add_argument("--case-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="a child that finishes no case for this long counts as a hang (default: 60)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the report as JSON")


def partial_json_path(path: Path) -> Path:
    """Where an interrupted campaign keeps its report: ``x.json`` -> ``x.partial.json``."""
    return path.with_name(f"{path.stem}.partial{path.suffix}" if path.suffix else f"{path.name}.partial")


def command(args: argparse.Namespace) -> int:
    """``fuzz``: exit status 0 if no anomaly was found, 1 otherwise (2 for bad arguments, 130
    interrupted: the cases finished so far are kept in ``--json``'s ``.partial.json``)."""
    from ..common.errors import BuildFailed, Interrupted, UsageError
    from ..common.files import write_files
    if args.cases < 1 or args.batch < 1 or args.jobs < 0 or not args.case_timeout > 0:
        raise UsageError("fuzz: --cases and --batch must be >= 1, --jobs >= 0, --case-timeout > 0")
    from ..cosim.fmus import build_fmus, build_log, default_fmu_dir
    stopped = "interrupted before the first case; nothing written"
    fmu_dir = Path(args.fmu_dir) if args.fmu_dir else default_fmu_dir()
    if not args.no_build:
        try:
            build_fmus(fmu_dir, log=lambda line: (build_log(line), interrupt.check(stopped)))
        except BuildFailed:
            interrupt.check(stopped)      # the terminal's Ctrl-C stopped pythonfmu's builder too
            raise
    interrupt.check(stopped)
    models = tuple(dict.fromkeys(args.fmu)) if args.fmu else FMU_NAMES
    t0 = time.perf_counter()
    try:
        reports = run_fuzz(fmu_dir, models, args.cases, args.seed, args.jobs, args.batch, args.case_timeout,
                           progress=lambda line: print(line, file=sys.stderr, flush=True))
    except Interrupted as exc:
        _keep_partial_report(exc, args)
        raise
    wall, jobs = time.perf_counter() - t0, args.jobs or os.cpu_count()
    lines = format_reports(reports, args.seed)
    lines.append(f"  wall time {wall:.1f} s ({args.cases} cases per FMU, {jobs} jobs)")
    if args.json:
        run = {"jobs": jobs, "batch": args.batch, "wall_seconds": wall,
               "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        text = json.dumps(report_json(reports, args.seed, args.cases, run), indent=2) + "\n"
        write_files({Path(args.json): lambda f: f.write(text)}, before_commit=interrupt.commit)
    else:
        interrupt.commit()
    print("\n".join(lines))
    return 0 if all(r.anomalies == 0 for r in reports) else 1


def _keep_partial_report(exc: BaseException, args: argparse.Namespace) -> None:
    """With --json FILE: the report of the cases finished before the interrupt, as
    FILE's ``.partial.json`` (named in the message); the final FILE is not touched."""
    from ..common.files import write_files
    reports = getattr(exc, "reports", None)
    if not args.json or reports is None or not exc.args:
        note = "; nothing written"
    else:
        path = partial_json_path(Path(args.json))
        doc = dict(report_json(reports, args.seed, args.cases), interrupted=True,
                   cases_done=getattr(exc, "cases_done", None))
        text = json.dumps(doc, indent=2) + "\n"
        try:
            with interrupt.shielded():
                write_files({path: lambda f: f.write(text)})
        except OSError as err:
            note = f"; the partial report could not be written: {err.strerror or err}"
        else:
            note = f"; partial report in {path}"
    exc.args = (f"{exc.args[0]}{note}",) + tuple(exc.args[1:])


if __name__ == "__main__":
    if "--child" in sys.argv[1:]:
        sys.exit(child_main(sys.argv[1:]))
    sys.exit("usage: python -m runner fuzz ... (this module's own entry point is for child processes)")

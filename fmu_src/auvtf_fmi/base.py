"""FMI 2.0 glue for pythonfmu 0.7.0: a declarative, fast, fail-soft co-simulation slave.

Declaring an FMU
----------------
Subclass :class:`FmuBase` in a uniquely named script (class name == script stem) and list the
variables in ``VARIABLES``::

    from auvtf_fmi import FmuBase, Input, Output, Parameter, InvalidParameter

    class AuvPlant(FmuBase):
        description = "REMUS100 attitude plant"
        VARIABLES = (
            Input("tau_y", "N.m", "applied pitch control torque"),
            Output("omega_y", "rad/s", "pitch rate", initial="calculated"),
            Parameter("u0", "m/s", "surge speed", 1.5, gt=0.0),
            Parameter("roll_mode", None, "roll mode", "locked", choices=("locked", "free")),
        )

        def on_create(self):                   # private state; runs on instantiate AND fmi2Reset
            self.omega = [0.0, 0.0, 0.0]

        def on_initialize(self):               # parameters are set and range-checked here
            p = self.params()                  # {name: value}
            if p["u0"] > 3.0:
                raise InvalidParameter("u0", p["u0"], "must be <= 3")
            self.set_outputs([...])            # optional: initial outputs (initial="calculated")

        def on_step(self, t, h):               # inputs are finite here
            tau_y, = self.inputs()             # Real inputs, declaration order
            ...
            return [omega_y]                   # ALL Real outputs, declaration order

        def get_private_state(self):           # for fmi2Get/SetFMUstate and serialization
            return {"omega": self.omega}       # plain floats/ints/str/lists/dicts (numpy ok)

        def set_private_state(self, state):
            self.omega = state["omega"]

* Type follows the start value (float/int -> Real, bool -> Boolean, str -> String) unless
  ``type="Integer"`` is given.  Real variables need a unit from :data:`UNITS`; others take None.
* What a parameter admits is written into the modelDescription (a ``Tool`` annotation of the
  ScalarVariable, ``Admissible text="(0, inf)"``): ``admissible=`` if given (the core's
  declarations, checked by the core's ``validate()``), else the glue's own bounds or choices.
* Parameter checks: ``gt/ge/lt/le`` bounds, ``choices``, ``check(value) -> reason | None``;
  Real parameters must be finite.  ``range_text`` replaces the generated bound text in messages,
  e.g. ``Parameter("eps", "rad", "...", 0.05, gt=0, lt=2*pi, range_text="(0, 2*pi)")`` rejects
  0 with ``invalid parameter eps = 0: must be in (0, 2*pi)``.  Cross-parameter checks raise
  :class:`InvalidParameter` in ``on_initialize``.  A failed check is sticky: every later doStep
  logs the same message and returns fmi2Discard (until fmi2Reset).
* ``tunable=True`` parameters may change between steps; they are re-checked before the next step
  and ``on_parameters_changed()`` is called.
* Hot path helpers: ``self.inputs()`` (list slice), return a list from ``on_step``.  Cold helpers:
  ``self.value(name)``, ``self.set_value(name, x)``, ``self.params()``, ``self.outputs()``,
  ``self.VR[name]`` (value reference == index into ``self.values``).
* Logging: ``self.log_error/log_warning/log_info(msg)``; '%' is escaped because pythonfmu passes the
  message to the FMI logger as a printf format (an unescaped "%s" crashes fmpy's logger proxy).
  Messages only reach the host if it instantiates with loggingOn=True.

Guarantees: no Python exception ever escapes to the pythonfmu wrapper (which would return
fmi2Fatal and kill the instance); non-finite inputs are rejected before ``on_step`` with
``input NAME = VALUE is not finite``; outputs are committed only if all are finite, so they never
become NaN; any hook exception is logged as one error line and the step returns fmi2Discard.
``doStep(t, h)`` is rejected before ``on_step`` unless ``0 < h <= max_step_size`` (class
attribute ``MAX_STEP_SIZE``, 1e6 s; a subclass may lower ``self._h_max`` in ``on_initialize``)
and t is finite and not before the end of the previous accepted step (relative tolerance
``TIME_TOLERANCE``; a later t, a gap, is accepted).  Life-cycle calls out of order
(setupExperiment or enterInitializationMode after initialization, exitInitializationMode
outside initialization mode) are ignored, logged and make the next doStep fail once; doStep
after terminate is rejected.
Priming step: a model with ``PRIMING = True`` (the controllers) accepts a doStep whose Real inputs
are all exactly 0 while ``awaiting_first_sample()`` is true: ``on_step`` is not called, the outputs
(the initial ones: zero torque) and all state stay as they are, the time advances, and one info
line says so. A host that starts every connection at 0 (fmpy's SSP simulator) makes exactly such
a first Jacobi step before any output has reached an input; all-zero inputs are no valid sample
(R = 0 is no rotation), so the step is taken as "no sample yet" instead of being rejected. The
next step with inputs is the model's first sample; after it, all-zero inputs are judged as usual.
A rejected step keeps the previous Real outputs, but not private state the hook already changed
(compute into locals, assign at the end of ``on_step``, or put it back, as ``auvtf_fmi.models``
does) nor non-Real outputs set by ``set_value``.
Illegal sets (outputs, fixed parameters after initialization, unknown value references) are
ignored, logged, and make the next doStep fail once.  Outputs declare no direct feedthrough
(``dependencies=""``): they change only in doStep.

FMU state (fmi2Get/SetFMUstate, fmi2(De)SerializeFMUstate): a plain dict, serialized as JSON,
with the format marker :data:`STATE_FORMAT`, :data:`STATE_VERSION`, the model name and the GUID
of the FMU (read from its modelDescription.xml), every variable value, the life-cycle phase, the
sticky and one-shot failures, the experiment times, the end of the last step and
``get_private_state()``.  Restoring rebuilds the model with ``on_create`` + ``on_initialize``
when the state's parameters differ from the instance's (or the instance is not initialized), then
calls ``set_private_state``.  A state of another model, another build (GUID) or another format
version, or one that does not fit, is refused: one error line ``setFMUstate failed: ...``, the
instance keeps its previous state exactly, and the next doStep returns fmi2Discard once (pythonfmu
0.7.0 cannot return a non-OK status from fmi2SetFMUstate without killing the instance).

Value references: Real inputs, Real outputs, Real parameters, then other types, each group in
declaration order; ``modelDescription.xml`` lists variables in value-reference order.

Cost per call: ``benchmarks/bench_fmi_calls.py`` times fmpy's getReal/setReal, the raw
fmi2GetReal/fmi2SetReal with prebuilt ctypes arrays and doStep, for an FmuBase model and a plain
pythonfmu model of the same shape (``tests/fixtures/GluePlainFmu.py``, 16 Real inputs, 12 Real
outputs). What the base keeps off the hot path is above: flat lists, no per-call dict lookups.
pythonfmu's C++ and ctypes cost the rest, and fmpy's getReal/setReal add array conversion on top,
so a host should call ``fmi2GetReal``/``fmi2SetReal`` with preallocated arrays.
"""
from __future__ import annotations

import hashlib
import math
import os
import re
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterable, Mapping, Optional, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu._version import __version__ as PYTHONFMU_VERSION
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status
from pythonfmu.fmi2slave import FMI2_MODEL_OPTIONS, Fmi2Slave
from pythonfmu.logmsg import LogMsg

from .files import tree_digest

__all__ = [
    "UNITS",
    "DISPLAY_UNITS",
    "GUID_NAMESPACE",
    "SOURCE_DIGEST_ENV",
    "GENERATION_DATE_ENV",
    "ADMISSIBLE_TOOL",
    "generation_date",
    "Var",
    "Input",
    "Output",
    "Parameter",
    "InvalidParameter",
    "FmuBase",
    "STATE_FORMAT",
    "STATE_VERSION",
    "TIME_TOLERANCE",
    "state_mismatch",
    "tree_digest",
    "guid_from_digest",
]

#: SI base-unit exponents (FMI 2.0 BaseUnit attributes) of every unit an FMU may declare.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "1/s": {"s": -1},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.m.s2": {"kg": 1, "m": 2},
    "kg.m": {"kg": 1, "m": 1},
    "kg/m": {"kg": 1, "m": -1},
    "N.s/m": {"kg": 1, "s": -1},
}

#: Display units written under their unit (display = factor * value).
DISPLAY_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "rad": (("deg", 180.0 / math.pi),),
    "rad/s": (("deg/s", 180.0 / math.pi),),
}

#: Namespace of the reproducible GUIDs (uuid5 over the source digest).
GUID_NAMESPACE = uuid.UUID("6f1d3c1e-8a57-5d2c-9b0e-4a7c2f3e9d10")

#: Environment variable through which build_fmu.py hands the source digest to ``to_xml``.
SOURCE_DIGEST_ENV = "AUVTF_FMI_SOURCE_DIGEST"
#: Environment variable through which build_fmu.py hands ``to_xml`` the generationDateAndTime
#: (ISO 8601, UTC); without it ``SOURCE_DATE_EPOCH`` (seconds) is used, else none is written.
GENERATION_DATE_ENV = "AUVTF_FMI_GENERATION_DATE"

#: The tool name of the per-parameter annotation that says what a parameter admits.
ADMISSIBLE_TOOL = "auvtf_fmi"
#: Marker and layout version of the FMU state dict (and of its serialized JSON).
STATE_FORMAT = "auvtf_fmi.fmu_state"
STATE_VERSION = 1
#: A communication point may lie this much (relative, at least absolute 1e-9 s) before the end of
#: the previous step without counting as time going backwards (floating-point time grids).
TIME_TOLERANCE = 1e-9
_INF = math.inf
_PHASES = ("instantiated", "in initialization mode", "in step mode", "terminated")

_CAUSALITIES = ("input", "output", "parameter")
_TYPES = ("Real", "Integer", "Boolean", "String")
_STATUS_CATEGORY = {
    Fmi2Status.ok: "logAll",
    Fmi2Status.warning: "logStatusWarning",
    Fmi2Status.discard: "logStatusDiscard",
    Fmi2Status.error: "logStatusError",
    Fmi2Status.fatal: "logStatusFatal",
}


def fmt_value(x: Any) -> str:
    """Short, exact text of a value for messages (0.0 -> '0', nan -> 'nan')."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        s = repr(x)
        return s[:-2] if s.endswith(".0") else s
    if isinstance(x, str):
        return repr(x)
    return str(x)


def guid_from_digest(model_name: str, digest: str) -> str:
    """The GUID of a model whose sources hash to digest (stable across rebuilds)."""
    return str(uuid.uuid5(GUID_NAMESPACE, f"{model_name}:{digest}"))


def generation_date(environ: Mapping[str, str] = os.environ) -> Optional[str]:
    """The modelDescription's generationDateAndTime: ``GENERATION_DATE_ENV`` as given, else
    ``SOURCE_DATE_EPOCH`` as UTC ISO 8601, else None (reproducible builds fix one of the two)."""
    text = environ.get(GENERATION_DATE_ENV)
    if text:
        return text
    epoch = environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.strip().isdigit():
        import datetime as dt
        stamp = dt.datetime.fromtimestamp(int(epoch), dt.timezone.utc)
        return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")
    return None


class InvalidParameter(Exception):
    """A parameter value the model rejects; raise it from on_initialize / on_parameters_changed."""

    def __init__(self, name: str, value: Any, reason: str):
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"invalid parameter {name} = {fmt_value(value)}: {reason}")


@dataclass(frozen=True)
class Var:
    """One FMI scalar variable of a model's declarative table."""

    name: str
    causality: str
    unit: Optional[str]
    description: str
    start: Any
    type: str = "Real"
    variability: str = "continuous"
    initial: Optional[str] = None
    gt: Optional[float] = None
    ge: Optional[float] = None
    lt: Optional[float] = None
    le: Optional[float] = None
    choices: Optional[tuple] = None
    check: Optional[Callable[[Any], Optional[str]]] = None
    range_text: Optional[str] = None
    admissible: Optional[str] = None

    def __post_init__(self) -> None:
        """Reject inconsistent declarations at class-creation (= build) time."""
        n = self.name
        if not n.isidentifier():
            raise ValueError(f"variable name {n!r} is not a flat identifier")
        if self.causality not in _CAUSALITIES:
            raise ValueError(f"{n}: causality must be one of {_CAUSALITIES}")
        if self.type not in _TYPES:
            raise ValueError(f"{n}: type must be one of {_TYPES}")
        if not self.description:
            raise ValueError(f"{n}: a description is required")
        if self.type == "Real":
            if self.unit not in UNITS:
                raise ValueError(f"{n}: unit {self.unit!r} is not in auvtf_fmi.UNITS")
            if isinstance(self.start, bool) or not isinstance(self.start, (int, float)):
                raise ValueError(f"{n}: Real start must be a number")
            if not math.isfinite(self.start):
                raise ValueError(f"{n}: start must be finite")
            object.__setattr__(self, "start", float(self.start))
        else:
            if self.unit is not None:
                raise ValueError(f"{n}: only Real variables carry a unit")
            py = {"Integer": int, "Boolean": bool, "String": str}[self.type]
            if type(self.start) is not py:
                raise ValueError(f"{n}: {self.type} start must be {py.__name__}")
            if self.variability == "continuous":
                raise ValueError(f"{n}: {self.type} variables cannot be continuous")
        if self.causality == "parameter" and self.variability not in ("fixed", "tunable"):
            raise ValueError(f"{n}: parameters are fixed or tunable")
        if self.causality != "parameter" and self.variability not in ("continuous", "discrete"):
            raise ValueError(f"{n}: inputs/outputs are continuous or discrete")
        if self.initial not in (None, "exact", "calculated"):
            raise ValueError(f"{n}: initial must be 'exact' or 'calculated'")
        if self.initial is not None and self.causality != "output":
            raise ValueError(f"{n}: initial is only declared for outputs")
        if self.causality != "parameter" and (
            self.choices or self.check or any(b is not None for b in (self.gt, self.ge, self.lt, self.le))
        ):
            raise ValueError(f"{n}: validators are only for parameters")
        if self.causality == "parameter":
            reason = self.violation(self.start)
            if reason:
                raise ValueError(f"{n}: start {fmt_value(self.start)} is invalid: {reason}")

    def violation(self, value: Any) -> Optional[str]:
        """Why value is not acceptable for this parameter, or None if it is."""
        if self.type == "Real" and not math.isfinite(value):
            return "must be finite"
        if self.choices is not None and value not in self.choices:
            return "must be one of " + ", ".join(fmt_value(c) for c in self.choices)
        lo = self.gt if self.gt is not None else self.ge
        hi = self.lt if self.lt is not None else self.le
        bad = (
            (self.gt is not None and not value > self.gt)
            or (self.ge is not None and not value >= self.ge)
            or (self.lt is not None and not value < self.lt)
            or (self.le is not None and not value <= self.le)
        )
        if bad:
            if self.range_text:
                text = self.range_text
            elif lo is not None and hi is not None:
                text = (("(" if self.gt is not None else "[") + f"{fmt_value(lo)}, {fmt_value(hi)}"
                        + (")" if self.lt is not None else "]"))
            else:
                op, b = next((o, b) for o, b in ((">", self.gt), (">=", self.ge), ("<", self.lt),
                                                 ("<=", self.le)) if b is not None)
                return f"must be {op} {fmt_value(b)}"
            return f"must be in {text}"
        if self.check is not None:
            try:
                return self.check(value)
            except Exception as exc:  # a broken validator must not kill the instance
                return f"check failed: {type(exc).__name__}: {exc}"
        return None

    def admissible_text(self) -> Optional[str]:
        """What a parameter admits, as one line: ``admissible`` if declared, else its choices or
        interval (``(0, inf)``), else "any finite value" (Real) / "any integer" / "any text"
        without checks; None with only a ``check``."""
        if self.admissible:
            return self.admissible
        if self.choices:
            return " | ".join(fmt_value(c).strip("'") for c in self.choices)
        lo = self.gt if self.gt is not None else self.ge
        hi = self.lt if self.lt is not None else self.le
        if lo is not None or hi is not None:
            return (("(" if lo is None or self.gt is not None else "[")
                    + ("-inf" if lo is None else fmt_value(float(lo))) + ", "
                    + ("inf" if hi is None else fmt_value(float(hi)))
                    + (")" if hi is None or self.lt is not None else "]"))
        if self.check is None:
            return {"Real": "any finite value", "Integer": "any integer", "Boolean": "true | false"}.get(
                self.type, "any text")
        return None

    def to_xml(self, vr: int) -> Element:
        """The ScalarVariable element, with unit, start, inclusive bounds and, for a parameter,
        what it admits (a tool annotation, ``<Tool name="auvtf_fmi"><Admissible text=.../>``)."""
        attrib = {"name": self.name, "valueReference": str(vr), "description": self.description,
                  "causality": self.causality, "variability": self.variability}
        if self.initial is not None:
            attrib["initial"] = self.initial
        sv = Element("ScalarVariable", attrib)
        tattr: dict[str, str] = {}
        if self.type == "Real":
            tattr["unit"] = self.unit
            if self.ge is not None:
                tattr["min"] = repr(float(self.ge))
            if self.le is not None:
                tattr["max"] = repr(float(self.le))
        if self.initial != "calculated":
            s = self.start
            tattr["start"] = (repr(s) if self.type == "Real" else
                              ("true" if s else "false") if self.type == "Boolean" else str(s))
        SubElement(sv, self.type, tattr)
        text = self.admissible_text() if self.causality == "parameter" else None
        if text:
            tool = SubElement(SubElement(sv, "Annotations"), "Tool", {"name": ADMISSIBLE_TOOL})
            SubElement(tool, "Admissible", {"text": text})
        return sv


def _infer_type(start: Any, type_: Optional[str]) -> str:
    if type_ is not None:
        return type_
    if isinstance(start, bool):
        return "Boolean"
    if isinstance(start, str):
        return "String"
    return "Real"


def Input(name: str, unit: Optional[str], description: str, start: Any = 0.0, *,
          type: Optional[str] = None, variability: Optional[str] = None) -> Var:
    """An input (continuous if Real, discrete otherwise)."""
    t = _infer_type(start, type)
    return Var(name, "input", unit, description, start, t,
               variability or ("continuous" if t == "Real" else "discrete"))


def Output(name: str, unit: Optional[str], description: str, start: Any = 0.0, *,
           initial: str = "exact", type: Optional[str] = None,
           variability: Optional[str] = None) -> Var:
    """An output; initial="calculated" if on_initialize computes it from parameters."""
    t = _infer_type(start, type)
    return Var(name, "output", unit, description, start, t,
               variability or ("continuous" if t == "Real" else "discrete"), initial)


def Parameter(name: str, unit: Optional[str], description: str, start: Any, *,
              gt: Optional[float] = None, ge: Optional[float] = None,
              lt: Optional[float] = None, le: Optional[float] = None,
              choices: Optional[Iterable[Any]] = None,
              check: Optional[Callable[[Any], Optional[str]]] = None,
              range_text: Optional[str] = None, tunable: bool = False,
              type: Optional[str] = None, admissible: Optional[str] = None) -> Var:
    """A fixed (or tunable) parameter with optional bounds, choices and custom check
    (``admissible``: what it admits, as text, where the glue does not check it itself)."""
    return Var(name, "parameter", unit, description, start, _infer_type(start, type),
               "tunable" if tunable else "fixed", None, gt, ge, lt, le,
               tuple(choices) if choices is not None else None, check, range_text, admissible)


def _plain(x: Any) -> Any:
    """Deep copy of x as JSON-safe plain Python (numpy arrays/scalars via tolist)."""
    t = type(x)
    if t is float or t is int or t is str or t is bool or x is None:
        return x
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if not isinstance(k, str):
                raise TypeError(f"private state key {k!r} is not a str")
            out[k] = _plain(v)
        return out
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "tolist"):
        return _plain(x.tolist())
    for base in (bool, int, float, str):
        if isinstance(x, base):
            return base(x)
    raise TypeError(f"private state value of type {t.__name__} is not plain data")


def state_mismatch(template: Any, value: Any, path: str = "state") -> Optional[str]:
    """Where plain data ``value`` does not have the shape of ``template`` (None if it does).

    Dicts need the same keys, lists the same length; numbers match numbers or None (a float
    that is None before the first step), booleans and strings their own type.
    """
    if isinstance(template, dict):
        if not isinstance(value, dict) or set(value) != set(template):
            return f"{path}: expected the keys {sorted(template)}"
        for key in template:
            problem = state_mismatch(template[key], value[key], f"{path}.{key}")
            if problem:
                return problem
        return None
    if isinstance(template, list):
        if not isinstance(value, list) or len(value) != len(template):
            return f"{path}: expected a list of {len(template)}"
        for i, (a, b) in enumerate(zip(template, value)):
            problem = state_mismatch(a, b, f"{path}[{i}]")
            if problem:
                return problem
        return None
    if isinstance(template, bool):
        return None if type(value) is bool else f"{path}: expected a boolean"
    if isinstance(template, str):
        return None if type(value) is str else f"{path}: expected a string"
    if type(value) in (int, float) or value is None:
        return None
    return f"{path}: expected a number"


def _time_floor(t_end: float) -> float:
    """The earliest communication point accepted after a step that ended at t_end."""
    return t_end - TIME_TOLERANCE * max(1.0, abs(t_end))


#: References to FMU script module namespaces; see _compensate_findclass_decref.
_SCRIPT_GLOBALS: list = []


def _compensate_findclass_decref(cls: type) -> None:
    """Work around a reference-count bug in pythonfmu 0.7.0's C++ loader.

    Every fmi2Instantiate runs ``findClass``, which executes the FMU script in the script
    module's namespace and then calls ``Py_DECREF`` on that namespace, a *borrowed* reference.
    After a few instantiations in one process the namespace is freed while the module still
    uses it, and the next fmi2Instantiate fails ("module has no attribute ...") or crashes the
    host. The class statement of the script runs once per findClass, so holding one reference
    to the namespace per class creation balances the loader's extra decrement exactly.
    """
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _SCRIPT_GLOBALS.append(module.__dict__)


class FmuBase(Fmi2Slave):
    """Declarative FMI 2.0 co-simulation slave; see the module docstring for the API."""

    VARIABLES: ClassVar[Sequence[Var]] = ()
    #: name -> value reference (== index into self.values); filled per subclass.
    VR: ClassVar[dict[str, int]] = {}
    INPUT_NAMES: ClassVar[tuple[str, ...]] = ()
    OUTPUT_NAMES: ClassVar[tuple[str, ...]] = ()
    #: Written into the CoSimulation element (build options passed to pythonfmu override them).
    MODEL_OPTIONS: ClassVar[dict[str, bool]] = {"canGetAndSetFMUstate": True,
                                                "canSerializeFMUstate": True}
    #: Largest communication step doStep accepts (s); see the module docstring.
    MAX_STEP_SIZE: ClassVar[float] = 1e6
    #: Whether all-zero inputs before the first sample make a priming step (module docstring).
    PRIMING: ClassVar[bool] = False
    #: The DefaultExperiment every FMU declares: 0 .. 10 s at the project's step, 0.1 s.
    default_experiment: ClassVar[DefaultExperiment] = DefaultExperiment(start_time=0.0, stop_time=10.0,
                                                                        step_size=0.1)

    _VARS: ClassVar[tuple[Var, ...]] = ()
    _START: ClassVar[list] = []
    _NI: ClassVar[int] = 0
    _NO: ClassVar[int] = 0
    _KIND: ClassVar[tuple[str, ...]] = ()
    _PARAM_IDX: ClassVar[tuple[int, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Lay out value references once per class: Real in, Real out, Real par, the rest."""
        super().__init_subclass__(**kwargs)
        _compensate_findclass_decref(cls)
        table = tuple(cls.__dict__.get("VARIABLES", cls.VARIABLES))
        names = [v.name for v in table]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"{cls.__name__}: duplicate variable names {sorted(dup)}")
        real = [v for v in table if v.type == "Real"]
        order = ([v for v in real if v.causality == "input"]
                 + [v for v in real if v.causality == "output"]
                 + [v for v in real if v.causality == "parameter"]
                 + [v for v in table if v.type != "Real"])
        cls._VARS = tuple(order)
        cls.VR = {v.name: i for i, v in enumerate(order)}
        cls._START = [v.start for v in order]
        cls._NI = sum(1 for v in real if v.causality == "input")
        cls._NO = sum(1 for v in real if v.causality == "output")
        cls._KIND = tuple(v.type for v in order)
        cls._PARAM_IDX = tuple(i for i, v in enumerate(order) if v.causality == "parameter")
        cls.INPUT_NAMES = tuple(v.name for v in order[:cls._NI])
        cls.OUTPUT_NAMES = tuple(v.name for v in order[cls._NI:cls._NI + cls._NO])

    def __init__(self, **kwargs: Any) -> None:
        """Set up all state (pythonfmu calls this again on fmi2Reset); never raises."""
        super().__init__(**kwargs)
        self.values: list = list(self._START)
        self._phase = 0                     # index into _PHASES
        self._fail: Optional[str] = None    # sticky failure reported by every doStep
        self._pending: Optional[str] = None  # one-shot failure (illegal set) for the next doStep
        self._dirty = False                 # a tunable parameter changed since the last step
        self._initialized = False           # on_initialize ran (the model exists)
        self._get_cache: dict[tuple, Any] = {}
        self._set_cache: dict[tuple, Any] = {}
        self.start_time = 0.0
        self.stop_time: Optional[float] = None
        self._t_end: Optional[float] = None  # end of the last accepted step (or the start time)
        self._t_min = -math.inf             # earliest communication point doStep accepts
        self._h_max = float(self.MAX_STEP_SIZE)
        self._guid: Optional[str] = None
        self._guid_read = False
        self._restoring = False             # set_outputs is a no-op while a state is restored
        self._dedupe_sys_path()
        self._report_core()
        try:
            self.on_create()
        except BaseException as exc:
            self._fail = f"on_create failed: {type(exc).__name__}: {exc}"
            self._log(Fmi2Status.error, self._fail)

    def _report_core(self) -> None:
        """Log one line if this FMU carries the compiled core (``auvtf.compiled``) but runs the
        pure-Python one: another Python version or platform, or a host that had already imported
        ``auvtf`` as pure Python (the results are the same bit for bit, only slower)."""
        try:
            core = getattr(sys.modules.get("auvtf"), "CORE", None)
            res = self.resources
            if core is not None and not core.compiled and res and \
                    os.path.isfile(os.path.join(res, "auvtf", "_compiled", "core_stamp.json")):
                self.log_info(f"running the pure-Python core, not the compiled one this FMU carries: {core.reason}")
        except Exception:
            pass

    def _dedupe_sys_path(self) -> None:
        """Drop repeated copies of our resources dir that pythonfmu adds on every instantiate."""
        try:
            res, path = self.resources, sys.path
            if res and path.count(res) > 1:
                first = path.index(res) + 1
                path[first:] = [p for p in path[first:] if p != res]
        except Exception:
            pass

    # ----------------------------------------------------------------- hooks (override these)
    def on_create(self) -> None:
        """Create private state; called on instantiate and on fmi2Reset."""

    def on_initialize(self) -> None:
        """Called at exitInitializationMode after all parameters passed their checks."""

    def on_step(self, t: float, h: float) -> Sequence[float]:
        """Advance over [t, t + h]; return all Real outputs in declaration order."""
        return self.values[self._NI:self._NI + self._NO]

    def on_parameters_changed(self) -> None:
        """Called before a step after tunable parameters changed (and passed their checks)."""

    def awaiting_first_sample(self) -> bool:
        """Whether the model has taken no input sample yet (consulted only if ``PRIMING``)."""
        return False

    def on_terminate(self) -> None:
        """Called at fmi2Terminate."""

    def get_private_state(self) -> dict:
        """Extra state beyond the registered variables, as plain data (for FMU state)."""
        return {}

    def set_private_state(self, state: dict) -> None:
        """Restore what get_private_state returned (a private deep copy)."""

    # ----------------------------------------------------------------- helpers for subclasses
    def inputs(self) -> list[float]:
        """Current Real inputs in declaration order (a copy)."""
        return self.values[:self._NI]

    def outputs(self) -> list[float]:
        """Current Real outputs in declaration order (a copy)."""
        return self.values[self._NI:self._NI + self._NO]

    def set_outputs(self, outs: Sequence[float]) -> None:
        """Set all Real outputs (e.g. from on_initialize); raises ValueError if any is non-finite.

        While an FMU state is restored (``on_initialize`` rebuilds the model) this does nothing:
        the state's own outputs are installed afterwards.
        """
        if self._restoring:
            return
        outs = [float(x) for x in outs]
        bad = self._first_nonfinite(outs, self._NI, len(outs) == self._NO)
        if bad:
            raise ValueError(bad)
        self.values[self._NI:self._NI + self._NO] = outs

    def value(self, name: str) -> Any:
        """Current value of any variable by name."""
        return self.values[self.VR[name]]

    def set_value(self, name: str, x: Any) -> None:
        """Set any variable by name (for non-Real outputs); no checks beyond the type."""
        k = self.VR[name]
        self.values[k] = self._coerce(k, x)

    def params(self) -> dict[str, Any]:
        """All parameter values by name."""
        v = self.values
        return {var.name: v[k] for k, var in enumerate(self._VARS) if var.causality == "parameter"}

    def log_error(self, msg: str) -> None:
        """Log msg with fmi2Error status."""
        self._log(Fmi2Status.error, msg)

    def log_warning(self, msg: str) -> None:
        """Log msg with fmi2Warning status."""
        self._log(Fmi2Status.warning, msg)

    def log_info(self, msg: str) -> None:
        """Log msg with fmi2OK status."""
        self._log(Fmi2Status.ok, msg)

    def _log(self, status: Fmi2Status, msg: str) -> None:
        """Queue one log line; '%' escaped since the wrapper hands it on as a printf format."""
        text = str(msg).replace("%", "%%").replace("\r", " ").replace("\n", " ")
        self.log_queue.append(LogMsg(status, _STATUS_CATEGORY[status], text))

    # ----------------------------------------------------------------- FMI life cycle
    def setup_experiment(self, start_time: float, stop_time: Optional[float],
                         tolerance: Optional[float]) -> None:
        """Remember the experiment's start and stop time (only before initialization)."""
        try:
            if self._phase != 0:
                self._out_of_order("fmi2SetupExperiment", "only allowed before initialization")
                return
            if not math.isfinite(start_time):
                self._fail = f"fmi2SetupExperiment: startTime = {fmt_value(float(start_time))} is not finite"
                self._log(Fmi2Status.error, self._fail)
                return
            self.start_time, self.stop_time = start_time, stop_time
            self._t_end = float(start_time)
            self._t_min = _time_floor(self._t_end)
        except BaseException as exc:
            self._log(Fmi2Status.error, f"setupExperiment failed: {type(exc).__name__}: {exc}")

    def enter_initialization_mode(self) -> None:
        """Enter initialization mode (fixed parameters stay settable); only once."""
        if self._phase != 0:
            self._out_of_order("fmi2EnterInitializationMode",
                               "only allowed once, before exitInitializationMode")
            return
        self._phase = 1

    def _out_of_order(self, function: str, why: str) -> None:
        """Ignore a life-cycle call made in the wrong phase: log it, fail the next doStep once."""
        self._pending = f"{function} ignored: {why} (the instance is {_PHASES[self._phase]})"
        self._log(Fmi2Status.error, self._pending)

    def exit_initialization_mode(self) -> None:
        """Check every parameter, then run on_initialize; failures become sticky step errors."""
        if self._phase != 1:
            self._out_of_order("fmi2ExitInitializationMode", "only allowed in initialization mode")
            return
        self._phase = 2
        if self._fail is not None:
            return
        try:
            v = self.values
            for k, var in enumerate(self._VARS):
                if var.causality == "parameter":
                    reason = var.violation(v[k])
                    if reason:
                        raise InvalidParameter(var.name, v[k], reason)
            self.on_initialize()
            self._dirty = False
            self._initialized = True
        except (InvalidParameter, ValueError) as exc:
            # The core's parameter checks raise ValueError with a user-facing message.
            self._fail = str(exc)
        except BaseException as exc:
            self._fail = f"on_initialize failed: {type(exc).__name__}: {exc}"
        if self._fail is not None:
            self._log(Fmi2Status.error, self._fail)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Check step, time and inputs, run on_step, commit outputs only if all are finite; never raises."""
        try:
            if self._fail is not None or self._pending is not None or self._phase != 2 or self._dirty:
                msg = self._step_precondition()
                if msg is not None:
                    self._log(Fmi2Status.error, msg)
                    return False
            if not (0.0 < step_size <= self._h_max and self._t_min <= current_time < _INF):
                self._log(Fmi2Status.error, self._step_problem(current_time, step_size))
                return False
            v = self.values
            ni = self._NI
            ins = v[:ni]
            if self.PRIMING and not any(ins) and self.awaiting_first_sample():
                self._log(Fmi2Status.ok, f"doStep at t = {fmt_value(current_time)}: every input is 0 before "
                          "the first sample (no output has reached the inputs yet): a priming step, the "
                          "initial outputs kept, nothing advanced")
                self._t_end = current_time + step_size
                self._t_min = _time_floor(self._t_end)
                return True
            if not math.isfinite(sum(ins)):
                bad = self._first_nonfinite(ins, 0, True)
                if bad:
                    self._log(Fmi2Status.error, f"{bad} at t = {fmt_value(current_time)}")
                    return False
            outs = self.on_step(current_time, step_size)
            if type(outs) is not list:
                if outs is None:
                    raise TypeError("on_step must return the Real outputs")
                outs = [float(x) for x in outs]
            if len(outs) != self._NO or not math.isfinite(sum(outs)):
                bad = self._first_nonfinite(outs, ni, len(outs) == self._NO)
                if bad:
                    self._log(Fmi2Status.error, f"{bad} after the step at t = "
                              f"{fmt_value(current_time)}; previous outputs kept")
                    return False
            v[ni:ni + self._NO] = outs
            t_end = self._t_end = current_time + step_size
            self._t_min = _time_floor(t_end)
            return True
        except BaseException as exc:
            self._log(Fmi2Status.error, f"doStep at t = {fmt_value(current_time)} failed: "
                      f"{type(exc).__name__}: {exc}")
            return False

    def _step_precondition(self) -> Optional[str]:
        """Why the step must be rejected before on_step (sticky/pending errors, tunables)."""
        if self._fail is not None:
            return self._fail
        if self._pending is not None:
            msg, self._pending = self._pending, None
            return msg
        if self._phase != 2:
            return ("doStep called after fmi2Terminate" if self._phase == 3 else
                    "doStep called before exitInitializationMode")
        v = self.values
        for k, var in enumerate(self._VARS):
            if var.variability == "tunable":
                reason = var.violation(v[k])
                if reason:
                    return str(InvalidParameter(var.name, v[k], reason))
        self._dirty = False
        try:
            self.on_parameters_changed()
        except InvalidParameter as exc:
            self._dirty = True
            return str(exc)
        return None

    def _step_problem(self, t: float, h: float) -> str:
        """Why doStep(t, h) is rejected (called when the fast check failed)."""
        where = f"doStep(t = {fmt_value(float(t))}, h = {fmt_value(float(h))}) rejected: "
        if not math.isfinite(t):
            return where + "the communication point t is not finite"
        if not math.isfinite(h):
            return where + "the communication step h is not finite"
        if not h > 0.0:
            return where + "the communication step h must be > 0"
        if h > self._h_max:
            return where + f"the communication step h must be <= {fmt_value(self._h_max)} s for this FMU"
        return (where + "time goes backwards: the previous step ended at t = "
                f"{fmt_value(self._t_end)} (restore an FMU state to go back)")

    def _first_nonfinite(self, xs: Sequence[Any], offset: int, length_ok: bool) -> Optional[str]:
        """Message naming the first non-finite Real in xs (vr offset), or a length mismatch."""
        if not length_ok:
            return f"on_step returned {len(xs)} outputs, expected {self._NO}"
        for i, x in enumerate(xs):
            if not math.isfinite(x):
                var = self._VARS[offset + i]
                return f"{var.causality} {var.name} = {fmt_value(float(x))} is not finite"
        return None

    def terminate(self) -> None:
        """Run on_terminate, logging (not raising) its errors; later doSteps are rejected."""
        try:
            self._phase = 3
            self.on_terminate()
        except BaseException as exc:
            self._log(Fmi2Status.error, f"on_terminate failed: {type(exc).__name__}: {exc}")

    # ----------------------------------------------------------------- get/set
    def get_real(self, vrs: list[int]) -> list[float]:
        """Real values; request patterns are validated once and cached (slices if contiguous)."""
        try:
            s = self._get_cache[tuple(vrs)]
            if type(s) is slice:
                return self.values[s]
            v = self.values
            return [v[i] for i in s]
        except KeyError:
            return self._get_slow(vrs, "Real", float("nan"))
        except BaseException as exc:
            self._log(Fmi2Status.error, f"getReal failed: {type(exc).__name__}: {exc}")
            return [float("nan")] * len(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """Set Real values; input-only patterns take a cached fast path, the rest are checked."""
        try:
            s = self._set_cache[tuple(vrs)]
            if type(s) is slice:
                self.values[s] = values
            else:
                v = self.values
                for i, x in zip(s, values):
                    v[i] = x
        except KeyError:
            self._set_slow(vrs, values, "Real")
        except BaseException as exc:
            self._log(Fmi2Status.error, f"setReal failed: {type(exc).__name__}: {exc}")

    def get_integer(self, vrs: list[int]) -> list[int]:
        """Integer values by value reference."""
        return self._get_slow(vrs, "Integer", 0)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """Boolean values by value reference."""
        return self._get_slow(vrs, "Boolean", False)

    def get_string(self, vrs: list[int]) -> list[str]:
        """String values by value reference."""
        return self._get_slow(vrs, "String", "")

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """Set Integer values by value reference."""
        self._set_slow(vrs, values, "Integer")

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """Set Boolean values by value reference."""
        self._set_slow(vrs, values, "Boolean")

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """Set String values by value reference."""
        self._set_slow(vrs, values, "String")

    def _get_slow(self, vrs: list[int], kind: str, dummy: Any) -> list:
        """Checked get; caches valid Real patterns; bad references log and yield dummies."""
        try:
            kinds, v, n = self._KIND, self.values, len(self._KIND)
            bad = [i for i in vrs if not (0 <= i < n and kinds[i] == kind)]
            if bad:
                self._log(Fmi2Status.error, f"get{kind}: value references {bad} are not {kind} "
                          "variables of this FMU")
                return [v[i] if 0 <= i < n and kinds[i] == kind else dummy for i in vrs]
            if kind == "Real":
                self._remember(self._get_cache, vrs)
            return [v[i] for i in vrs]
        except BaseException as exc:
            self._log(Fmi2Status.error, f"get{kind} failed: {type(exc).__name__}: {exc}")
            return [dummy] * len(vrs)

    def _set_slow(self, vrs: list[int], values: list, kind: str) -> None:
        """Checked set: inputs always, parameters per phase/variability, never outputs."""
        try:
            kinds, n, ni = self._KIND, len(self._KIND), self._NI
            problems = []
            inputs_only = True
            for i, x in zip(vrs, values):
                if not (0 <= i < n and kinds[i] == kind):
                    problems.append(f"value reference {i} is not a {kind} variable")
                    inputs_only = False
                    continue
                var = self._VARS[i]
                if var.causality == "input":
                    self.values[i] = self._coerce(i, x)
                    continue
                inputs_only = False
                if var.causality == "output":
                    problems.append(f"output {var.name} cannot be set")
                elif var.variability == "fixed" and self._phase >= 2:
                    problems.append(f"fixed parameter {var.name} cannot be set after "
                                    "initialization")
                else:
                    self.values[i] = self._coerce(i, x)
                    if self._phase >= 2:
                        self._dirty = True
            if inputs_only and kind == "Real" and len(vrs) == len(values):
                self._remember(self._set_cache, vrs)
            if problems:
                msg = f"set{kind} ignored: " + "; ".join(problems)
                self._pending = msg
                self._log(Fmi2Status.error, msg)
        except BaseException as exc:
            self._pending = f"set{kind} failed: {type(exc).__name__}: {exc}"
            self._log(Fmi2Status.error, self._pending)

    def _coerce(self, k: int, x: Any) -> Any:
        """x converted to the Python type of variable k."""
        kind = self._KIND[k]
        return float(x) if kind == "Real" else int(x) if kind == "Integer" else \
            bool(x) if kind == "Boolean" else str(x)

    @staticmethod
    def _remember(cache: dict, vrs: list[int]) -> None:
        """Cache a validated pattern as a slice (contiguous, ascending) or an index tuple."""
        if len(cache) > 256:
            cache.clear()
        key = tuple(vrs)
        if key and list(key) == list(range(key[0], key[0] + len(key))):
            cache[key] = slice(key[0], key[0] + len(key))
        else:
            cache[key] = key

    # ----------------------------------------------------------------- FMU state
    def _model_guid(self) -> Optional[str]:
        """The GUID in the FMU's modelDescription.xml (None outside an extracted FMU); cached."""
        if not self._guid_read:
            self._guid_read = True
            try:
                if self.resources:
                    text = (Path(self.resources).parent / "modelDescription.xml").read_text("utf-8", "replace")
                    m = re.search(r'<fmiModelDescription[^>]*?\sguid="([^"]*)"', text)
                    self._guid = m.group(1) if m else None
            except OSError:
                self._guid = None
        return self._guid

    def _get_fmu_state(self) -> dict:
        """A self-contained, versioned copy of all variables, flags, times and private state."""
        try:
            return {"format": STATE_FORMAT, "version": STATE_VERSION, "model": type(self).__name__,
                    "guid": self._model_guid(), "values": list(self.values), "phase": self._phase,
                    "initialized": self._initialized, "fail": self._fail, "pending": self._pending,
                    "dirty": self._dirty,
                    "start_time": self.start_time, "stop_time": self.stop_time, "t_end": self._t_end,
                    "private": _plain(self.get_private_state())}
        except BaseException as exc:
            msg = f"getFMUstate failed: {type(exc).__name__}: {exc}"
            self._log(Fmi2Status.error, msg)
            return {"invalid": msg}

    def _state_problem(self, state: Any) -> Optional[str]:
        """Why ``state`` cannot be restored into this instance (envelope and variables), or None."""
        if not isinstance(state, dict):
            return "not an FMU state"
        if "invalid" in state:
            return f"the state is unusable ({state['invalid']})"
        if state.get("format") != STATE_FORMAT:
            return "not an FMU state of auvtf_fmi (format marker missing)"
        if state.get("version") != STATE_VERSION:
            return (f"state format version {fmt_value(state.get('version'))} is not supported "
                    f"(this FMU reads version {STATE_VERSION})")
        me = type(self).__name__
        if state.get("model") != me:
            return f"the state belongs to model {fmt_value(state.get('model'))}, this FMU is {me!r}"
        guid = self._model_guid()
        if state.get("guid") != guid:
            return (f"the state was saved by another build of {me} (guid {state.get('guid')}, "
                    f"this FMU has guid {guid})")
        values = state.get("values")
        if not isinstance(values, list) or len(values) != len(self.values):
            got = len(values) if isinstance(values, list) else "no"
            return f"the state has {got} values, expected {len(self.values)}"
        # Outputs are always finite; parameters too once initialized without error.
        live = state.get("initialized") is True and state.get("fail") is None
        for k, (kind, x) in enumerate(zip(self._KIND, values)):
            ok = (type(x) in (int, float) if kind == "Real"
                  else type(x) is int and -2 ** 31 <= x < 2 ** 31 if kind == "Integer"   # a C int
                  else type(x) is bool if kind == "Boolean" else type(x) is str)
            if not ok:
                return f"value of {self._VARS[k].name} in the state is not a {kind}"
            causality = self._VARS[k].causality
            if kind == "Real" and not math.isfinite(x) and (causality == "output"
                                                            or causality == "parameter" and live):
                return f"{causality} {self._VARS[k].name} = {fmt_value(float(x))} in the state is not finite"
        checks = (("phase", lambda x: type(x) is int and 0 <= x < len(_PHASES)),
                  ("initialized", lambda x: type(x) is bool),
                  ("fail", lambda x: x is None or type(x) is str),
                  ("pending", lambda x: x is None or type(x) is str),
                  ("dirty", lambda x: type(x) is bool),
                  ("start_time", lambda x: type(x) in (int, float)),
                  ("stop_time", lambda x: x is None or type(x) in (int, float)),
                  ("t_end", lambda x: x is None or type(x) in (int, float)),
                  ("private", lambda x: isinstance(x, dict)))
        for key, ok in checks:
            if key not in state or not ok(state[key]):
                return f"entry {key!r} of the state is missing or malformed"
        return None

    def _set_fmu_state(self, state: dict) -> None:
        """Restore a state from _get_fmu_state (possibly deserialized); all or nothing, never raises.

        A refused state is logged, leaves the instance exactly as it was and makes the next
        doStep return fmi2Discard once.
        """
        try:
            problem = self._state_problem(state)
            if problem is None:
                backup = dict(self.__dict__)
                backup["values"] = list(self.values)
                backup_private = _plain(self.get_private_state())
                try:
                    self._apply_state(state)
                    return
                except BaseException as exc:
                    problem = f"{type(exc).__name__}: {exc}"
                    self._rollback(backup, backup_private)
            self._pending = f"setFMUstate failed: {problem}; the instance keeps its previous state"
            self._log(Fmi2Status.error, self._pending)
        except BaseException as exc:
            self._fail = f"setFMUstate failed: {type(exc).__name__}: {exc}"
            self._log(Fmi2Status.error, self._fail)

    def _apply_state(self, state: dict) -> None:
        """Install a checked state: values, model rebuilt if its parameters differ, private state."""
        values = [self._coerce(k, x) for k, x in enumerate(state["values"])]
        phase, fail = state["phase"], state["fail"]
        live = state["initialized"] and fail is None
        same = (self._initialized and self._fail is None
                and all(values[k] == self.values[k] for k in self._PARAM_IDX))
        self.values = list(values)
        self.start_time, self.stop_time = state["start_time"], state["stop_time"]
        if live and not same:
            self.on_create()
            self._restoring = True
            try:
                self.on_initialize()        # the model of the state's parameters
            finally:
                self._restoring = False
            self.values = list(values)      # whatever on_initialize set, the state's values win
        elif not live:
            self.on_create()
        if live:
            self.set_private_state(_plain(state["private"]))
        self._phase, self._fail, self._pending = phase, fail, state["pending"]
        self._initialized = state["initialized"]
        self._dirty = state["dirty"]
        t_end = state["t_end"]
        self._t_end = None if t_end is None else float(t_end)
        self._t_min = -math.inf if t_end is None else _time_floor(float(t_end))

    def _rollback(self, backup: dict, private: dict) -> None:
        """Put back the attributes and private state saved before a failed restore."""
        try:
            self.__dict__.clear()
            self.__dict__.update(backup)
            if self._initialized and self._fail is None:
                self.set_private_state(private)
        except BaseException as exc:
            self._fail = f"setFMUstate failed and the previous state could not be put back: {exc}"

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        """JSON bytes of a state (floats round-trip exactly via repr; NaN as the NaN token)."""
        import json
        try:
            return json.dumps(state, separators=(",", ":")).encode("utf-8")
        except BaseException as exc:
            return json.dumps({"invalid": f"serialization failed: {exc}"}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        """Parse bytes from _fmu_state_to_bytes; garbage yields an 'invalid' state."""
        import json
        try:
            state = json.loads(data.decode("utf-8"))
            return state if isinstance(state, dict) else {"invalid": "not a state object"}
        except BaseException as exc:
            return {"invalid": f"deserialization failed: {type(exc).__name__}: {exc}"}

    # ----------------------------------------------------------------- model description
    def _source_digest(self) -> str:
        """Digest the GUID derives from: build_fmu.py's, else a hash of the staged resources."""
        env = os.environ.get(SOURCE_DIGEST_ENV)
        if env:
            return env
        if self.resources and Path(self.resources).is_dir():
            return tree_digest(self.resources)
        import inspect
        files = [inspect.getsourcefile(c) for c in type(self).__mro__ if c.__module__ != "builtins"]
        h = hashlib.sha256()
        for f in sorted({f for f in files if f}):
            h.update(Path(f).read_bytes())
        return h.hexdigest()

    def to_xml(self, model_options: Mapping[str, Any] = {}) -> Element:
        """modelDescription with units, UnitDefinitions, full ModelStructure, reproducible GUID."""
        cls = type(self)
        attrib = {"fmiVersion": "2.0", "modelName": self.modelName,
                  "guid": guid_from_digest(self.modelName, self._source_digest())}
        for attr in ("description", "author", "version", "license", "copyright"):
            value = getattr(cls, attr, None) or getattr(self, attr, None)
            if value is not None:
                attrib[attr] = str(value)
        attrib.update(generationTool=f"PythonFMU {PYTHONFMU_VERSION} + auvtf_fmi",
                      variableNamingConvention="flat", numberOfEventIndicators="0")
        date = generation_date()
        if date is not None:
            attrib["generationDateAndTime"] = date
        root = Element("fmiModelDescription", attrib)

        options = {o.name: o.value for o in FMI2_MODEL_OPTIONS}
        options.update(cls.MODEL_OPTIONS)
        options.update(model_options)
        cs = {"modelIdentifier": self.modelName, "canNotUseMemoryManagementFunctions": "true"}
        cs.update({k: str(v).lower() for k, v in options.items()})
        SubElement(root, "CoSimulation", cs)

        used = sorted({v.unit for v in self._VARS if v.unit is not None})
        if used:
            units = SubElement(root, "UnitDefinitions")
            for name in used:
                u = SubElement(units, "Unit", {"name": name})
                SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
                for dname, factor in DISPLAY_UNITS.get(name, ()):
                    SubElement(u, "DisplayUnit", {"name": dname, "factor": repr(factor)})

        if self.log_categories:
            cats = SubElement(root, "LogCategories")
            for name, desc in self.log_categories.items():
                SubElement(cats, "Category", {"name": name, "description": desc})

        de = getattr(cls, "default_experiment", None) or getattr(self, "default_experiment", None)
        if de is not None:
            d = {k: repr(float(x)) for k, x in (("startTime", de.start_time), ("stopTime", de.stop_time),
                                                ("tolerance", de.tolerance), ("stepSize", de.step_size))
                 if x is not None}
            SubElement(root, "DefaultExperiment", d)

        mv = SubElement(root, "ModelVariables")
        for vr, var in enumerate(self._VARS):
            mv.append(var.to_xml(vr))

        ms = SubElement(root, "ModelStructure")
        outs = [i for i, v in enumerate(self._VARS) if v.causality == "output"]
        if outs:  # outputs change only in doStep: no direct feedthrough (no algebraic loops)
            node = SubElement(ms, "Outputs")
            for i in outs:
                SubElement(node, "Unknown", {"index": str(i + 1), "dependencies": ""})
        calc = [i for i in outs if self._VARS[i].initial == "calculated"]
        if calc:
            node = SubElement(ms, "InitialUnknowns")
            for i in calc:
                SubElement(node, "Unknown", {"index": str(i + 1)})
        return root

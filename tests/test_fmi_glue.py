"""Tests of the FMI glue (auvtf_fmi.FmuBase) and build_fmu.py, through fmpy on a dummy FMU."""
from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard
from fmpy.validation import validate_fmu

import numpy as np

from auvtf_fmi import FmuBase, Input, Output, Parameter, Var
from fmi_host import Instance
from auvtf_fmi.base import _plain, fmt_value

import build_fmu
from build_fmu import BuildError, FmuSpec, STAMP_NAME, build_all, build_fmu as build_one, main

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
DEMO = FIXTURES / "GlueDemoFmu.py"
GLUE = ROOT / "fmu_src" / "auvtf_fmi"


def build(script: Path, out: Path, packages=(GLUE,), **kw) -> tuple[Path, bool]:
    """The project's builder with the dummy's packages and no console output."""
    return build_one(script, out, packages=packages, log=None, **kw)


@pytest.fixture(scope="session")
def demo_fmu(tmp_path_factory) -> Path:
    """The dummy FMU, built once per session."""
    return build(DEMO, tmp_path_factory.mktemp("fmu"))[0]


@pytest.fixture(scope="session")
def demo_unzipped(demo_fmu, tmp_path_factory):
    """(unzip dir, model description) of the dummy FMU."""
    d = tmp_path_factory.mktemp("unzip")
    extract(str(demo_fmu), unzipdir=str(d))
    return str(d), read_model_description(str(demo_fmu))


@pytest.fixture
def inst(demo_unzipped):
    """A fresh, not yet initialized instance of the dummy FMU."""
    i = Instance(*demo_unzipped)
    yield i
    i.close()


# ---------------------------------------------------------------------------------- description
def test_validate_fmu_reports_nothing(demo_fmu):
    assert validate_fmu(str(demo_fmu)) == []


def test_units_descriptions_and_structure(demo_fmu):
    md = read_model_description(str(demo_fmu), validate=True)
    units = {u.name: u for u in md.unitDefinitions}
    expected = {"1": {}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1},
                "N.m": {"kg": 1, "m": 2, "s": -2}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
                "s": {"s": 1}, "kg.m2": {"kg": 1, "m": 2}}
    assert set(units) == set(expected)
    for name, exps in expected.items():
        b = units[name].baseUnit
        got = {k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
               if getattr(b, k)}
        assert got == exps, name
    assert [d.name for d in units["rad"].displayUnits] == ["deg"]
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
        if v.causality == "output":
            assert v.initial in ("exact", "calculated")
        if v.causality == "parameter":
            assert v.variability in ("fixed", "tunable")
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["u1"].unit == "rad/s" and by_name["y0"].unit == "N.m"
    assert by_name["inertia"].unit == "kg.m2" and by_name["t_int"].max == "1.0"
    assert by_name["gain"].variability == "tunable"
    assert by_name["acc"].initial == "calculated" and by_name["acc"].start is None
    assert [u.variable.name for u in md.initialUnknowns] == ["acc"]
    assert all(u.dependencies == [] for u in md.outputs)        # no direct feedthrough
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.variableNamingConvention == "flat"
    # build_fmu.generation_date: reproducible (SOURCE_DATE_EPOCH or the sources' last commit), UTC.
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", md.generationDateAndTime)
    de = md.defaultExperiment
    assert (de.startTime, de.stopTime, de.stepSize) == ("0.0", "10.0", "0.1")
    # value references: Real inputs, Real outputs, Real parameters, then the rest
    assert [v.valueReference for v in md.modelVariables] == list(range(len(md.modelVariables)))


def test_fmu_contains_no_caches(demo_fmu):
    with zipfile.ZipFile(demo_fmu) as zf:
        names = zf.namelist()
        assert names == sorted(names)
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    assert "resources/auvtf_fmi/base.py" in names and STAMP_NAME in names


# ---------------------------------------------------------------------------------- get / set
def test_get_set_round_trip_and_step(inst):
    inst.init(mode="sum", n_hist=2, gain=2.0)
    u = [0.1 * k - 0.3 for k in range(14)] + [0.0, 0.0]
    u[3] = 1e-300
    vin = inst.vrs("u", 14) + [inst.var["fail"].valueReference, inst.var["blowup"].valueReference]
    inst.fmu.setReal(vin, u)
    assert inst.fmu.getReal(vin) == u
    assert inst.fmu.getReal(vin[::-1]) == u[::-1]            # non-contiguous pattern
    inst.fmu.doStep(0.0, 0.1)
    y = inst.fmu.getReal(inst.vrs("y", 11))
    assert y == [2.0 * x for x in u[:11]]
    assert inst.get("acc")[0] == pytest.approx(0.1 * sum(u[:14]))
    assert inst.get("steps", "mode", "flip", "n_hist") == [1, "sum", False, 2]
    assert inst.messages == []


def test_bad_value_reference_is_logged_not_fatal(inst):
    inst.init()
    assert math.isnan(inst.fmu.getReal([9999])[0])
    inst.fmu.getInteger([0])                                 # vr 0 is a Real
    assert "not Integer variables" in inst.log_text()
    inst.fmu.doStep(0.0, 0.1)                                # instance alive


def test_setting_outputs_or_fixed_parameters_fails_next_step_once(inst):
    inst.init()
    inst.set(y0=5.0)
    assert "output y0 cannot be set" in inst.log_text()
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 0.1)
    inst.fmu.doStep(0.0, 0.1)
    assert inst.get("y0") == [0.0]
    inst.set(eps=0.1)
    assert "fixed parameter eps cannot be set after initialization" in inst.log_text()
    assert inst.get("eps") == [0.05]


def test_tunable_parameter_is_rechecked(inst):
    inst.init()
    inst.set(u0=1.0)
    inst.fmu.doStep(0.0, 0.1)
    inst.set(gain=3.0)
    inst.fmu.doStep(0.1, 0.1)
    assert inst.get("y0") == [3.0]
    inst.set(gain=-1.0)
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.2, 0.1)
    assert "invalid parameter gain = -1: must be > 0" in inst.log_text()
    assert inst.get("y0") == [3.0]
    inst.set(gain=4.0)
    inst.fmu.doStep(0.2, 0.1)
    assert inst.get("y0") == [4.0]


# ---------------------------------------------------------------------------------- failures
def test_nan_input_discards_step_and_reset_recovers(inst):
    inst.init()
    inst.set(u0=1.0)
    inst.fmu.doStep(0.0, 0.1)
    inst.set(u1=float("nan"))
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(0.1, 0.1)
    assert exc.value.status == fmi2Discard
    assert any(s == 3 and "input u1 = nan is not finite" in m for s, m in inst.messages)
    assert inst.get("y0", "acc") == [2.0, pytest.approx(0.1)]   # outputs untouched
    inst.fmu.reset()
    inst.messages.clear()
    inst.init()
    assert inst.get("u1", "y0", "steps") == [0.0, 0.0, 0]       # fresh instance after fmi2Reset
    inst.set(u0=1.0)
    inst.fmu.doStep(0.0, 0.1)
    assert inst.get("y0") == [2.0] and inst.messages == []


def test_invalid_parameter_logged_at_init_and_every_step(inst):
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(eps=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    msg = "invalid parameter eps = 0: must be in (0, 2*pi)"
    assert inst.messages == [(3, msg)]
    for t in (0.0, 0.1):
        with pytest.raises(FMICallException):
            inst.fmu.doStep(t, 0.1)
    assert inst.messages == [(3, msg)] * 3


@pytest.mark.parametrize("params, message", [
    ({"mode": "50%s %d"}, "invalid parameter mode = '50%s %d': must be one of 'sum', 'product'"),
    ({"mode": "product", "flip": True}, "invalid parameter flip = true: not allowed with mode 'product'"),
    ({"n_hist": 0}, "invalid parameter n_hist = 0: must be >= 1"),
    ({"t_int": 2.0}, "invalid parameter t_int = 2: must be in (0, 1]"),
    ({"acc0": float("inf")}, "invalid parameter acc0 = inf: must be finite"),
])
def test_parameter_checks(inst, params, message):
    inst.init(**params)
    assert inst.messages == [(3, message)]                      # '%' survives the printf proxy
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 0.1)


def test_hook_exception_does_not_kill_the_instance(inst):
    inst.init()
    inst.set(u0=1.0)
    inst.fmu.doStep(0.0, 0.1)
    inst.set(fail=1.0)
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(0.1, 0.1)
    assert exc.value.status == fmi2Discard
    line = inst.messages[-1][1]
    assert "RuntimeError: demo hook failure" in line and "\n" not in line
    assert inst.get("y0") == [2.0]
    inst.set(fail=0.0, u0=2.0)
    inst.fmu.doStep(0.1, 0.1)
    assert inst.get("y0") == [4.0]


def test_non_finite_output_keeps_previous_outputs(inst):
    inst.init()
    inst.set(u0=1.0)
    inst.fmu.doStep(0.0, 0.1)
    inst.set(blowup=1.0, u0=5.0)
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.1, 0.1)
    assert "output y0 = inf is not finite" in inst.log_text()
    assert inst.get("y0") == [2.0]


def test_step_before_initialization_is_rejected(inst):
    with pytest.raises(FMICallException):
        inst.fmu.doStep(0.0, 0.1)
    assert "before exitInitializationMode" in inst.log_text()


def test_errors_without_logging_still_discard(demo_unzipped):
    i = Instance(*demo_unzipped, logging=False)
    try:
        i.init(eps=0.0)
        with pytest.raises(FMICallException):
            i.fmu.doStep(0.0, 0.1)
        assert i.messages == []             # pythonfmu drops every message when loggingOn=False
    finally:
        i.close()


# ---------------------------------------------------------------------------------- instances, state
def test_two_instances_do_not_share_state(demo_unzipped):
    a = Instance(*demo_unzipped, name="a")
    b = Instance(*demo_unzipped, name="b")
    try:
        a.init(gain=1.0, acc0=10.0)
        b.init(gain=5.0)
        a.set(u0=1.0)
        b.set(u0=-1.0)
        for k in range(3):
            a.fmu.doStep(0.1 * k, 0.1)
        b.fmu.doStep(0.0, 0.1)
        assert a.get("y0", "steps") == [1.0, 3] and b.get("y0", "steps") == [-5.0, 1]
        assert a.get("acc")[0] == pytest.approx(10.3) and b.get("acc")[0] == pytest.approx(-0.1)
    finally:
        a.close()
        b.close()


def _run(i: Instance, t0: float, n: int) -> list[list[float]]:
    """n steps with time-varying inputs; outputs after each."""
    out = []
    for k in range(n):
        t = t0 + 0.1 * k
        i.set(u0=math.sin(t), u5=math.cos(3 * t))
        i.fmu.doStep(t, 0.1)
        out.append(i.fmu.getReal(i.vrs("y", 11) + [i.var["acc"].valueReference]) + i.get("steps"))
    return out


def test_fmu_state_get_set_serialize_round_trip(demo_unzipped):
    a = Instance(*demo_unzipped, name="a")
    b = Instance(*demo_unzipped, name="b")
    try:
        a.init(n_hist=2)
        _run(a, 0.0, 3)
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        reference = _run(a, 0.3, 4)
        a.fmu.setFMUstate(state)
        assert _run(a, 0.3, 4) == reference
        a.fmu.setFMUstate(state)                                 # a state can be reused
        assert _run(a, 0.3, 4) == reference
        a.fmu.freeFMUstate(state)
        b.init(n_hist=5, gain=9.0)                               # other parameters: overwritten
        restored = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(restored)
        assert _run(b, 0.3, 4) == reference
        b.fmu.freeFMUstate(restored)
        assert a.messages == [] and b.messages == []
        bad = b.fmu.deSerializeFMUstate(b"not json")
        b.fmu.setFMUstate(bad)
        assert "setFMUstate failed" in b.log_text()
        with pytest.raises(FMICallException):
            b.fmu.doStep(1.0, 0.1)
    finally:
        a.close()
        b.close()


def test_instantiate_does_not_grow_sys_path(demo_unzipped):
    res = str(Path(demo_unzipped[0], "resources"))
    insts = [Instance(*demo_unzipped, name=f"i{k}") for k in range(3)]
    try:
        assert sys.path.count(res) == 1
    finally:
        for i in insts:
            i.close()


# ---------------------------------------------------------------------------------- in-process
class _Direct(FmuBase):
    """A model used without any FMU wrapper, to test the base logic directly."""

    VARIABLES = (Input("a", "rad", "input a"), Output("b", "rad", "output b"),
                 Parameter("k", "1", "gain", 1.0, ge=0.0))

    def on_create(self):
        self.thing = object()

    def on_step(self, t, h):
        return np.array([self.value("k") * self.inputs()[0]])   # numpy result is converted

    def get_private_state(self):
        return {"thing": self.thing}


def test_direct_use_and_unserializable_private_state():
    m = _Direct(instance_name="x")
    m.enter_initialization_mode()
    m.exit_initialization_mode()
    m.set_real([m.VR["a"]], [2.0])
    assert m.do_step(0.0, 0.1) and m.get_real([m.VR["b"]]) == [2.0]
    assert type(m.values[m.VR["b"]]) is float
    state = m._get_fmu_state()
    assert "invalid" in state and "object" in m.log_queue[-1].msg
    m._set_fmu_state(state)
    assert not m.do_step(0.1, 0.1)
    assert _Direct._fmu_state_from_bytes(_Direct._fmu_state_to_bytes(state)) == state


def test_plain_conversion_and_formatting():
    assert _plain({"a": np.arange(3.0), "b": (np.float64(1.5), np.int64(2), np.bool_(True))}) == \
        {"a": [0.0, 1.0, 2.0], "b": [1.5, 2, True]}
    with pytest.raises(TypeError):
        _plain({1: 2.0})
    assert [fmt_value(x) for x in (0.0, 2.5, float("nan"), -float("inf"), True, "s", 3)] == \
        ["0", "2.5", "nan", "-inf", "true", "'s'", "3"]


@pytest.mark.parametrize("make, text", [
    (lambda: Input("x", "furlong", "bad unit"), "unit"),
    (lambda: Input("x", "rad", ""), "description"),
    (lambda: Input("x y", "rad", "d"), "identifier"),
    (lambda: Input("x", "rad", "d", "text", type="Real"), "number"),
    (lambda: Output("x", "rad", "d", initial="approx"), "initial"),
    (lambda: Parameter("x", "rad", "d", 0.0, gt=0.0), "start 0 is invalid"),
    (lambda: Parameter("x", "rad", "d", 1, type="Integer"), "only Real"),
    (lambda: Var("x", "input", "rad", "d", 0.0, gt=1.0), "only for parameters"),
])
def test_bad_declarations_fail_at_class_creation(make, text):
    with pytest.raises(ValueError, match=text):
        make()


def test_duplicate_names_rejected():
    with pytest.raises(ValueError, match="duplicate"):
        type("Dup", (FmuBase,), {"VARIABLES": (Input("a", "1", "a"), Output("a", "1", "a"))})


# ---------------------------------------------------------------------------------- build
def test_guid_reproducible_and_source_sensitive(demo_fmu, tmp_path):
    guid = read_model_description(str(demo_fmu)).guid
    again, built = build(DEMO, tmp_path / "again", force=True)
    assert built and read_model_description(str(again)).guid == guid
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(demo_fmu.read_bytes()).digest()
    changed = tmp_path / "changed" / DEMO.name
    changed.parent.mkdir()
    changed.write_text(DEMO.read_text() + "\n# a comment changes the sources\n")
    other, _ = build(changed, tmp_path / "other")
    assert read_model_description(str(other)).guid != guid


def test_guid_reproducible_with_the_plain_pythonfmu_cli(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != build_fmu.SOURCE_DIGEST_ENV}
    env["PYTHONPATH"] = str(GLUE.parent)
    guids = []
    for k in range(2):
        out = tmp_path / str(k)
        out.mkdir()
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(DEMO), "-d", str(out),
                        str(GLUE)], check=True, env=env, capture_output=True)
        guids.append(read_model_description(str(out / "GlueDemoFmu.fmu")).guid)
    assert guids[0] == guids[1]


def test_rebuild_only_when_sources_change(tmp_path):
    pkg = tmp_path / "pkgs" / "auvtf_fmi"
    shutil.copytree(GLUE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "out"
    fmu, built = build(DEMO, out, packages=[pkg])
    assert built
    mtime = fmu.stat().st_mtime_ns
    guid = read_model_description(str(fmu)).guid
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "junk.cpython-311.pyc").write_bytes(b"stale")
    (pkg / ".notes.swp").write_text("editor file")
    assert build(DEMO, out, packages=[pkg]) == (fmu, False)
    assert fmu.stat().st_mtime_ns == mtime
    (pkg / "extra.py").write_text("X = 1\n")
    assert build(DEMO, out, packages=[pkg]) == (fmu, True)
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
    assert "resources/auvtf_fmi/extra.py" in names and not [n for n in names if "junk" in n or "swp" in n]
    assert read_model_description(str(fmu)).guid != guid
    (pkg / "extra.py").unlink()                                # deleted sources leave the FMU too
    build(DEMO, out, packages=[pkg])
    with zipfile.ZipFile(fmu) as zf:
        assert "resources/auvtf_fmi/extra.py" not in zf.namelist()
    assert read_model_description(str(fmu)).guid == guid
    assert not list(out.glob(".*.tmp"))


def test_missing_script_and_package(tmp_path, monkeypatch, capsys):
    with pytest.raises(BuildError) as exc:
        build_all(tmp_path, specs=[FmuSpec(tmp_path / "Missing.py")], log=None)
    assert exc.value.status == 2 and "Missing.py" in str(exc.value)
    with pytest.raises(BuildError) as exc:
        build(DEMO, tmp_path, packages=[tmp_path / "nopkg"])
    assert exc.value.status == 2
    monkeypatch.setattr(build_fmu, "FMUS", (FmuSpec(tmp_path / "Missing.py"),))
    assert main(["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: missing FMU script(s):")


def test_command_line_builds_then_skips(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(build_fmu, "FMUS", (FmuSpec(DEMO, packages=(GLUE,)),))
    out = tmp_path / "cli"
    assert main(["--out", str(out)]) == 0
    assert main(["--out", str(out)]) == 0
    assert main(["--out", str(out), "--force"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == ["built", "up", "built"]
    assert all("GlueDemoFmu.fmu" in ln for ln in lines)


def test_broken_script_is_one_error_line(tmp_path):
    bad = tmp_path / "BrokenFmu.py"
    bad.write_text("from auvtf_fmi import FmuBase, Output\n\nclass BrokenFmu(FmuBase):\n"
                   "    VARIABLES = (Output('y', 'furlong', 'bad unit'),)\n")
    with pytest.raises(BuildError) as exc:
        build(bad, tmp_path / "out")
    assert "furlong" in str(exc.value) and "\n" not in str(exc.value)
    assert not (tmp_path / "out" / "BrokenFmu.fmu").exists()

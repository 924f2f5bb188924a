"""The compiled core (mypyc, ``auvtf.compiled``, ``build_fmu.compiled_core``) and the pure-Python
core give the same results bit for bit, in process and through the FMUs, on both paper scenarios;
which variant runs, and why, is decided and reported as documented.

Each variant runs in a fresh process (``AUVTF_CORE=pure`` or not), which asserts which one it
imported (``auvtf.so3.__file__``: the extension module or the .py file), so both are really run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import build_fmu
from auvtf import compiled

ROOT = Path(__file__).resolve().parents[1]

_CHILD = textwrap.dedent("""
    import hashlib, json, struct, sys
    import auvtf, auvtf.so3, auvtf.controller
    from auvtf import closed_loop
    from auvtf.scenario import paper_scenario
    from auvtf.registry import controller_spec
    from runner.cosim import master

    want_compiled = sys.argv[1] == "compiled"
    assert auvtf.CORE.compiled == want_compiled, auvtf.CORE
    ext = auvtf.so3.__file__.endswith(auvtf.compiled.EXT_SUFFIX)
    assert ext == want_compiled and auvtf.controller.__file__.endswith(".py") != want_compiled, auvtf.so3.__file__

    def digest(columns):
        h = hashlib.sha256()
        for name in sorted(columns):
            values = [float(v) for v in columns[name]]
            h.update(name.encode() + struct.pack(f"{len(values)}d", *values))
        return h.hexdigest()

    out = {}
    for number in (1, 2):
        scenario = paper_scenario(number)
        for controller in ("proposed", "comparison1", "comparison2"):
            out[f"in-process/{number}/{controller}"] = digest(closed_loop.simulate(scenario, controller))
        run = master.simulate(scenario, "proposed", fmu_dir=sys.argv[2])
        out[f"fmu/{number}/proposed"] = digest(run.columns)
        out[f"fmu/{number}/log"] = [r.message for r in run.log if "pure-Python core" in r.message]
    # the 6-DOF plant (auvtf.plant6dof) and the gravity-tilt roll loop (auvtf.roll), 100 s of them
    from dataclasses import replace
    from runner.cosim import scenarios
    spec6 = scenarios.load("scenario1_6dof")
    run6 = master.simulate(replace(spec6.scenario, stop_time=100.0), "proposed", spec6.controller_overrides("proposed"),
                           spec6.plant_overrides(), fmu_dir=sys.argv[2])
    out["fmu/6dof/proposed"] = digest(run6.columns)
    # checkpoint/rollback (the FMU's all-or-nothing step) on either variant: a rolled-back step replays
    spec = controller_spec("proposed")
    c = spec.model(spec.params())
    args = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.05, -0.02), 0.3, 0.1)
    c.step(0.0, *args, (0.0, 0.0))
    cp = c.checkpoint()
    first = c.step(0.1, *args, (15.0, -15.0)) + c.output_values()
    c.rollback(cp)
    out["rollback"] = first == c.step(0.1, *args, (15.0, -15.0)) + c.output_values()
    # the core's dataclasses pickle and come back equal (process pools, campaign workers)
    import pickle
    from auvtf.plant import PlantParams, PlantState, PlantOutputs
    from auvtf.plant6dof import SixDofParams
    from auvtf.it2fls import GRAVITY_PARTITION
    from auvtf.comparison import Comparison1Params, Comparison2Params
    objs = [paper_scenario(1), paper_scenario(2), PlantParams(), PlantState(), SixDofParams(), GRAVITY_PARTITION,
            spec.params(), Comparison1Params(), Comparison2Params(eps=0.2),
            PlantOutputs.of(tuple(float(i) for i in range(23)))]
    out["pickle"] = all(pickle.loads(pickle.dumps(o)) == o for o in objs)
    print(json.dumps(out))
""")


@pytest.fixture(scope="module")
def core() -> build_fmu.Core:
    c = build_fmu.compiled_core(log=None)
    if c.directory is None:
        pytest.skip(f"no compiled core on this machine: {c.reason}")
    return c


def _run(variant: str, fmu_dir: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != compiled.MODE_ENV}
    if variant == "pure":
        env[compiled.MODE_ENV] = "pure"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT), env.get("PYTHONPATH", "")])
    proc = subprocess.run([sys.executable, "-c", _CHILD, variant, str(fmu_dir)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_compiled_and_pure_cores_agree_bit_for_bit_on_both_scenarios(core):
    fmu_dir = ROOT / "build" / "fmu"
    build_fmu.build_all(fmu_dir, log=None)          # the session built them; a no-op unless stale
    with zipfile.ZipFile(fmu_dir / "AuvPlant.fmu") as zf:
        assert "resources/auvtf/_compiled/core_stamp.json" in zf.namelist()
    fast, slow = _run("compiled", fmu_dir), _run("pure", fmu_dir)
    for key in fast:
        if not key.endswith("/log"):
            assert fast[key] == slow[key], key
    assert fast["rollback"] is True and fast["pickle"] is True
    assert fast["fmu/1/proposed"] == fast["in-process/1/proposed"]
    # the FMUs carry the compiled core; a pure host makes them run its modules, and says so once each
    assert fast["fmu/1/log"] == []
    assert len(slow["fmu/1/log"]) == 2 and "AUVTF_CORE=pure" in slow["fmu/1/log"][0]


def _fake_package(tmp_path: Path, **stamp: str) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / compiled.DIR_NAME).mkdir(parents=True)
    (pkg / "m.py").write_text("X = 1\n")
    full = {"ext_suffix": compiled.EXT_SUFFIX, "sources": compiled.sources_digest(pkg), **stamp}
    (pkg / compiled.DIR_NAME / compiled.STAMP_NAME).write_text(json.dumps(full))
    return pkg


def test_compiled_modules_for_another_interpreter_are_not_used(tmp_path):
    pkg = _fake_package(tmp_path, ext_suffix=".cpython-399-sparc-linux-gnu.so")
    path = [str(pkg)]
    v = compiled.activate(path, environ={})
    assert not v.compiled and path == [str(pkg)]
    assert v.reason == f"compiled for cpython-399-sparc-linux-gnu, this interpreter is {compiled.abi_tag()}"


def test_compiled_modules_of_other_sources_or_unloadable_ones_are_not_used(tmp_path):
    pkg = _fake_package(tmp_path, sources="0" * 64)
    path = [str(pkg)]
    v = compiled.activate(path, environ={})
    assert not v.compiled and path == [str(pkg)] and "compiled from other sources" in v.reason
    pkg2 = _fake_package(tmp_path / "b")           # the right stamp, but no shared library to load
    path = [str(pkg2)]
    v = compiled.activate(path, environ={})
    assert not v.compiled and path == [str(pkg2)] and v.reason.startswith("cannot load")
    assert compiled.activate(path, environ={compiled.MODE_ENV: "pure"}).reason == "AUVTF_CORE=pure"


def test_without_a_c_compiler_the_build_is_pure_python_and_says_so_once(tmp_path, monkeypatch):
    monkeypatch.setattr(build_fmu, "_c_compiler", lambda: None)
    monkeypatch.delenv(compiled.MODE_ENV, raising=False)
    core = build_fmu.compiled_core(log=None)
    assert core.directory is None and "no C compiler" in core.reason
    lines: list = []
    specs = [s for s in build_fmu.FMUS if s.name in ("AuvPlant", "TorqueSaturation")]
    build_fmu.build_all(tmp_path, specs=specs, log=lines.append)
    assert [ln for ln in lines if "pure-Python core" in ln] == [f"pure-Python core: {core.reason}"]
    with zipfile.ZipFile(tmp_path / "AuvPlant.fmu") as zf:
        assert not [n for n in zf.namelist() if "_compiled" in n]
        assert json.loads(zf.read(build_fmu.STAMP_NAME))["core"] == {"variant": "pure", "reason": core.reason}


def test_the_compiled_core_is_carried_stamped_and_reproducible(core, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    spec = build_fmu.FMUS[0]
    build_fmu.build_fmu(spec.script, a, spec.packages, log=None, core=core)
    build_fmu.build_fmu(spec.script, b, spec.packages, log=None, core=core)
    fmu = a / f"{spec.name}.fmu"
    assert fmu.read_bytes() == (b / fmu.name).read_bytes()
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
        stamp = json.loads(zf.read(build_fmu.STAMP_NAME))
    carried = sorted(n.rsplit("/", 1)[1] for n in names if n.startswith("resources/auvtf/_compiled/"))
    assert carried == sorted([f"{m}{compiled.EXT_SUFFIX}" for m in compiled.COMPILED_MODULES]
                             + [f"core__mypyc{compiled.EXT_SUFFIX}", compiled.STAMP_NAME])
    assert stamp["core"]["variant"] == "compiled" and stamp["core"]["abi"] == compiled.abi_tag()
    assert "-ffp-contract=off" in stamp["core"]["cflags"] and "-fno-fast-math" in stamp["core"]["cflags"]
    assert {f"auvtf/_compiled/{n}" for n in carried} <= set(stamp["files"])     # in the digest


@pytest.mark.parametrize("controller", ["proposed", "comparison1", "comparison2"])
def test_the_compiled_checkpoint_copies_every_state_field(controller):
    """``_copy_state`` (the checkpoint of a compiled controller, which has no ``__dict__``) copies
    the kinematics and every state field: each set to an object of its own here (pure Python)."""
    from auvtf.registry import controller_spec
    spec = controller_spec(controller)
    c = spec.model(spec.params())
    names = ("kinematics",) + c.state_fields
    for name in names:
        setattr(c, name, object())
    twin = c._new_twin()
    assert type(twin) is type(c) and twin.params == c.params
    twin._copy_state(c)
    assert [n for n in names if getattr(twin, n) is not getattr(c, n)] == []

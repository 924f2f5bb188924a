"""FMU state of every FMU: save at t1, run to t2, restore, run to t2 again -> every output identical
bit for bit; the same through serialize -> fresh instance -> deserialize; and for the closed loop
(plant + controller). States of another FMU, another build or another format version are refused
with a log line and a Discard at the next doStep, and the instance carries on as if nothing
happened."""
from __future__ import annotations

import json
import math
import struct

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard

from auvtf import so3
from auvtf.controller import INPUTS as CONTROLLER_INPUTS
from auvtf.registry import CONTROLLERS
from auvtf.scenario import paper_scenario
from build_fmu import DEFAULT_OUT
from fmi_host import PLANT_OUT, open_fmu

FMU_NAMES = ("AuvPlant", "TransverseFuzzyController", "QuatTransverseController", "ObserverAuxController",
             "TorqueSaturation", "ScenarioSignals")
CONTROLLER_FMUS = tuple(spec.fmu_name for spec in CONTROLLERS.values())
#: Parameters that make the runs exercise the states (saturation, setpoint switches).
PARAMS = {"ScenarioSignals": {"setpoints": "0.7 1.2 0.1; 1.5 -0.4 0.3; 9 0.2 -0.2"},
          "TorqueSaturation": {"torque_limit": 4.0}}
K1, K2 = 15, 40                     # save after K1 steps, compare steps K1 .. K2
H = 0.1


def bits(xs) -> bytes:
    """The exact bit pattern of a sequence of floats (distinguishes -0.0 and NaN payloads)."""
    return b"".join(struct.pack("<d", float(x)) for x in xs)


def rotation(t: float):
    """A smooth attitude trajectory (Z-Y-X angles varying with t) as 9 row-major entries."""
    r = so3.from_euler_zyx(0.1 * math.sin(0.7 * t), 0.8 * math.sin(0.3 * t), 0.5 * math.cos(0.2 * t))
    return [x for row in r for x in row]


def drive(inst, k: int, prev_cmd) -> None:
    """Set time-varying inputs of step k (controllers: saturated previous command as applied)."""
    t = k * H
    name = inst.md.coSimulation.modelIdentifier
    if name == "AuvPlant":
        inst.set(tau_y=10 * math.sin(0.3 * t), tau_z=-8 * math.cos(0.2 * t), tau_d_x=0.1, tau_d_y=-0.2 * t,
                 tau_d_z=0.05)
    elif name == "TorqueSaturation":
        inst.set(tau_y_cmd=9 * math.sin(t), tau_z_cmd=-7 * math.cos(1.3 * t))
    elif name in CONTROLLER_FMUS:
        names = [s.name for s in CONTROLLER_INPUTS]
        applied = [max(-3.0, min(3.0, c)) for c in prev_cmd]   # saturated: exercises lambda / chi
        values = rotation(t) + [0.02 * math.cos(t), 0.1 * math.sin(0.5 * t), -0.05 * math.cos(0.4 * t),
                                1.2 if t < 2 else -0.6, 0.3] + applied
        inst.set(**dict(zip(names, values)))


def outputs(inst) -> list:
    """Every Real output (Integer/String outputs have none here)."""
    vrs = [v.valueReference for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]
    return inst.fmu.getReal(vrs)


def run(inst, k0: int, k1: int) -> list[bytes]:
    """Steps k0 .. k1 - 1; the outputs after each, as bits."""
    out = []
    for k in range(k0, k1):
        prev = inst.get("tau_y_cmd", "tau_z_cmd") if "tau_y_cmd" in inst.var and \
            inst.var["tau_y_cmd"].causality == "output" else (0.0, 0.0)
        drive(inst, k, prev)
        inst.fmu.doStep(k * H, H)
        out.append(bits(outputs(inst)))
    return out


def fmu_path(name: str):
    return DEFAULT_OUT / f"{name}.fmu"


@pytest.fixture
def instance():
    opened = []

    def make(name: str, label: str = "x", init: bool = True, **params):
        inst = open_fmu(fmu_path(name), f"{label}{len(opened)}")
        opened.append(inst)
        if init:
            inst.init(**{**PARAMS.get(name, {}), **params})
        return inst
    yield make
    for inst in opened:
        inst.close()


@pytest.mark.parametrize("name", FMU_NAMES)
def test_restore_replays_bit_for_bit(instance, name):
    inst = instance(name)
    run(inst, 0, K1)
    state = inst.fmu.getFMUstate()
    reference = run(inst, K1, K2)
    inst.fmu.setFMUstate(state)
    assert run(inst, K1, K2) == reference
    inst.fmu.setFMUstate(state)                      # a state can be used again
    assert run(inst, K1, K2) == reference
    inst.fmu.freeFMUstate(state)
    assert not [m for s, m in inst.messages if s >= 3], inst.log_text()


@pytest.mark.parametrize("name", FMU_NAMES)
def test_serialized_state_restores_into_a_fresh_instance(instance, name):
    inst = instance(name)
    run(inst, 0, K1)
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    reference = run(inst, K1, K2)
    doc = json.loads(blob)
    assert (doc["format"], doc["version"], doc["model"]) == ("auvtf_fmi.fmu_state", 1, name)
    assert doc["guid"] == inst.md.guid
    fresh = instance(name, "fresh", init=False)      # not even initialized
    restored = fresh.fmu.deSerializeFMUstate(blob)
    fresh.fmu.setFMUstate(restored)
    fresh.fmu.freeFMUstate(restored)
    assert run(fresh, K1, K2) == reference
    other = instance(name, "other")                  # initialized with its defaults: overwritten
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    assert run(other, K1, K2) == reference
    assert not [m for s, m in fresh.messages + other.messages if s >= 3]


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_closed_loop_restore_and_fresh_instances_bit_for_bit(instance, controller):
    """Plant + controller (the contract's Gauss-Seidel loop): both states saved at t1."""
    sc = paper_scenario(2)
    spec = CONTROLLERS[controller]

    def loop(plant, ctrl, k0, k1, applied):
        rows = []
        for k in range(k0, k1):
            t = sc.time(k)
            y = plant.get(*PLANT_OUT)
            th, ps = sc.setpoint(t)
            ctrl.set(**dict(zip(PLANT_OUT, y)), theta_d=th, psi_d=ps, tau_y_applied=applied[0],
                     tau_z_applied=applied[1])
            ctrl.fmu.doStep(t, sc.step)
            cmd = ctrl.get("tau_y_cmd", "tau_z_cmd")
            applied = sc.saturate((cmd[0], cmd[1]))
            d = sc.disturbance(t)
            plant.set(tau_y=applied[0], tau_z=applied[1], tau_d_x=d[0], tau_d_y=d[1], tau_d_z=d[2])
            plant.fmu.doStep(t, sc.step)
            rows.append(bits(outputs(plant)) + bits(outputs(ctrl)))
        return rows, applied

    plant, ctrl = instance("AuvPlant", "p"), instance(spec.fmu_name, "c")
    _, applied = loop(plant, ctrl, 0, 60, (0.0, 0.0))
    ps, cs = plant.fmu.getFMUstate(), ctrl.fmu.getFMUstate()
    blobs = plant.fmu.serializeFMUstate(ps), ctrl.fmu.serializeFMUstate(cs)
    reference, _ = loop(plant, ctrl, 60, 160, applied)
    plant.fmu.setFMUstate(ps)
    ctrl.fmu.setFMUstate(cs)
    again, _ = loop(plant, ctrl, 60, 160, applied)
    assert again == reference
    plant2, ctrl2 = instance("AuvPlant", "p", init=False), instance(spec.fmu_name, "c", init=False)
    for inst, blob in ((plant2, blobs[0]), (ctrl2, blobs[1])):
        st = inst.fmu.deSerializeFMUstate(blob)
        inst.fmu.setFMUstate(st)
        inst.fmu.freeFMUstate(st)
    fresh, _ = loop(plant2, ctrl2, 60, 160, applied)
    assert fresh == reference


@pytest.mark.parametrize("name", FMU_NAMES[:4])
def test_without_the_state_the_replay_differs(instance, name):
    """The replay comparison can fail: the same inputs from another state give other outputs."""
    inst = instance(name)
    run(inst, 0, K1)
    reference = run(inst, K1, K2)
    other = instance(name, "other")                  # same inputs from K1 on, but its initial state
    assert run(other, K1, K2) != reference


def _tampered(blob: bytes, **changes) -> bytes:
    doc = json.loads(blob)
    doc.update(changes)
    return json.dumps(doc).encode()


@pytest.mark.parametrize("what, make, text", [
    ("another FMU", lambda own, plant: plant, "the state belongs to model 'AuvPlant', this FMU is "
                                              "'TransverseFuzzyController'"),
    ("another format version", lambda own, plant: _tampered(own, version=2),
     "state format version 2 is not supported (this FMU reads version 1)"),
    ("another build", lambda own, plant: _tampered(own, guid="00000000-0000-0000-0000-000000000000"),
     "the state was saved by another build of TransverseFuzzyController"),
    ("no format marker", lambda own, plant: _tampered(own, format="something else"), "format marker missing"),
    ("garbage", lambda own, plant: b"\x00\xff not a state", "deserialization failed"),
    ("a truncated state", lambda own, plant: own[: len(own) // 2], "deserialization failed"),
    ("a non-finite output", lambda own, plant: _nan_output(own), "output tau_y_cmd = nan in the state is not finite"),
    ("a malformed private state", lambda own, plant: _bad_private(own), "controller state"),
])
def test_foreign_or_bad_state_is_refused_and_the_instance_survives(instance, what, make, text):
    # fmpy's printf proxy delivers every message to the logger registered last: open ctrl last.
    plant = instance("AuvPlant", "p")
    twin = instance("TransverseFuzzyController", "b")
    ctrl = instance("TransverseFuzzyController", "a")
    run(plant, 0, 3)
    ps = plant.fmu.getFMUstate()
    plant_blob = plant.fmu.serializeFMUstate(ps)
    plant.fmu.freeFMUstate(ps)
    run(ctrl, 0, K1)
    run(twin, 0, K1)
    own = ctrl.fmu.serializeFMUstate(ctrl.fmu.getFMUstate())
    before = outputs(ctrl)
    bad = ctrl.fmu.deSerializeFMUstate(make(own, plant_blob))
    ctrl.fmu.setFMUstate(bad)
    ctrl.fmu.freeFMUstate(bad)
    lines = [m for s, m in ctrl.messages if s == 3]
    assert len(lines) == 1 and lines[0].startswith("setFMUstate failed: ") and text in lines[0], lines
    assert lines[0].endswith("the instance keeps its previous state")
    assert outputs(ctrl) == before                   # nothing changed
    drive(ctrl, K1, ctrl.get("tau_y_cmd", "tau_z_cmd"))
    with pytest.raises(FMICallException) as exc:     # the non-OK status, once
        ctrl.fmu.doStep(K1 * H, H)
    assert exc.value.status == fmi2Discard
    assert outputs(ctrl) == before
    assert run(ctrl, K1, K2) == run(twin, K1, K2)    # as if the bad state had never been offered


def _nan_output(blob: bytes) -> bytes:
    doc = json.loads(blob)
    doc["values"][16] = math.nan                     # vr 16 = tau_y_cmd (first Real output)
    return json.dumps(doc).encode()


def _bad_private(blob: bytes) -> bytes:
    doc = json.loads(blob)
    doc["private"]["model"]["alpha"] = [1.0, 2.0]
    return json.dumps(doc).encode()


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_core_snapshot_holds_everything_that_determines_the_future(controller):
    """A fresh controller restored from another's snapshot steps identically (no hidden state)."""
    spec = CONTROLLERS[controller]
    a, b = spec.model(spec.params()), spec.model(spec.params())
    cmd = (0.0, 0.0)

    def step(m, k, cmd):
        t = k * H
        r = rotation(t)
        return m.step(t, (tuple(r[0:3]), tuple(r[3:6]), tuple(r[6:9])), (0.01, 0.1 * math.sin(t), -0.05),
                      1.0 if t < 3 else -0.5, 0.2, (max(-3.0, min(3.0, cmd[0])), max(-3.0, min(3.0, cmd[1]))))
    for k in range(30):
        cmd = step(a, k, cmd)
    b.restore(json.loads(json.dumps(a.snapshot())))  # through JSON, as a serialized FMU state
    for k in range(30, 80):
        ca, cb = step(a, k, cmd), step(b, k, cmd)
        assert bits(a.output_values()) == bits(b.output_values()) and ca == cb
        cmd = ca


def _immutable(x):
    if isinstance(x, tuple):
        return all(_immutable(v) for v in x)
    return x is None or type(x) in (bool, int, float, str)


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_core_checkpoint_undoes_a_step_completely(controller):
    """checkpoint() is a shallow copy: sound only if every state value is immutable and a
    rolled-back step replays to the same bits (the FMU glue uses it for all-or-nothing steps)."""
    spec = CONTROLLERS[controller]
    m = spec.model(spec.params())
    saturated = (15.0, -15.0)

    def step(k, applied):
        t = k * H
        r = rotation(t)
        m.step(t, (tuple(r[0:3]), tuple(r[3:6]), tuple(r[6:9])), (0.01, 0.1 * math.sin(t), -0.05),
               1.0, 0.2, applied)
        return bits(m.output_values())
    config = {name: (v, dict(getattr(v, "__dict__", {}))) for name, v in vars(m).items()
              if name not in m.state_fields}
    for k in range(20):
        step(k, saturated if k % 3 else (0.0, 0.0))
    assert set(vars(m)) == set(config) | set(m.state_fields)
    for name, (v, attrs) in config.items():     # the rest is configuration that step never touches
        assert getattr(m, name) is v and dict(getattr(v, "__dict__", {})) == attrs, name
    for name in m.state_fields:
        assert _immutable(getattr(m, name)), f"{name} = {getattr(m, name)!r} is mutable"
    cp = m.checkpoint()
    first = step(20, saturated)
    m.rollback(cp)
    assert step(20, saturated) == first
    m.rollback(cp)
    assert step(20, saturated) == first and step(21, saturated) != first


def test_plant_state_with_a_roll_rate_is_refused_while_roll_is_locked(instance):
    """The locked-roll integrator takes p = 0 as given, so a state with p != 0 must not get in."""
    plant = instance("AuvPlant", "p")
    run(plant, 0, 3)
    doc = json.loads(plant.fmu.serializeFMUstate(plant.fmu.getFMUstate()))
    assert doc["private"]["y"][4] == 0.0
    doc["private"]["y"][4] = 0.3
    before = outputs(plant)
    bad = plant.fmu.deSerializeFMUstate(json.dumps(doc).encode())
    plant.fmu.setFMUstate(bad)
    plant.fmu.freeFMUstate(bad)
    lines = [m for s, m in plant.messages if s == 3]
    assert len(lines) == 1 and "roll rate p = 0.3 but roll is locked" in lines[0], lines
    assert outputs(plant) == before

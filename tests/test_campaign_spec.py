"""Campaign files, draws and run plans (issue 13), without a cluster: the strict checks (one line
``error: ...``, exit 2), reproducible draws with each run's seed, the distributions, the parameters
applied to the scenario exactly as documented, and the TOML a run is replayed from."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from auvtf import so3
from auvtf.plant import PlantParams
from runner.campaign import draws as D
from runner.campaign import plan as PL
from runner.campaign import spec as S
from runner.campaign.toml_text import toml_text
from runner.common.errors import UsageError
from runner.cosim import params as P
from runner.cosim import scenarios

ROOT = Path(__file__).resolve().parents[1]
FMUS = {c: {"AuvPlant": "p" * 64, c: "c" * 64} for c in ("proposed", "comparison1", "comparison2")}

BASE = """
name = "t"
scenario = "scenario1"
controllers = ["proposed", "comparison1"]
runs = 4
seed = 11
stop_time = 100.0
[draw.disturbance]
scale = { distribution = "uniform", low = 0.5, high = 2.0 }
phase_deg = { distribution = "uniform", low = 0.0, high = 360.0 }
[draw.initial]
attitude = { distribution = "cone", max_deg = 30.0 }
[draw.plant]
"*" = { distribution = "uniform", low = 0.8, high = 1.2 }
[pass]
ss_error_max = "acceptance"
"""


def _cli(args, cwd: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": f"{ROOT / 'fmu_src'}:{ROOT}", "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", "runner", "campaign", *args], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=120)


@pytest.mark.parametrize("edit, expected", [
    (("runs = 4", "rnus = 4"), r"unknown key 'rnus' \(did you mean 'runs'\?\)"),
    (('"uniform", low = 0.5', '"uniformm", low = 0.5'), r"unknown distribution 'uniformm' \(did you mean 'uniform'\?\)"),
    (("runs = 4", "runs = -3"), r"key 'runs': must be an integer >= 1, got -3"),
])
def test_a_bad_campaign_file_is_one_line_and_exit_2(tmp_path, edit, expected):
    import re
    (tmp_path / "bad.toml").write_text(BASE.replace(*edit))
    r = _cli(["bad.toml", "--no-build", "--out", str(tmp_path / "out")], tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: bad.toml: "), r.stderr
    assert re.search(expected, r.stderr), r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, expected", [
    (("scale = {", "scael = {"), "unknown parameter 'disturbance.scael' (did you mean 'scale'?)"),
    (("[draw.plant]", "[draw.plnt]"), "unknown parameter group 'plnt' (did you mean 'plant'?)"),
    (('"*" =', 'Jyy ='), "unknown parameter 'plant.Jyy': not a numeric plant parameter (did you mean 'Jy'?)"),
    (("max_deg = 30.0", "max_deg = 200.0"), "cone needs 0 < max_deg <= 180, got 200.0"),
    (("low = 0.5, high = 2.0", "low = 2.0, high = 0.5"), "uniform needs low < high"),
    (("low = 0.5, high = 2.0", "low = 0.5, hgh = 2.0"), "unknown key 'hgh' for a uniform distribution"),
    (('attitude = { distribution = "cone", max_deg = 30.0 }', 'attitude = { distribution = "uniform", low = 0, high = 1 }'),
     "initial.attitude needs a cone distribution"),
    (('ss_error_max = "acceptance"', 'ss_eror_max = 0.3'), "unknown metric 'ss_eror_max' (did you mean 'ss_error_max'?)"),
    (('ss_error_max = "acceptance"', 'ise = "acceptance"'), "key 'ise': expected an upper bound (a number)"),
    (('controllers = ["proposed", "comparison1"]', 'controllers = ["proposed", "comparison9"]'),
     "unknown controller 'comparison9'"),
    (("seed = 11", ""), "missing required key 'seed'"),
    (("stop_time = 100.0", "stop_time = 100.05"), "is not a whole number of steps"),
    (("[pass]", "[grid.controller]\nk1 = [0.5]\n[pass]"), "'k1' is not a parameter of the comparison1 controller"),
    (("[pass]", "[grid.disturbance]\nscale = [1.0]\n[pass]"), "'disturbance.scale' is in [grid] too"),
    (("[pass]", "[grid.plant]\nz_g = [1.1]\n[pass]"),
     "[grid.plant]: parameter 'plant.z_g' belongs to the 6dof plant model, but the base scenario's model = 'attitude'"),
    (('"*" =', 'z_gg ='), "unknown parameter 'plant.z_gg': not a numeric plant parameter (did you mean 'z_g'?)"),
])
def test_every_mistake_names_the_table_and_the_key(edit, expected):
    with pytest.raises(UsageError) as err:
        PL.check_base(S.loads(BASE.replace(*edit), "c.toml"))       # what the command checks first
    assert expected in str(err.value)
    assert str(err.value).startswith("c.toml: ") and "\n" not in str(err.value)


def test_draws_are_reproducible_from_the_seed_and_each_run_records_its_own():
    c = S.loads(BASE, "c.toml")
    a, b = PL.plan(c, FMUS), PL.plan(c, FMUS)
    assert [r.key for r in a] == [r.key for r in b] and [r.params for r in a] == [r.params for r in b]
    assert len(a) == 8 and len({r.key for r in a}) == 8
    # Paired: the same draw for both controllers; different draws differ.
    assert a[0].params == a[1].params and a[0].seed == a[1].seed and a[0].params != a[2].params
    # A run's values follow from its own seed alone.
    for run in a:
        again = PL.draw_values(c, run.seed)
        assert run.params["disturbance.scale"] == again["disturbance.scale"]
    # More runs keep the first ones (a grown campaign resumes); another seed changes them all.
    more = PL.plan(S.loads(BASE.replace("runs = 4", "runs = 6"), "c.toml"), FMUS)
    assert [r.key for r in more[:8]] == [r.key for r in a]
    other = PL.plan(S.loads(BASE.replace("seed = 11", "seed = 12"), "c.toml"), FMUS)
    assert not {r.key for r in other} & {r.key for r in a}
    # The key covers the FMUs.
    fmus2 = {k: dict(v, AuvPlant="q" * 64) for k, v in FMUS.items()}
    assert PL.plan(c, fmus2)[0].key != a[0].key


def test_distributions_sample_what_they_say():
    rng = np.random.default_rng(5)
    u = D.parse({"distribution": "uniform", "low": 0.5, "high": 2.0}, "w")
    x = np.array([u.sample(rng) for _ in range(4000)])
    assert x.min() >= 0.5 and x.max() < 2.0 and abs(x.mean() - 1.25) < 0.02
    lu = D.parse({"distribution": "loguniform", "low": 1e-3, "high": 1e-1}, "w")
    y = np.log10([lu.sample(rng) for _ in range(4000)])
    assert y.min() >= -3 and y.max() < -1 and abs(y.mean() + 2) < 0.02
    n = D.parse({"distribution": "normal", "mean": 3.0, "std": 0.5}, "w")
    z = np.array([n.sample(rng) for _ in range(4000)])
    assert abs(z.mean() - 3.0) < 0.03 and abs(z.std() - 0.5) < 0.03
    ch = D.parse({"distribution": "choice", "values": ["rule", "positive"], "weights": [3, 1]}, "w")
    picks = [ch.sample(rng) for _ in range(4000)]
    assert set(picks) == {"rule", "positive"} and abs(picks.count("rule") / 4000 - 0.75) < 0.03
    # The cone: angles within max_deg, Haar density: P(angle <= max/2) = (t - sin t)/(m - sin m).
    cone = D.parse({"distribution": "cone", "max_deg": 30.0}, "w")
    angles = np.array([math.degrees(np.linalg.norm(cone.sample(rng))) for _ in range(4000)])
    m, t = math.radians(30.0), math.radians(15.0)
    assert angles.max() <= 30.0 and abs(np.mean(angles <= 15.0) - (t - math.sin(t)) / (m - math.sin(m))) < 0.02


def test_the_parameters_are_applied_as_documented():
    c = S.loads(BASE + "\n[grid.setpoint]\ntheta_d_deg = [60.0]\n[grid.noise]\nomega_std_deg_s = [0.05]\n", "c.toml")
    run = PL.plan(c, FMUS)[0]
    base = scenarios.load("scenario1")
    spec = run.spec
    sc = spec.scenario
    scale, phase = run.params["disturbance.scale"], math.radians(run.params["disturbance.phase_deg"])
    d0 = base.scenario.disturbance
    for t in (0.0, 13.7, 250.0):
        want = [scale * (a * math.sin(d0.omega * t + phase) + b * math.cos(d0.omega * t + phase))
                for a, b in zip(d0.sin_amp, d0.cos_amp)]
        assert np.allclose(sc.disturbance(t), want, rtol=0, atol=1e-15)
    assert sc.stop_time == 100.0 and sc.setpoints[0].theta_d == math.radians(60.0)
    plant = spec.plant_overrides()
    for name in S.PLANT_COEFFICIENTS:
        assert plant[name] == getattr(PlantParams(), name) * run.params[f"plant.{name}"]
    r0 = so3.from_euler_zyx(*sc.initial_euler)
    assert abs(math.degrees(so3.angle_of(r0)) - run.params["initial.attitude_deg"]) < 1e-9
    noise = [f for f in spec.faults if f.kind == "sensor_noise"]
    assert len(noise) == 1 and noise[0].seed == run.seed and noise[0].omega_std == math.radians(0.05)


def test_6dof_coefficients_are_factors_on_the_6dof_plant():
    """On a 6-DOF base scenario, plant.NAME takes SixDofParams' coefficients (a factor on the
    base value), plant.* draws the 6-DOF coefficients, and an attitude-only one is refused."""
    from auvtf.plant6dof import SixDofParams
    six = BASE.replace('scenario = "scenario1"', 'scenario = "scenario1_6dof"')
    c = S.loads(six + "\n[grid.plant]\nspeed_gain = [1.5]\n", "c.toml")
    assert {n for n, _ in c.draws if n.startswith("plant.")} == {f"plant.{n}" for n in S.PLANT_COEFFICIENTS_6DOF}
    assert "plant.z_g" in dict(c.draws) and "plant.Jx" not in dict(c.draws)
    run = PL.plan(c, FMUS)[0]
    plant = run.spec.plant_overrides()
    assert plant["model"] == "6dof" and plant["speed_gain"] == SixDofParams().speed_gain * 1.5
    for name in ("m", "z_g", "Y_vv", "M_qq"):
        assert plant[name] == getattr(P.PLANT(), name) * run.params[f"plant.{name}"], name
    with pytest.raises(UsageError, match="parameter 'plant.Jx' belongs to the attitude plant model, but the "
                                         "base scenario's model = '6dof'"):
        S.loads(six + "\n[grid.plant]\nJx = [1.5]\n", "c.toml")


def test_the_replay_file_is_the_run_bit_for_bit():
    c = S.loads(BASE, "c.toml")
    for run in PL.plan(c, FMUS)[:3]:
        again = scenarios.loads(run.text, "replay")
        assert again.scenario == run.spec.scenario
        assert again.plant_overrides() == run.spec.plant_overrides()
        assert tomllib.loads(run.text) == run.doc
    doc = {"a": 0.1 + 0.2, "b": [1e-300, -0.0, 3], "s": 'q"\\x', "t": {"u": True}, "arr": [{"k": 1.5}, {"k": 2}]}
    assert tomllib.loads(toml_text(doc)) == doc


def test_the_bundled_campaigns_load():
    for name in S.bundled_names():
        c = S.load(name)
        PL.check_base(c)
        assert c.controllers and c.criteria
    assert {"robustness", "monte_carlo"} <= set(S.bundled_names())


def test_the_progress_bar_counts_runs_with_a_note_and_the_atomic_writer_takes_bytes(tmp_path):
    import io

    from runner.common.files import write_files
    from runner.common.progress import ProgressBar
    stream = io.StringIO()
    bar = ProgressBar("c", stream=stream, width=10, unit="runs")
    bar(3, 10, "1 failed, ETA 0:05")
    bar(4, 10)
    first, second = stream.getvalue().split("\r")[1:]
    assert first == "c [###-------]  30% 3/10 runs, 1 failed, ETA 0:05"
    assert second.startswith("c [####------]  40% 4/10 runs") and len(second) == len(first)
    write_files({tmp_path / "b.bin": b"\x00\xff", tmp_path / "t.txt": lambda f: f.write("x")})
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\xff" and (tmp_path / "t.txt").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin", "t.txt"]

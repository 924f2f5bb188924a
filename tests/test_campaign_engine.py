"""Campaigns on Dask (issue 13): a LocalCluster of 2 workers, a cluster of ``dask scheduler`` and
``dask worker`` processes reached through ``--scheduler``, resume after Ctrl-C without computing a
run twice, a worker killed in the middle of a run, loopback-only listeners, the FMUs shipped to the
workers, and the replay command of a worst run reproducing its metrics bit for bit.

Small campaigns of short runs (Scenario 1 shortened). Runs actually executed are counted from the
tasks' trace (``AUVTF_CAMPAIGN_TRACE``: ``start KEY PID`` / ``done KEY PID`` per task execution).
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import psutil
import pytest

from runner.campaign import plan as PL
from runner.campaign import spec as S
from runner.campaign import store as ST
from runner.campaign.cluster import HEARTBEAT_S, slow_heartbeats
from runner.campaign.engine import TRACE_ENV, Engine
from runner.campaign.session import task_of
from runner.cosim import master
from runner.cosim.fmus import default_fmu_dir, sha256_of
from runner.study.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MODELS = ["AuvPlant", "TransverseFuzzyController", "QuatTransverseController"]


def campaign_text(runs: int, stop_time: float, controllers: Sequence[str] = ("proposed", "comparison1")) -> str:
    return f"""
name = "t"
scenario = "scenario1"
controllers = {json.dumps(list(controllers))}
runs = {runs}
seed = 5
stop_time = {stop_time}
[draw.disturbance]
scale = {{ distribution = "uniform", low = 0.5, high = 2.0 }}
phase_deg = {{ distribution = "uniform", low = 0.0, high = 360.0 }}
[draw.initial]
attitude = {{ distribution = "cone", max_deg = 30.0 }}
[draw.plant]
"*" = {{ distribution = "uniform", low = 0.8, high = 1.2 }}
[pass]
ss_error_max = "acceptance"
"""


def _env(**extra: str) -> Dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("AUVTF_")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)])
    env.update(extra)
    return env


def _cli(args: Sequence[str], cwd: Path, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runner", "campaign", *args, "--no-build"], cwd=cwd,
                          capture_output=True, text=True, env=_env(**extra), timeout=300)


def _trace(path: Path) -> List[Tuple[str, str, int]]:
    if not path.exists():
        return []
    return [(w, k, int(p)) for w, k, p in (line.split() for line in path.read_text().splitlines())]


def _planned(text: str) -> List[PL.PlannedRun]:
    c = S.loads(text, "t.toml")
    digests = {m: sha256_of(default_fmu_dir() / f"{m}.fmu") for m in MODELS}
    from auvtf.registry import controller_spec
    return PL.plan(c, {k: {"AuvPlant": digests["AuvPlant"], controller_spec(k).fmu_name:
                           digests[controller_spec(k).fmu_name]} for k in c.controllers})


def _in_process_metrics(run: PL.PlannedRun) -> Dict[str, float]:
    t = task_of(run, "gauss-seidel")
    r = master.simulate(t.scenario, t.controller, t.controller_params, t.plant_params, faults=t.faults)
    return compute_metrics(r.columns, t.scenario.torque_limit).as_dict()


def test_a_campaign_on_a_local_cluster_of_two_workers_and_the_replay_of_its_worst_run(tmp_path):
    (tmp_path / "t.toml").write_text(campaign_text(3, 60.0))
    r = _cli(["t.toml", "--workers", "2", "--out", "out"], tmp_path, **{TRACE_ENV: str(tmp_path / "trace")})
    assert r.returncode == 0, r.stderr
    assert "6 runs: 0 stored before, 6 computed" in r.stdout and "LocalCluster of 2 worker processes" in r.stdout
    out = tmp_path / "out"
    table = ST.read_parquet(out / "runs.parquet")
    planned = _planned(campaign_text(3, 60.0))
    assert table["key"] == [p.key for p in planned] and len(set(table["key"])) == 6
    assert sorted(k for w, k, _ in _trace(tmp_path / "trace") if w == "done") == sorted(table["key"])
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(row["ise"]) for row in rows] == table["ise"]            # the CSV reads back exactly
    for i, run in enumerate(planned):
        assert table["passed"][i] == (table["ss_error_max"][i] <= table["acceptance"][i]) == (table["status"][i] == "passed")
        assert table["disturbance.scale"][i] == run.params["disturbance.scale"] and table["seed"][i] == run.seed
    # One run against the same co-simulation in this process, metric by metric.
    want = _in_process_metrics(planned[0])
    assert {m: table[m][0] for m in want} == want
    # report.md: the rates, and a worst run's command that replays it exactly.
    report = (out / "report.md").read_text()
    for c in ("Proposed", "Comparison 1"):
        row = [line for line in report.splitlines() if line.startswith(f"| {c} | 3 |")]
        assert row, report
    commands = re.findall(r"^  (python -m runner run .*)$", report, re.M)
    assert len(commands) == 6
    argv = shlex.split(commands[0])[1:]
    replay = subprocess.run([sys.executable, *argv, "--no-build", "--no-progress"], cwd=tmp_path, capture_output=True,
                            text=True, env=_env(), timeout=120)
    assert replay.returncode == 0, replay.stderr
    name = Path(argv[argv.index("run") + 1]).stem
    controller = argv[argv.index("--controller") + 1]
    got = compute_metrics(tmp_path / "out" / "replay" / name / f"{controller}.csv").as_dict()
    i = table["key"].index(next(p.key for p in planned if p.doc["name"] == name))
    assert {m: table[m][i] for m in got} == got


def _listening(pids: Sequence[int]) -> List[str]:
    out = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.append(c.laddr.ip)
    return out


def test_the_default_cluster_listens_on_loopback_only_and_gets_the_fmus_as_bytes(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("AUVTF_FMU_CACHE", str(cache))
    with Engine.local(2) as engine:
        addresses = engine.addresses()
        assert addresses["scheduler"].startswith("tcp://127.0.0.1:")
        assert len(addresses["workers"]) == 2
        for worker, nanny in addresses["workers"].items():
            assert worker.startswith("tcp://127.0.0.1:") and nanny.startswith("tcp://127.0.0.1:")
        cluster = psutil.Process(engine.cluster.proc.pid)
        pids = [cluster.pid] + [p.pid for p in cluster.children(recursive=True)]
        ips = _listening(pids)
        assert len(ips) >= 4 and set(ips) == {"127.0.0.1"}, ips      # scheduler, its HTTP, workers, nannies
        digest = engine.ship(default_fmu_dir(), MODELS)
        for model in MODELS:
            assert hashlib.sha256((cache / digest / f"{model}.fmu").read_bytes()).hexdigest() == \
                sha256_of(default_fmu_dir() / f"{model}.fmu")
        run = _planned(campaign_text(1, 30.0, ("proposed",)))[0]
        outcomes = []
        engine.run([task_of(run, "gauss-seidel")], lambda task, o: outcomes.append(o))
    assert len(outcomes) == 1 and outcomes[0]["status"] == "ok"
    assert outcomes[0]["fmu_dir"] == str(cache / digest)
    assert outcomes[0]["metrics"] == _in_process_metrics(run)


def test_the_default_cluster_keeps_its_workers_event_loops_quiet(monkeypatch):
    """What a task shares its worker with (runner.campaign.cluster): no profiler, the loop's
    diagnostics at 1 s / 10 s, a heartbeat every HEARTBEAT_S (Dask: every 0.5 s) once the
    scheduler's first reply has set it, and glibc's malloc without Dask's MALLOC_TRIM_THRESHOLD_
    (which has every run page-fault its result arrays anew)."""
    def _worker_settings(dask_worker) -> dict:      # local: shipped by value, not by module name
        import os
        pcs = dask_worker.periodic_callbacks
        return {"profile": "profile" in pcs or "profile-cycle" in pcs,
                "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                **{name: pcs[name].callback_time for name in ("heartbeat", "tick", "monitor", "memory_monitor")}}

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)      # a user's own setting is theirs
    with Engine.local(1) as engine:
        deadline = time.monotonic() + 20.0
        while True:
            settings = list(engine.client.run(_worker_settings).values())[0]
            if settings["heartbeat"] == 1000 * HEARTBEAT_S or time.monotonic() > deadline:
                break
            time.sleep(0.2)
    assert settings == {"profile": False, "malloc_trim": None, "heartbeat": 1000 * HEARTBEAT_S, "tick": 1000,
                        "monitor": 10000, "memory_monitor": 1000}


def test_slow_heartbeats_replaces_the_schedulers_interval_once(monkeypatch):
    import distributed.scheduler as scheduler
    dask_interval = scheduler.heartbeat_interval
    monkeypatch.setattr(scheduler, "heartbeat_interval", dask_interval)     # restored afterwards
    assert slow_heartbeats(5.0) and slow_heartbeats(5.0)
    assert scheduler.heartbeat_interval.__closure__ is not None
    assert [scheduler.heartbeat_interval(n) for n in (1, 10, 49, 2000)] == \
        [5.0, 5.0, 5.0, dask_interval(2000)] and dask_interval(2000) > 5.0
    assert scheduler.heartbeat_interval(1) != dask_interval(1)
    monkeypatch.delattr(scheduler, "heartbeat_interval")
    assert not slow_heartbeats(5.0)


def test_a_worker_killed_in_the_middle_of_a_run_loses_nothing_and_counts_each_run_once(tmp_path, monkeypatch):
    trace = tmp_path / "trace"
    monkeypatch.setenv(TRACE_ENV, str(trace))
    planned = _planned(campaign_text(6, 400.0, ("proposed",)))
    killed: List[Tuple[str, int]] = []
    stop = threading.Event()

    def killer() -> None:
        while not stop.is_set() and not killed:
            events = _trace(trace)
            done = {(k, p) for w, k, p in events if w == "done"}
            started = [(k, p) for w, k, p in events if w == "start" and (k, p) not in done]
            if started:
                os.kill(started[0][1], signal.SIGKILL)
                killed.append(started[0])
            time.sleep(0.005)

    outcomes: List[dict] = []
    with Engine.local(2) as engine:
        engine.ship(default_fmu_dir(), MODELS)
        thread = threading.Thread(target=killer)
        thread.start()
        try:
            n = engine.run([task_of(r, "gauss-seidel") for r in planned], lambda task, o: outcomes.append(o))
        finally:
            stop.set()
            thread.join()
    assert killed, "no worker was killed"
    key, pid = killed[0]
    events = _trace(trace)
    assert ("done", key, pid) not in events                    # it died in the middle of that run
    assert [e for e in events if e[0] == "done" and e[1] == key and e[2] != pid]   # ... which ran elsewhere
    assert n == len(outcomes) == 6 and sorted(o["key"] for o in outcomes) == sorted(r.key for r in planned)
    assert all(o["status"] == "ok" for o in outcomes), [o["message"] for o in outcomes]
    rerun = next(o for o in outcomes if o["key"] == key)
    assert rerun["metrics"] == _in_process_metrics(next(r for r in planned if r.key == key))
    assert len([e for e in events if e[0] == "start"]) > 6      # the lost run was started again


def _wait_for(predicate, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


class DaskCluster:
    """``dask scheduler`` and ``dask worker`` (2 processes, 1 thread each) on 127.0.0.1, as the
    docs start them (``tls``: with the certificate options of docs/campaigns.md)."""

    def __init__(self, tmp: Path, env: Dict[str, str], tls: Optional[Dict[str, List[str]]] = None) -> None:
        self.procs: List[subprocess.Popen] = []
        sched_file = tmp / "scheduler.json"
        tls = tls or {"scheduler": [], "worker": []}
        protocol = ["--protocol", "tls"] if tls["scheduler"] else []
        self._start([str(BIN / "dask"), "scheduler", *protocol, "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--scheduler-file", str(sched_file), *tls["scheduler"]], tmp, env)
        _wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0)
        self.address = json.loads(sched_file.read_text())["address"]
        (tmp / "w").mkdir()
        self._start([str(BIN / "dask"), "worker", self.address, "--nworkers", "2", "--nthreads", "1", "--host",
                     "127.0.0.1", "--no-dashboard", "--local-directory", str(tmp / "w"), *tls["worker"]], tmp / "w", env)

    def _start(self, argv: List[str], cwd: Path, env: Dict[str, str]) -> None:
        self.procs.append(subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL, start_new_session=True))

    def close(self) -> None:
        for p in reversed(self.procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_a_campaign_on_dask_scheduler_and_dask_worker_processes_through_scheduler(tmp_path):
    cache = tmp_path / "worker-cache"
    cluster = DaskCluster(tmp_path, _env(AUVTF_FMU_CACHE=str(cache)))
    try:
        assert cluster.address.startswith("tcp://127.0.0.1:")
        (tmp_path / "t.toml").write_text(campaign_text(2, 40.0))
        r = _cli(["t.toml", "--scheduler", cluster.address, "--out", "out"], tmp_path)
        assert r.returncode == 0, r.stderr
        assert f"the cluster at {cluster.address}" in r.stdout
        table = ST.read_parquet(tmp_path / "out" / "runs.parquet")
        assert len(table["key"]) == 4 and all(s in ("passed", "failed") for s in table["status"])
        records = [json.loads((tmp_path / "out" / "runs" / f"{k}.json").read_text()) for k in table["key"]]
        assert all(rec["worker"].startswith("tcp://127.0.0.1:") for rec in records)
        assert {Path(rec["fmu_dir"]).parent for rec in records} == {cache}     # the FMUs came as bytes
        planned = _planned(campaign_text(2, 40.0))
        assert records[0]["metrics"] == _in_process_metrics(planned[0])
    finally:
        cluster.close()


def _certificates(d: Path) -> None:
    """A CA and a key + certificate for the scheduler, the worker and the client (docs/campaigns.md)."""
    def sh(*argv: str) -> None:
        subprocess.run(argv, cwd=d, check=True, capture_output=True)
    sh("openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=auvtf campaign CA",
       "-keyout", "ca.key", "-out", "ca.pem")
    (d / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for who in ("scheduler", "worker", "client"):
        sh("openssl", "req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={who}", "-keyout", f"{who}.key",
           "-out", f"{who}.csr")
        sh("openssl", "x509", "-req", "-in", f"{who}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
           "-days", "2", "-extfile", "san.ext", "-out", f"{who}.pem")


@pytest.mark.skipif(not (Path("/usr/bin/openssl").exists() or shutil.which("openssl")), reason="needs openssl")
def test_a_campaign_over_tls_with_certificates_and_none_without(tmp_path):
    certs = tmp_path / "certs"
    certs.mkdir()
    _certificates(certs)

    def opts(who: str) -> List[str]:
        return ["--tls-ca-file", str(certs / "ca.pem"), "--tls-cert", str(certs / f"{who}.pem"),
                "--tls-key", str(certs / f"{who}.key")]

    cluster = DaskCluster(tmp_path, _env(), {"scheduler": opts("scheduler"), "worker": opts("worker")})
    try:
        assert cluster.address.startswith("tls://127.0.0.1:")
        (tmp_path / "t.toml").write_text(campaign_text(1, 30.0))
        r = _cli(["t.toml", "--scheduler", cluster.address, "--out", "out", *opts("client")], tmp_path)
        assert r.returncode == 0, r.stderr
        assert len(ST.read_parquet(tmp_path / "out" / "runs.parquet")["key"]) == 2
        plain = _cli(["t.toml", "--scheduler", cluster.address.replace("tls://", "tcp://"), "--out", "out2",
                      "--connect-timeout", "3"], tmp_path)
        assert plain.returncode == 2 and plain.stderr.startswith("error: cannot connect to the scheduler")
        assert plain.stderr.count("\n") == 1 and not (tmp_path / "out2").exists()
    finally:
        cluster.close()


def _interrupted_run(tmp_path: Path, hold: str, trace: Path) -> Tuple[int, str, str]:
    """``campaign`` with the events pipe; SIGINT to its process group when it reaches ``hold``."""
    read_end, write_end = os.pipe()
    env = _env(AUVTF_TEST_EVENTS=f"/dev/fd/{write_end}", AUVTF_TEST_HOLD=hold, **{TRACE_ENV: str(trace)})
    proc = subprocess.Popen([sys.executable, "-m", "runner", "campaign", "t.toml", "--workers", "2", "--out", "out",
                             "--no-build"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, pass_fds=(write_end,), start_new_session=True)
    os.close(write_end)
    with os.fdopen(read_end, encoding="utf-8") as pipe:
        for line in pipe:
            if line.rstrip("\n") == hold:
                os.killpg(proc.pid, signal.SIGINT)            # as a terminal's Ctrl-C does
                break
        out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def test_an_interrupted_campaign_keeps_its_runs_and_resumes_without_computing_one_twice(tmp_path):
    (tmp_path / "t.toml").write_text(campaign_text(5, 100.0))
    code, out, err = _interrupted_run(tmp_path, "campaign stored 2", tmp_path / "trace1")
    assert code == 130 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert re.fullmatch(r"interrupted after \d+ of 10 runs \(\d+ of 10 stored in out/runs; the same command "
                        r"computes the remaining \d+\); no table or report written\n", err), err
    stored = {p.stem for p in (tmp_path / "out" / "runs").glob("*.json")}
    assert 2 <= len(stored) < 10 and not (tmp_path / "out" / "runs.parquet").exists()
    r = _cli(["t.toml", "--workers", "2", "--out", "out"], tmp_path, **{TRACE_ENV: str(tmp_path / "trace2")})
    assert r.returncode == 0, r.stderr
    assert f"10 runs: {len(stored)} stored before, {10 - len(stored)} computed" in r.stdout
    executed = [k for w, k, _ in _trace(tmp_path / "trace2") if w == "done"]
    planned = {p.key for p in _planned(campaign_text(5, 100.0))}
    assert len(executed) == len(set(executed)) == 10 - len(stored) and set(executed) == planned - stored
    table = ST.read_parquet(tmp_path / "out" / "runs.parquet")
    assert sorted(table["key"]) == sorted(planned)

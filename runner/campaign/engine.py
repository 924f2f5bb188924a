"""Many co-simulations on Dask distributed: a local cluster or an existing one, FMUs shipped.

``Engine.local(n)`` starts a ``LocalCluster`` of ``n`` worker processes with one thread each
(pythonfmu FMUs share one interpreter per process, so threads would only take turns), every
listener on 127.0.0.1: the scheduler, the nannies, the workers and the HTTP endpoints (the
dashboard is on a random loopback port; bokeh is not a dependency). The cluster runs in a
process and session of its own (``runner.campaign.cluster``), so a terminal's Ctrl-C reaches
only the campaign, which cancels its runs and closes the cluster. A Dask worker runs whatever
code it is sent, so nothing else on the network may reach it. ``Engine.connect(address,
security)`` joins a running cluster (``dask scheduler`` and ``dask worker``), over TLS for a
``tls://`` address (``distributed.security.Security`` from certificate files, or Dask's
configuration); its workers need this project installed (they import ``runner``).

The FMUs reach the workers without a shared filesystem: ``Engine.ship`` registers a worker
plugin (``FmuCache``) carrying the FMU files' bytes; the scheduler hands it once to every worker,
also to workers that join or restart later, and each writes the files into a local cache
directory keyed by the digest of the set (``<tmp>/auvtf-fmu-cache-<uid>/<digest>/``, or
``$AUVTF_FMU_CACHE/<digest>``), checked by SHA-256 and written atomically. A task names the set
by its digest and runs from that directory.

Each task (``execute``) runs one whole co-simulation through the FMUs with the master of
``python -m runner run`` (``runner.cosim.master.simulate``) and returns its metrics
(``runner.study.metrics.compute_metrics``), or the failure's one-line message: a run that fails
never stops the others. ``Engine.run`` submits the tasks under their content keys, hands each
outcome to a callback as it arrives and acts on Ctrl-C (``runner.common.interrupt``) between
two outcomes: the runs not finished are cancelled and ``Interrupted`` says how many were done. A
worker that dies (killed, out of memory, an FMU crash) loses only its running tasks; the
scheduler runs them again elsewhere, a task that killed three workers comes back as failed.

Worker processes end with ``os._exit`` after the exit callbacks (``runner.common.process``: the
pythonfmu 0.7.0 library destructors can double-free at exit), registered by the plugin.

Test hook: ``AUVTF_CAMPAIGN_TRACE=PATH`` makes every task append ``start KEY PID`` and ``done
KEY PID`` lines to PATH (the tests count the runs actually executed and see a killed worker's).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import logging
import os
import re
import secrets
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from distributed.diagnostics.plugin import WorkerPlugin

from auvtf.scenario import Scenario

from ..common import interrupt
from ..common.errors import Interrupted, RunnerError, SimulationError, UsageError
from ..common.process import exit_process
from ..cosim.faults import Fault

TRACE_ENV = "AUVTF_CAMPAIGN_TRACE"
CACHE_ENV = "AUVTF_FMU_CACHE"
ADDRESS_RE = re.compile(r"^(tcp|tls)://[^\s/:]+(:\d+)?$|^(tcp|tls)://\[[0-9a-fA-F:]+\](:\d+)?$")
#: How often the client looks for Ctrl-C while it waits for outcomes (s); an outcome wakes it at once.
POLL = 0.05


@dataclass(frozen=True)
class RunTask:
    """One co-simulation (what ``runner.cosim.master.simulate`` takes) under its content key."""

    key: str
    scenario: Scenario
    controller: str
    controller_params: Dict[str, Any]
    plant_params: Dict[str, Any]
    algorithm: str = "gauss-seidel"
    faults: Tuple[Fault, ...] = ()
    fmus: str = ""                 # digest of the FMU set (set by Engine.run)
    columns: bool = False          # also return the result columns (names, data)


# --------------------------------------------------------------------------- worker side

def cache_root() -> Path:
    """The worker-local FMU cache (one directory per FMU set, named by its digest)."""
    base = os.environ.get(CACHE_ENV)
    if base:
        return Path(base)
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"auvtf-fmu-cache-{uid}"


def set_digest(digests: Mapping[str, str]) -> str:
    """The digest of a set of FMU files ({file name: sha256})."""
    text = "\n".join(f"{name} {sha}" for name, sha in sorted(digests.items()))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _complete(directory: Path, digests: Mapping[str, str]) -> bool:
    for name, sha in digests.items():
        path = directory / name
        if not path.is_file() or hashlib.sha256(path.read_bytes()).hexdigest() != sha:
            return False
    return True


def install_fmus(files: Mapping[str, bytes], digest: str) -> Path:
    """Write the FMU files into ``cache_root()/digest`` unless they are there intact (atomic:
    a complete temporary directory renamed into place; a concurrent worker's copy is as good)."""
    digests = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
    target = cache_root() / digest
    if _complete(target, digests):
        return target
    cache_root().mkdir(parents=True, exist_ok=True, mode=0o700)
    tmp = cache_root() / f".{digest}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    tmp.mkdir(mode=0o700)
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        if target.exists():
            shutil.rmtree(target, ignore_errors=True)      # incomplete or damaged
        try:
            os.rename(tmp, target)
        except OSError:
            if not _complete(target, digests):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


_EXIT_GUARD: List[bool] = []


def _exit_without_destructors() -> None:
    """atexit (registered last, so run first): the runner's own exit path, which runs the other
    exit callbacks, flushes and leaves with ``os._exit``."""
    atexit.unregister(_exit_without_destructors)
    exit_process(0)


def guard_exit() -> None:
    """In a worker process: end it without pythonfmu's library destructors (module docstring)."""
    if not _EXIT_GUARD:
        _EXIT_GUARD.append(True)
        atexit.register(_exit_without_destructors)


def _trace(what: str, key: str) -> None:
    path = os.environ.get(TRACE_ENV)
    if path:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            os.write(fd, f"{what} {key} {os.getpid()}\n".encode())
        finally:
            os.close(fd)


def _worker_address() -> str:
    try:
        from distributed import get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def _peak_mb() -> float:
    """This process's peak resident set (MB), as the kernel counts it."""
    try:
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    except (ImportError, OSError):
        return float("nan")


def execute(task: RunTask) -> Dict[str, Any]:
    """Worker: one whole co-simulation through the FMUs; its metrics or its failure's message."""
    from ..cosim import master
    from ..cosim.attitude import acceptance_bound
    from ..study.metrics import compute_metrics

    _trace("start", task.key)
    t0 = time.perf_counter()
    out: Dict[str, Any] = {"key": task.key, "worker": _worker_address(), "status": "error", "message": "",
                           "started": time.time()}
    try:
        fmu_dir = cache_root() / task.fmus
        if not fmu_dir.is_dir():
            raise SimulationError(f"the FMUs {task.fmus[:12]} are not in this worker's cache {cache_root()}")
        result = master.simulate(task.scenario, task.controller, task.controller_params, task.plant_params,
                                 task.algorithm, None, fmu_dir, task.faults)
        eps = float(result.parameters.get("controller", {}).get("eps", float("nan")))
        out.update(status="ok", metrics=compute_metrics(result.columns, task.scenario.torque_limit).as_dict(),
                   eps=eps, acceptance=acceptance_bound(eps), wall_time=result.wall_time,
                   loop_time=result.loop_time, fmu_dir=str(fmu_dir))
        if task.columns:
            out.update(names=list(result.names), data=result.data)
    except RunnerError as exc:
        out["message"] = str(exc)
    except Exception as exc:                       # noqa: BLE001 - recorded; the campaign goes on
        out["message"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    out["task_time"] = time.perf_counter() - t0
    out["finished"] = time.time()
    out["worker_peak_mb"] = _peak_mb()
    _trace("done", task.key)
    return out


class FmuCache(WorkerPlugin):
    """Worker plugin: the FMU files' bytes, written into the worker's cache at setup."""

    idempotent = True

    def __init__(self, files: Mapping[str, bytes]) -> None:
        self.files = dict(files)
        self.digest = set_digest({n: hashlib.sha256(b).hexdigest() for n, b in self.files.items()})
        self.name = f"auvtf-fmus-{self.digest[:16]}"

    def setup(self, worker: Any) -> None:
        guard_exit()
        install_fmus(self.files, self.digest)


# --------------------------------------------------------------------------- client side

def check_address(address: str) -> str:
    """``tcp://host:port`` or ``tls://host:port`` (UsageError otherwise)."""
    if not ADDRESS_RE.match(address):
        raise UsageError(f"--scheduler {address}: expected tcp://HOST:PORT or tls://HOST:PORT")
    return address


def security(ca_file: Optional[str], cert: Optional[str], key: Optional[str]) -> Any:
    """A ``Security`` for TLS from certificate files, or None (Dask's configuration applies)."""
    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    if not any(given.values()):
        return None
    missing = [k for k, v in given.items() if not v]
    if missing:
        raise UsageError(f"TLS needs --tls-ca-file, --tls-cert and --tls-key together (missing {', '.join(missing)})")
    for option, path in given.items():
        if not Path(str(path)).is_file():
            raise UsageError(f"{option} {path}: no such file")
    from distributed.security import Security
    return Security(tls_ca_file=ca_file, tls_client_cert=cert, tls_client_key=key, require_encryption=True)


def _quiet() -> None:
    """Dask's own log lines and warnings stay off the command's stderr (its errors are ours)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    warnings.filterwarnings("ignore", module=r"distributed(\..*)?$")
    warnings.filterwarnings("ignore", message=r".*(Mismatched versions|Port \d+ is already in use).*")


class Engine:
    """A Dask client (and the local cluster it started, if any) that runs ``RunTask``s."""

    def __init__(self, client: Any, cluster: Any, description: str) -> None:
        self.client = client
        self.cluster = cluster
        self.description = description
        self.fmus = ""

    @classmethod
    def local(cls, workers: int) -> "Engine":
        """A LocalCluster of ``workers`` processes, one thread each, all on 127.0.0.1, in a process
        (and session) of its own (``runner.campaign.cluster``)."""
        _quiet()
        from distributed import Client
        cluster = ClusterProcess(workers)
        try:
            client = Client(cluster.address, set_as_default=False, timeout=30)
        except BaseException:
            cluster.close()
            raise
        return cls(client, cluster, f"a LocalCluster of {workers} worker process{'es' if workers > 1 else ''} "
                                    f"on 127.0.0.1")

    @classmethod
    def connect(cls, address: str, security_: Any = None, timeout: float = 10.0) -> "Engine":
        """A client of the running cluster at ``address``."""
        _quiet()
        check_address(address)
        from distributed import Client
        try:
            client = Client(address, security=security_, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise UsageError(f"cannot connect to the scheduler at {address}: {' '.join(str(exc).split())}") from None
        try:
            client.run(_import_runner)
        except Exception as exc:                   # noqa: BLE001 - the workers' problem, in one line
            client.close()
            raise UsageError(f"the workers of {address} cannot run the campaign (install this project on "
                             f"every worker): {' '.join(str(exc).split())}") from None
        workers = len(client.scheduler_info().get("workers", {}))
        return cls(client, None, f"the cluster at {address} ({workers} workers)")

    def addresses(self) -> Dict[str, Any]:
        """The scheduler's and the workers' addresses (and each worker's nanny)."""
        info = self.client.scheduler_info()
        return {"scheduler": info["address"],
                "workers": {a: w.get("nanny") for a, w in info.get("workers", {}).items()}}

    def ship(self, fmu_dir: Path, models: Sequence[str]) -> str:
        """Hand the FMU files ``<fmu_dir>/<model>.fmu`` to every worker; returns the set's digest."""
        files = {}
        for model in models:
            path = Path(fmu_dir) / f"{model}.fmu"
            try:
                files[path.name] = path.read_bytes()
            except OSError as exc:
                raise UsageError(f"FMU not found: {path} ({exc.strerror}; build it with `python -m runner build`)") from None
        plugin = FmuCache(files)
        self.client.register_plugin(plugin)
        self.fmus = plugin.digest
        return plugin.digest

    def run(self, tasks: Sequence[RunTask], on_result: Callable[[RunTask, Dict[str, Any]], None]) -> int:
        """Run ``tasks`` (after ``ship``); ``on_result(task, outcome)`` as each arrives, once per
        key. Returns the number of outcomes; Ctrl-C cancels the rest (``Interrupted``)."""
        from distributed import as_completed
        by_key = {f"auvtf-run-{t.key}": replace(t, fmus=self.fmus) for t in tasks}
        futures = self.client.map(execute, list(by_key.values()), key=list(by_key))
        pending = {f.key: f for f in futures}
        ac = as_completed(futures, loop=self.client.loop)
        done = [0]

        def take(batch: Sequence[Any]) -> None:
            for f in batch:
                if pending.pop(f.key, None) is None:
                    continue                          # an outcome seen before
                outcome = _outcome(f)
                f.release()
                on_result(by_key[f.key], outcome)
                done[0] += 1

        interrupt.event("campaign submitted")
        try:
            while pending:
                if interrupt.pending():
                    if ac.has_ready():                # finished before the interrupt: kept
                        take([f for f in ac.next_batch(block=False) if f.status == "finished"])
                    raise Interrupted(f"interrupted after {done[0]} of {len(by_key)} runs")
                with ac.thread_condition:             # notified when a future completes (as in
                    if not ac.has_ready():            # as_completed.__next__), so no outcome waits
                        ac.thread_condition.wait(timeout=POLL)
                        continue
                take(ac.next_batch(block=False))
        finally:
            if pending:
                self.client.cancel(list(pending.values()))
        return done[0]

    def close(self) -> None:
        """Close the client and the local cluster (quietly; a worker busy with a run finishes it)."""
        try:
            self.client.close(timeout=20)
        except Exception:                           # noqa: BLE001 - closing: nothing left to save
            pass
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ClusterProcess:
    """``python -m runner.campaign.cluster N`` in a session of its own; ``close()`` ends it."""

    def __init__(self, workers: int, timeout: float = 120.0) -> None:
        from ..cosim.fmus import repo_root
        root = repo_root()
        path = os.pathsep.join([str(root / "fmu_src"), str(root)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
        env = {k: v for k, v in os.environ.items() if k not in (interrupt.EVENTS_ENV, interrupt.HOLD_ENV)}
        env["PYTHONPATH"] = path                 # (the test hooks of the command are the command's own)
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen([sys.executable, "-m", "runner.campaign.cluster", str(workers)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
                                     env=env, start_new_session=True)
        try:
            self.address = self._address(timeout)
        except BaseException:
            self.close()
            raise

    def _address(self, timeout: float) -> str:
        """The scheduler's address, from the cluster process's first line."""
        deadline = time.monotonic() + timeout
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            interrupt.check("interrupted while the local cluster started; nothing computed")
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                line = self.proc.stdout.readline()
                if line:
                    return str(json.loads(line)["scheduler"])
                break
        self.log.seek(0)
        tail = " ".join(self.log.read().decode("utf-8", "replace").split())[-300:]
        raise SimulationError(f"the local Dask cluster did not start: {tail or 'no output'}")

    def close(self) -> None:
        """End of file on its stdin; SIGKILL to its session if it has not ended within 30 s."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            pass
        finally:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)   # its workers, if any is left
            except (ProcessLookupError, PermissionError):
                pass
            self.proc.wait()
            self.log.close()


def _import_runner() -> str:
    """Run on each worker of a remote cluster: the campaign's task module imports there."""
    import importlib
    return str(importlib.import_module("runner.campaign.engine").__file__)


def _outcome(future: Any) -> Dict[str, Any]:
    """The task's dict, or a failed outcome for a task that raised or whose workers died."""
    key = str(future.key).removeprefix("auvtf-run-")
    if future.status == "finished":
        return future.result()
    if future.status == "cancelled":
        raise SimulationError(f"the cluster cancelled run {key[:12]} (lost the scheduler?)")
    exc = future.exception()
    name = type(exc).__name__
    text = " ".join(str(exc).split())
    if name == "KilledWorker":
        text = f"the workers running it died ({text})"
    return {"key": key, "status": "error", "message": f"{name}: {text}", "worker": ""}

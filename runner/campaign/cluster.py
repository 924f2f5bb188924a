"""The default local cluster, in a process of its own: ``python -m runner.campaign.cluster N``.

It starts ``LocalCluster(n_workers=N, threads_per_worker=1, processes=True, host="127.0.0.1",
dashboard_address="127.0.0.1:0")`` (its workers without Dask's statistical profiler,
``QUIET_WORKERS``, and with a heartbeat every ``HEARTBEAT_S``), writes one JSON line with the
scheduler's address to stdout, and keeps the cluster until its stdin reaches end of file (the
campaign closed the pipe, or died), then closes it and exits.

Why a process of its own, in its own session (``Engine.local`` starts it so): a terminal's Ctrl-C
goes to the whole foreground process group; worker processes in it would each die with a
KeyboardInterrupt traceback in the middle of a run. Here only the campaign gets the interrupt,
cancels its runs and closes the cluster; and a campaign killed outright still closes its cluster
(end of file on the pipe). This process loads no FMU (its workers do) and leaves with
``os._exit`` after closing the cluster.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
from typing import NoReturn, Optional, Sequence


#: Worker settings of the local cluster. A task (one co-simulation) runs in a worker thread; every
#: wake-up of the worker's event loop takes the GIL from it. So: no statistical profiler (it samples
#: the running task's stack every 10 ms), and the event loop's periodic diagnostics at 1 s and 10 s
#: instead of 20 ms (the tick that detects a blocked loop), 100 ms (the memory monitor, which still
#: pauses or spills within a second) and 500 ms (the system monitor, feeding the dashboard only).
#: And no ``MALLOC_TRIM_THRESHOLD_=65536``, which Dask's nanny puts into its workers' environment
#: to return freed memory to the system at once: glibc then also stops raising its mmap threshold,
#: so every run maps, page-faults and unmaps its result arrays anew (about 1,800 page faults per
#: Scenario 1 run instead of 330; the run about 4 % slower). A worker's peak stays at ~86 MB.
#: Measured with benchmarks/bench_campaign.py's pairs: with Dask's defaults a run in a worker took
#: about 11 % longer than in a plain process; with these settings (and HEARTBEAT_S) a few per cent,
#: of the order of how much identical processes differ among themselves (the README's table).
QUIET_WORKERS = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "10s",
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


#: Seconds between a worker's heartbeats to the local cluster's scheduler (Dask: 0.5 s up to 10
#: workers). A heartbeat gathers and sends the worker's metrics for the dashboard and the memory
#: manager, about 1 ms of the worker's event loop each time, taken from the running task.
#: Nothing here depends on it: a worker that dies closes its connection (the scheduler notices at
#: once), and the scheduler's time-to-live for a silent worker is 5 minutes.
HEARTBEAT_S = 5.0


def slow_heartbeats(seconds: float = HEARTBEAT_S) -> bool:
    """Have this process's scheduler ask its workers for a heartbeat every ``seconds`` (or less
    often, where Dask would). Dask has no setting for it: the interval is the scheduler module's
    ``heartbeat_interval(n_workers)``, replaced here. False (nothing changed) if a Dask version
    has no such function."""
    import distributed.scheduler as scheduler
    dask_interval = getattr(scheduler, "heartbeat_interval", None)
    if not callable(dask_interval) or getattr(dask_interval, "auvtf", False):
        return bool(getattr(dask_interval, "auvtf", False))

    def interval(n: int) -> float:
        return max(seconds, dask_interval(n))

    interval.auvtf = True                                  # type: ignore[attr-defined]
    scheduler.heartbeat_interval = interval
    return True


def main(argv: Optional[Sequence[str]] = None) -> NoReturn:
    args = list(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    workers = int(args[0])
    import dask
    from distributed import LocalCluster
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    dask.config.set(QUIET_WORKERS)
    slow_heartbeats()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
    sys.stdout.write(json.dumps({"scheduler": cluster.scheduler_address, "pid": os.getpid()}) + "\n")
    sys.stdout.flush()
    try:
        while sys.stdin.buffer.read(1 << 16):
            pass
    finally:
        try:
            cluster.close(timeout=20)
        finally:
            os._exit(0)


if __name__ == "__main__":
    main()

"""Run a sweep serially or on ``dask.distributed``, writing each row as it finishes, resumable.

Every run is one task :func:`crane_pin.sweep.task.run_task` (which returns an ``error`` row instead
of raising, so a failing run never stops the others; a worker that dies is recorded the same way).
Runs whose id is already in the results file are skipped, so re-running an interrupted sweep
finishes it without duplicates. The default cluster is a :class:`distributed.LocalCluster` with
one single-threaded worker process per core, its scheduler and dashboard bound to loopback
(``127.0.0.1``, dashboard on a free port) unless ``dashboard_address`` says otherwise.

The local cluster polls less often than dask's defaults (:data:`LOCAL_CLUSTER_CONFIG`): an idle
2-worker cluster with the defaults burns ~1 CPU-second per 10 s (5 % of a 2-core machine), mostly
the worker's statistical profiler sampling every 10 ms, the 100 ms memory monitors and the 20 ms
event-loop ticks of every server; with these settings it burns ~0.3 s. The profile, the memory
limits and the dashboard all still work, at a coarser time resolution.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import time
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from crane_pin.children import die_with_parent
from crane_pin.exceptions import SweepError
from crane_pin.sweep.design import RUN_ID, SweepSpec
from crane_pin.sweep.progress import Progress
from crane_pin.sweep.results import ResultsFile
from crane_pin.sweep.task import ERROR, STATUS, WALL, MakeController, check_runs, run_task

#: Default dashboard address of a local cluster: loopback, any free port.
LOOPBACK_DASHBOARD = "127.0.0.1:0"
#: dask settings of a local cluster (see the module docstring): sweep runs last ~0.1-10 s, so
#: 100 ms profile samples and 0.5 s memory checks lose nothing a user of the dashboard needs.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.interval": "100ms",
    "distributed.worker.memory.monitor-interval": "500ms",
    "distributed.admin.tick.interval": "500ms",
}


def machine_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass
class SweepReport:
    """What :func:`run_sweep` did: ``total`` runs in the design, ``skipped`` (already in the
    file), ``ran`` now, of which ``failed``; ``wall_s`` [s] of the runs (cluster start-up
    excluded) and the dashboard link of the cluster used (None when serial)."""

    path: Path
    total: int
    skipped: int
    ran: int
    failed: int
    wall_s: float
    dashboard: str | None = None

    @property
    def throughput(self) -> float:
        """Runs per second [1/s]."""
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def complete(self) -> bool:
        return self.skipped + self.ran == self.total

    def __repr__(self) -> str:
        return (f"SweepReport({str(self.path)!r}, total={self.total}, skipped={self.skipped}, "
                f"ran={self.ran}, failed={self.failed}, {self.throughput:.2f} runs/s)")


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                dashboard_address: str = LOOPBACK_DASHBOARD) -> Iterator[Any]:
    """A ``distributed.Client`` of an existing scheduler (``tcp://HOST:PORT``) or of a new local
    cluster of ``workers`` processes (default: one per core), closed on exit."""
    import dask.config  # imported here: only dask runs need dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or machine_cores()
    if n < 1:
        raise SweepError(f"workers must be >= 1, got {n}")
    # one single-threaded process per worker: the step loop holds the GIL. The servers read the
    # intervals when they start (the nannies pass them on to the worker processes).
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=dashboard_address)
    with cluster, Client(cluster) as client:
        yield client


_SCHEDULER = re.compile(r"^[a-z][a-z0-9+]*://\[?[A-Za-z0-9_.:-]+\]?(:\d{1,5})?/?$")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9_.-]*):(\d{1,5})$")


def check_addresses(scheduler: str | None, dashboard_address: str) -> None:
    """``scheduler`` is ``PROTOCOL://HOST[:PORT]`` and ``dashboard_address`` ``HOST:PORT``
    (port 0-65535), checked before a cluster starts or a connection is tried."""
    if scheduler is not None and not _SCHEDULER.match(scheduler):
        raise SweepError(f"--scheduler {scheduler!r}: expected an address like "
                         "tcp://HOST:PORT")
    m = _HOST_PORT.match(dashboard_address or "")
    if m is None or int(m.group(2)) > 65535:
        raise SweepError(f"--dashboard {dashboard_address!r}: expected HOST:PORT with a port "
                         "from 0 to 65535 (0: any free port)")


class TaskProcess:
    """Runs sweep tasks one at a time in a child process, so a run that crashes the
    interpreter (a segfault in compiled code, the kernel's OOM killer) is recorded as a failed
    row and the sweep goes on in a new child, as a dask worker's death is. The child is forked
    where the platform allows, so it starts with this process's imports (no start-up per run)."""

    def __init__(self, make_controller: MakeController | None = None) -> None:
        import multiprocessing

        methods = multiprocessing.get_all_start_methods()
        self._mp = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self._make = make_controller
        self._proc: Any = None
        self._conn: Any = None

    def _start(self) -> None:
        parent, child = self._mp.Pipe()
        self._proc = self._mp.Process(target=_task_loop, args=(child, self._make, os.getpid()),
                                      daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent

    def run(self, params: dict[str, Any]) -> dict[str, Any]:
        """The row of one run (an ``error`` row if the child dies during it)."""
        if self._proc is None or not self._proc.is_alive():
            self._start()
        self._conn.send(params)
        while not self._conn.poll(0.2):
            if not self._proc.is_alive():
                break
        try:
            if self._conn.poll(0):
                return self._conn.recv()
        except (EOFError, OSError):
            pass
        self._proc.join(5)
        code = self._proc.exitcode
        self._proc = None
        why = (f"killed by signal {signal.Signals(-code).name}" if code is not None and code < 0
               else f"exit code {code}")
        return _error_row(params, SweepError(f"the run's process died ({why})"))

    def close(self) -> None:
        if self._proc is not None:
            with contextlib.suppress(OSError):
                self._conn.send(None)  # the child ends its loop
            self._proc.join(5)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
            self._conn.close()
            self._proc = None

    def __enter__(self) -> TaskProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _task_loop(conn: Any, make_controller: MakeController | None, parent: int) -> None:
    """Child of :class:`TaskProcess`: run the parameters it receives until the pipe closes."""
    die_with_parent(signal.SIGKILL, parent)  # a killed sweep leaves no run going on
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while True:
        try:
            params = conn.recv()
        except (EOFError, OSError):
            return
        if params is None:
            return
        conn.send(run_task(params, make_controller))


def _error_row(params: dict[str, Any], exc: BaseException) -> dict[str, Any]:
    return {**params, STATUS: "error", ERROR: f"{type(exc).__name__}: {exc}", WALL: float("nan")}


def pending_runs(runs: Sequence[dict[str, Any]], results: ResultsFile,
                 max_runs: int | None = None) -> list[dict[str, Any]]:
    """The runs not yet in ``results``, at most ``max_runs`` of them, in design order."""
    done = results.completed_ids
    todo = [r for r in runs if r[RUN_ID] not in done]
    return todo if max_runs is None else todo[:max_runs]


def run_sweep(sweep: SweepSpec | Sequence[dict[str, Any]], output: str | Path, *,
              serial: bool = False, scheduler: str | None = None, workers: int | None = None,
              max_runs: int | None = None, dashboard_address: str = LOOPBACK_DASHBOARD,
              progress: TextIO | None = sys.stderr, log: TextIO | None = sys.stderr,
              client: Any = None, make_controller: MakeController | None = None,
              controllers: Collection[str] | None = None) -> SweepReport:
    """Run every run of ``sweep`` not already in ``output`` and append its row.

    Parameters
    ----------
    sweep : SweepSpec or list of dict
        The design, or run parameter dicts that each hold a ``run_id``.
    output : str or Path
        Results CSV (created or resumed).
    serial : bool
        Run in this process, one after the other (no dask).
    scheduler : str, optional
        Address of an existing dask scheduler, ``tcp://HOST:PORT``.
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    max_runs : int, optional
        Stop after this many new runs (the rest is done by a later call).
    dashboard_address : str
        Where a local cluster serves its dashboard (default loopback, free port).
    progress, log : file, optional
        Streams of the progress bar and of the dashboard link (``None``: silent).
    client : distributed.Client, optional
        Use this client instead of creating a cluster.
    make_controller : callable, optional
        ``make_controller(name, crane, target, forecast=...)`` for runs with a controller, e.g.
        :func:`mpc.make_controller` (the physics core does not import :mod:`mpc`).
    controllers : collection of str, optional
        The names ``make_controller`` knows, checked with every other parameter before the
        first run (:func:`~crane_pin.sweep.task.check_runs`).
    """
    runs = sweep.runs() if isinstance(sweep, SweepSpec) else list(sweep)
    missing = [i for i, r in enumerate(runs) if RUN_ID not in r]
    if missing:
        raise SweepError(f"run {missing[0]} has no '{RUN_ID}'")
    if max_runs is not None and max_runs < 0:
        raise SweepError(f"max_runs must be >= 0, got {max_runs}")
    check_runs(runs, controllers)
    if not serial and client is None:
        check_addresses(scheduler, dashboard_address)
    with ResultsFile(output, warn=log) as results:
        return _run_pending(runs, results, serial, scheduler, workers, max_runs,
                            dashboard_address, progress, log, client, make_controller)


def _run_pending(runs: list[dict[str, Any]], results: ResultsFile, serial: bool,
                 scheduler: str | None, workers: int | None, max_runs: int | None,
                 dashboard_address: str, progress: TextIO | None, log: TextIO | None,
                 client: Any, make_controller: MakeController | None) -> SweepReport:
    todo = pending_runs(runs, results, max_runs)
    skipped = sum(r[RUN_ID] in results.completed_ids for r in runs)
    bar = Progress(len(todo), progress)
    report = SweepReport(results.path, len(runs), skipped, 0, 0, 0.0)
    if not todo:
        return report

    def begin() -> float:
        bar.start = time.perf_counter()  # the rate counts runs, not the cluster's start-up
        return bar.start

    def record(row: dict[str, Any]) -> None:
        results.append(row)
        ok = row.get(STATUS) == "ok"
        report.ran += 1
        report.failed += not ok
        bar.update(ok)

    start = begin()
    try:
        if serial:
            with TaskProcess(make_controller) as worker:
                for params in todo:
                    record(worker.run(params))
        elif client is not None:
            _run_on(client, todo, record, make_controller)
        else:
            with dask_client(scheduler, workers, dashboard_address) as own:
                report.dashboard = own.dashboard_link
                if log is not None:
                    log.write(f"dask dashboard: {report.dashboard}\n")
                    log.flush()
                start = begin()
                _run_on(own, todo, record, make_controller)
    finally:
        bar.close()
    report.wall_s = time.perf_counter() - start
    return report


def _run_on(client: Any, todo: list[dict[str, Any]], record: Any,
            make_controller: MakeController | None = None) -> None:
    """Submit every run, record rows in completion order; cancel what is left on interrupt."""
    from distributed import as_completed

    # the key is the run id: a run submitted twice (two clients on one scheduler) runs once
    futures = {client.submit(run_task, p, make_controller, key=f"run-{p[RUN_ID]}", pure=False): p
               for p in todo}
    try:
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as exc:  # noqa: BLE001 -- e.g. KilledWorker: record it, go on
                row = _error_row(futures[future], exc)
            record(row)
            future.release()
    finally:
        client.cancel(list(futures))

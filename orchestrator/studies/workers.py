"""Where the runs of a sweep are done: `run_point` (one point, its row returned to the sweep,
which stores it), a local process pool (`run_pool`), stoppable between steps; a
dask.distributed scheduler is `cluster.run_dask`.

Call order: `run_pool(todo, sweep, fmus, workers, report, stop)` -> True when every point ran,
False when `stop()` ended the sweep first; `report(overrides, row)` is called in the sweep's
process for each finished point (also "interrupted" ones, which are not stored).
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable

from ..analysis.evaluation import evaluate
from ..runs.drivers import run_scenario
from ..runs.outputs import jsonable, versions
from ..runs.systems import InputError
from ..scenario import Scenario, ScenarioError, load_run_scenario
from .shipping import file_digest

log = logging.getLogger(__name__)


class PoolError(ValueError):
    """A scheduler that cannot be used; the message says why."""


def run_point(base: str, driver: str, overrides: tuple[str, ...], fmus: dict | None,
              stop: Callable[[], bool] | None = None) -> dict:
    """One run of the grid (in a worker) from the base scenario's file: its row (status,
    statistics, error, wall time)."""
    return run_row(lambda: load_run_scenario(base, overrides)[0], driver, overrides, fmus, stop)


def run_row(make_scenario: Callable[[], Scenario], driver: str, overrides: tuple[str, ...],
            fmus: dict | None, stop: Callable[[], bool] | None = None) -> dict:
    """One run of the grid: the scenario `make_scenario()` gives, the driver, the statistics,
    as a row. A run stopped by `stop` is not a result: its row says "interrupted" (the sweep
    does not store it and a resumed sweep redoes it)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"overrides": list(overrides)}
    stop = stop or _worker_stop
    if stop():
        return {**row, "status": "interrupted", "error": "not started: the sweep was stopped"}
    try:
        scenario = make_scenario()
        outcome = run_scenario(scenario, driver,
                               {k: Path(v) for k, v in fmus.items()} if fmus else None,
                               stop=stop)
        if outcome.status == "interrupted":
            return {**row, "status": "interrupted", "error": outcome.error,
                    "wall_time_s": time.perf_counter() - t0}
        if outcome.status != "done":
            row.update(status="failed", error=outcome.error)
        else:
            metrics = evaluate(outcome.ts, scenario.evaluation_spans, scenario.cutoff_hz,
                               scenario.speed_m_s)
            row.update(status="ok", metrics=metrics)
        # what the row was made with: the software's versions, the driver's record (core
        # configuration or FMU parameters, vendor FMUs with their checksums), our FMUs'
        row["record"] = {**jsonable(outcome.record), "versions": versions(),
                         **({"fmus": {k: {"file": Path(v).name, "sha256": file_digest(Path(v))}
                                      for k, v in fmus.items()}} if fmus else {})}
    except (InputError, ScenarioError, ValueError) as exc:
        row.update(status="failed", error=str(exc))
    row["wall_time_s"] = time.perf_counter() - t0
    return row


# -- the pool's workers -------------------------------------------------------------------------
# A worker stops its run between two steps when the sweep is stopped (the shared event), when it
# gets SIGINT itself (a terminal's Ctrl-C signals the whole process group) or when the sweep's
# process is gone (killed: the worker is an orphan); an orphan then exits instead of waiting for
# work that will never come.
_WORKER = {"event": None, "parent": None, "signalled": False, "busy": False}
# Settings of a process that runs many runs, unless the environment has its own: the modal
# catenary's compiled kernels (catenary FMU's OCL_COSIM_NUMBA; on wherever numba is installed
# since they pay back their loading within one run, and kept explicit here: a worker's runs
# are the ones they pay most for, docs/sweeps.md) and a modal line's eigen-analysis on one
# thread (OCL_COSIM_THREADS: the workers fill the cores)
MANY_RUNS_ENV = {"OCL_COSIM_NUMBA": "1", "OCL_COSIM_THREADS": "1"}
WATCH_INTERVAL_S = 0.5  # how often a worker looks whether the sweep's process is still there


def _worker_stop() -> bool:
    w = _WORKER
    orphan = w["parent"] is not None and os.getppid() != w["parent"]
    return bool(w["signalled"] or orphan or (w["event"] is not None and w["event"].is_set()))


def many_runs_process() -> None:
    """This process runs many runs (a sweep's worker): MANY_RUNS_ENV where not set."""
    for key, value in MANY_RUNS_ENV.items():
        os.environ.setdefault(key, value)


def _init_worker(event) -> None:
    import signal
    import threading

    _WORKER.update(event=event, parent=os.getppid())
    many_runs_process()

    def on_signal(signum, frame):
        _WORKER["signalled"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    def watch():
        while True:
            time.sleep(WATCH_INTERVAL_S)
            if os.getppid() != _WORKER["parent"] and not _WORKER["busy"]:
                os._exit(0)

    threading.Thread(target=watch, daemon=True, name="ocl-sweep-watch").start()


def _pool_point(*args) -> dict:
    _WORKER["busy"] = True
    try:
        return run_point(*args)
    finally:
        _WORKER["busy"] = False
        if _WORKER["parent"] is not None and os.getppid() != _WORKER["parent"]:
            os._exit(0)  # the sweep is gone: nobody will take the result


POOL_RESTARTS = 5  # new pools after a worker process died with others beside it, per sweep


def run_pool(todo, sweep, fmus, workers, report, stop) -> bool:
    """The points on a local process pool; False when stopped before all were done.

    A worker process that dies (killed for memory, a crash in a vendor FMU's binary) breaks
    the pool and takes the points in flight with it: they are reported "lost" (not stored) and
    run again one at a time in a pool of their own, then a new pool takes the rest. A point
    whose worker dies while it runs alone is stored as failed with a message saying so
    (`--retry-failed` runs it again); its neighbours are not blamed."""
    n = workers or os.cpu_count() or 1
    left = [o for o, _ in todo]
    suspects: list[tuple] = []
    restarts = 0
    while left or suspects:
        if stop is not None and stop():
            return False
        alone = bool(suspects)
        batch = [suspects.pop(0)] if alone else left
        stopped, broken, unfinished = _pool_pass(batch, 1 if alone else n, sweep, fmus, report,
                                                 stop)
        if stopped:
            return False
        if broken is None:
            if not alone:
                left = []
            continue
        if alone:
            (o,) = batch
            report(o, {"overrides": list(o), "status": "failed",
                       "error": f"its worker process died while it ran alone ({broken}), and "
                                "before beside others: out of memory, or a crash in native code; "
                                "--retry-failed runs it again"})
            continue
        in_flight = unfinished[:n]  # the pool takes points in order: these were running
        for o in in_flight:
            report(o, {"overrides": list(o), "status": "lost",
                       "error": f"its worker process died ({broken}); it runs again alone"})
        suspects += in_flight
        left = unfinished[n:]
        restarts += 1
        log.warning("a worker process died; %d runs again alone, then a new pool for the %d left",
                    len(in_flight), len(left))
        if restarts > POOL_RESTARTS:
            raise PoolError(f"worker processes died {restarts} times ({broken}), each time "
                            "with others beside them: stopped; every finished run is stored, "
                            "the same command resumes")
    return True


def _pool_pass(points, workers, sweep, fmus, report, stop):
    """One pool over `points`: (stopped, the BrokenProcessPool that ended it or None, the
    points not finished, in order)."""
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    event = multiprocessing.get_context().Event()
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                               initargs=(event,))
    broken, stopped = None, False
    try:
        pending = {pool.submit(_pool_point, str(sweep.base), sweep.driver, o, fmus): o
                   for o in points}
        while pending and broken is None:
            done, _ = wait(pending, timeout=WATCH_INTERVAL_S, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    row = fut.result()
                except BrokenProcessPool as exc:
                    broken = exc
                    break
                report(pending.pop(fut), row)
            if broken is None and not stopped and stop is not None and stop():
                stopped = True
                event.set()  # the running points stop at their next step
                for fut in list(pending):
                    if fut.cancel():
                        pending.pop(fut)
    finally:
        event.set()
        pool.shutdown(wait=True, cancel_futures=True)
    unfinished = []
    for fut, o in pending.items():  # after a break: those that finished first still count
        if fut.done() and not fut.cancelled() and fut.exception() is None:
            report(o, fut.result())
        else:
            unfinished.append(o)
    return stopped, broken, unfinished


def check_reachable(address: str) -> None:
    """A SweepError at once when nothing listens at a tcp://HOST:PORT scheduler address (dask
    itself retries until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp" or not parts.hostname or not parts.port:
        raise PoolError(f"--scheduler {address}: expected tcp://HOST:PORT (e.g. "
                         "tcp://head-node:8786)")
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=10).close()
    except OSError as exc:
        raise PoolError(f"--scheduler {address}: cannot connect to a dask scheduler there "
                         f"({exc.strerror or exc}); start one with `dask scheduler` "
                         "(docs/sweeps.md)") from None



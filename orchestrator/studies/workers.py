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
from ..runs.systems import InputError
from ..scenario import Scenario, ScenarioError, load_run_scenario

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
WATCH_INTERVAL_S = 0.5  # how often a worker looks whether the sweep's process is still there


def _worker_stop() -> bool:
    w = _WORKER
    orphan = w["parent"] is not None and os.getppid() != w["parent"]
    return bool(w["signalled"] or orphan or (w["event"] is not None and w["event"].is_set()))


def _init_worker(event) -> None:
    import signal
    import threading

    _WORKER.update(event=event, parent=os.getppid())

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


def run_pool(todo, sweep, fmus, workers, report, stop) -> bool:
    """The points on a local process pool; False when stopped before all were done."""
    import multiprocessing

    context = multiprocessing.get_context()
    event = context.Event()
    pool = ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                               initializer=_init_worker, initargs=(event,))
    try:
        pending = {pool.submit(_pool_point, str(sweep.base), sweep.driver, o, fmus): o
                   for o, _ in todo}
        stopped = False
        while pending:
            done, _ = wait(pending, timeout=WATCH_INTERVAL_S, return_when=FIRST_COMPLETED)
            for fut in done:
                report(pending.pop(fut), fut.result())
            if not stopped and stop is not None and stop():
                stopped = True
                event.set()  # the running points stop at their next step
                for fut in list(pending):
                    if fut.cancel():
                        pending.pop(fut)
        return not stopped
    finally:
        event.set()
        pool.shutdown(wait=True, cancel_futures=True)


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



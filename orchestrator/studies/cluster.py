"""A sweep on a dask.distributed scheduler whose workers share no files with the client: each run
goes out as data (`shipping.ShippedRun`), the FMUs once per worker through a worker plugin
(`FmuFiles`: also a worker that joins or restarts later gets them), and each run's row comes
back to the client, which stores it (`sweep.run_sweep`). A run on a worker that dies is run
again elsewhere by the scheduler (dask's rule for the tasks of a lost worker); a run whose
task fails anyway (the scheduler gave up on it, a worker without the FMUs, a worker with other
ocl-cosim code than the client's: `code_digest`) is reported as "lost" and not stored, so the
same command runs it again.

Call order: `run_dask(todo, sweep, fmus, scheduler, report, stop, say)` -> True when every
point ran, False when `stop()` ended the sweep first or a point was lost; `report(overrides,
row)` as for the process pool (`workers.run_pool`).
"""

from __future__ import annotations

import hashlib
import logging
import time
import uuid
from pathlib import Path

from distributed import Client, Event, get_worker, wait as dask_wait
from distributed.diagnostics.plugin import WorkerPlugin

from .shipping import FmuSet, ShippedRun, ship_point, unpack
from .workers import (WATCH_INTERVAL_S, PoolError, check_reachable, many_runs_process,
                      run_row)

log = logging.getLogger(__name__)

STORE = "ocl-cosim-fmus"  # the FMUs, in each worker's local directory
SCRATCH = "ocl-cosim-lines"  # the runs' line definition files, idem
CONNECT_TIMEOUT_S = 30


class FmuFiles(WorkerPlugin):
    """The sweep's FMUs ({ref: bytes}) written into every worker's local directory, on every
    worker there is and on every one that joins or restarts later (a registered plugin is set
    up on each new worker by the scheduler)."""

    idempotent = True  # the same name is the same FMUs (the name is made from their hashes)

    def __init__(self, files: dict[str, bytes]):
        self.files = files

    def setup(self, worker) -> None:
        FmuSet.write(self.files, Path(worker.local_directory) / STORE)


class MissingFmus(RuntimeError):
    """A worker without the sweep's FMUs (its plugin did not run): the run is not a result."""


class OtherCode(RuntimeError):
    """A worker whose ocl-cosim is not the client's: its results would be another program's."""


PACKAGES = ("orchestrator", "catenary_fmu", "pantograph_fmu")  # installed side by side
_CODE: dict[str, str] = {}


def code_digest() -> str:
    """A hash of this installation's ocl-cosim sources (the three packages' .py and .toml
    files, read as files: nothing is imported), the same on the client and its workers when
    they run the same code."""
    if "digest" not in _CODE:
        root = Path(__file__).resolve().parents[2]
        h = hashlib.sha256()
        for package in PACKAGES:
            for path in sorted((root / package).rglob("*")):
                if path.suffix in (".py", ".toml") and "__pycache__" not in path.parts:
                    h.update(path.relative_to(root).as_posix().encode() + b"\0")
                    h.update(path.read_bytes() + b"\0")
        _CODE["digest"] = h.hexdigest()[:16]
    return _CODE["digest"]


class StopEvent:
    """The sweep's stop as a worker sees it: the named dask Event, looked at once per
    WATCH_INTERVAL_S at most (a run asks at every step)."""

    def __init__(self, name: str):
        self.event = Event(name)
        self.next_look = 0.0
        self.stopped = False

    def __call__(self) -> bool:
        now = time.monotonic()
        if not self.stopped and now >= self.next_look:
            self.next_look = now + WATCH_INTERVAL_S
            try:
                self.stopped = bool(self.event.is_set())
            except Exception:  # noqa: BLE001 - no scheduler: the worker goes with it
                pass
        return self.stopped


def run_shipped(shipped: ShippedRun, driver: str, ours: dict[str, str], code: str,
                stop_event: str) -> dict:
    """One point on a worker, from its data alone: its row. `code` is the client's
    `code_digest()`: a worker with other code runs nothing. The run stops at its next step
    once the dask Event named `stop_event` is set (the sweep was stopped)."""
    if code != code_digest():
        raise OtherCode(f"worker {get_worker().address} runs other ocl-cosim code than the "
                        f"client (sources {code_digest()}, the client's {code}): install the "
                        "client's version on it (docs/sweeps.md)")
    many_runs_process()
    local = Path(get_worker().local_directory)
    store = local / STORE
    refs = [*ours.values(), *shipped.vendor_fmus.values()]
    missing = [r for r in refs if not (store / r).is_file()]
    if missing:
        raise MissingFmus(f"worker {get_worker().address}: {', '.join(missing)} not in {store} "
                          "(the FMU plugin did not run on it)")
    fmus = {model: str(store / ref) for model, ref in ours.items()} or None
    return run_row(lambda: unpack(shipped, store, local / SCRATCH), driver, shipped.overrides,
                   fmus, stop=StopEvent(stop_event))


def run_dask(todo, sweep, fmus, scheduler, report, stop, say=log.info) -> bool:
    check_reachable(scheduler)
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise PoolError(f"--scheduler {scheduler}: cannot connect to a dask scheduler "
                        f"there ({exc}); start one with `dask scheduler` (docs/sweeps.md)"
                        ) from None
    try:
        fmu_set = FmuSet()
        shipped = [(o, ship_point(sweep.base, o, fmu_set)) for o, _ in todo]
        if fmus:
            fmu_set.add_ours({model: Path(p) for model, p in fmus.items()})
        if fmu_set.files:
            size = sum(map(len, fmu_set.files.values()))
            say(f"sending {len(fmu_set.files)} FMUs ({size / 1e6:.1f} MB) to the workers of "
                f"{scheduler}, and to every worker that joins later")
            client.register_plugin(FmuFiles(fmu_set.files),
                                   name=f"ocl-cosim-fmus-{fmu_set.digest()}")
        if not client.scheduler_info().get("workers"):
            say(f"no worker on {scheduler} yet: the runs wait for one (`dask worker "
                f"{scheduler}` on a machine with ocl-cosim installed, docs/sweeps.md)")
        code, stop_event = code_digest(), f"ocl-cosim-stop-{uuid.uuid4().hex}"
        pending = {client.submit(run_shipped, s, sweep.driver, fmu_set.ours, code, stop_event,
                                 pure=False): o for o, s in shipped}
        lost = 0
        while pending:
            try:
                done, _ = dask_wait(list(pending), timeout=WATCH_INTERVAL_S,
                                    return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in that time
                done = ()
            for fut in done:
                overrides = pending.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # the task itself failed: no result to store
                    lost += 1
                    row = {"overrides": list(overrides), "status": "lost",
                           "error": f"{type(exc).__name__}: {exc}"}
                fut.release()  # else a worker lost later would make the scheduler run it again
                report(overrides, row)
            del done
            if stop is not None and stop():
                Event(stop_event, client=client).set()  # the runs in flight stop at a step
                client.cancel(list(pending))
                return False
        return not lost
    finally:
        client.close()

"""`ocl-cosim sweep SWEEP.toml [--out DIR] [--workers N] [--scheduler ADDRESS]`: a grid of runs.

A sweep file names a base scenario and axes, each a scenario key (the `--set` syntax of `run`)
with a list of values; the grid is their product::

    [sweep]
    name = "presag-study"
    base = "../scenarios/seed-base-330.toml"   # relative to this file
    driver = "direct"                          # or "fmu" (default) or "in-process"
    [axes]
    "run.speed_km_h" = [200.0, 250.0, 300.0]
    "line.presag_per_mille" = [0.0, 0.2, 0.5]

Each run is stored in DIR/runs/<key>.json the moment it finishes (key: a hash of the base
scenario's text, the driver and the run's overrides), so a sweep that is killed and started
again skips every finished run and loses none. At the end DIR/results.csv and .parquet hold one
row per run (axes values, statistics of each pantograph, status, wall time). Runs go to a local
process pool (--workers, default the CPU count) or to a dask.distributed scheduler
(--scheduler tcp://HOST:8786; see docs/sweeps.md).

Call order: `load_sweep(path)` -> `Sweep` -> `run_sweep(sweep, out, workers)` -> table.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..analysis.evaluation import evaluate
from ..analysis.quantities import QUANTITIES
from ..problems import InputProblems
from ..runs.drivers import run_scenario
from ..runs.fmus import fmu_dir, prepare_fmus
from ..runs.systems import InputError
from ..scenario import ScenarioError, SetError, load_run_scenario

log = logging.getLogger(__name__)


class SweepError(InputProblems):
    """A sweep file (or option) that cannot run; the message says what and where."""

    kind = "sweep"

    def __init__(self, message: str):
        super().__init__("", [message])

    def format(self) -> str:
        return self.problems[0]


@dataclass(frozen=True)
class Sweep:
    name: str
    origin: str
    base: Path
    driver: str
    axes: tuple[tuple[str, tuple[Any, ...]], ...]

    def points(self) -> list[tuple[str, ...]]:
        """Every run of the grid as its list of `--set` overrides."""
        keys = [k for k, _ in self.axes]
        return [tuple(f"{k}={toml_value(v)}" for k, v in zip(keys, combo))
                for combo in itertools.product(*(vals for _, vals in self.axes))]

    def key(self, overrides: Sequence[str]) -> str:
        h = hashlib.sha256()
        h.update(self.base.read_bytes())
        h.update(self.driver.encode())
        for o in overrides:
            h.update(b"\0" + o.encode())
        return h.hexdigest()[:20]


def toml_value(value) -> str:
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def load_sweep(path: str | os.PathLike) -> Sweep:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: no such file") from None
    except (tomllib.TOMLDecodeError, OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: cannot be read as TOML: {exc}") from None
    problems = []
    for section in data:
        if section not in ("sweep", "axes"):
            problems.append(f"[{section}]: unknown section (expected sweep, axes)")
    meta = data.get("sweep", {})
    for key in meta:
        if key not in ("name", "base", "driver"):
            problems.append(f"sweep.{key}: unknown key (expected name, base, driver)")
    base = meta.get("base")
    base_path = None
    if not isinstance(base, str):
        problems.append("sweep.base: expected the path of the base scenario file")
    else:
        base_path = (path.parent / base).resolve()
        if not base_path.exists():
            problems.append(f"sweep.base: {base!r} does not exist (relative to {path.parent})")
    driver = meta.get("driver", "fmu")
    if driver not in ("fmu", "in-process", "direct"):
        problems.append(f"sweep.driver: expected fmu, in-process or direct, got {driver!r}")
    axes = []
    raw = data.get("axes", {})
    if not isinstance(raw, dict) or not raw:
        problems.append("[axes]: expected at least one \"scenario.key\" = [values]")
        raw = {}
    for key, values in raw.items():
        if not isinstance(values, list) or not values:
            problems.append(f"axes.\"{key}\": expected a non-empty list of values")
            continue
        axes.append((key, tuple(values)))
    if problems:
        raise SweepError(f"invalid sweep {path}:\n" + "\n".join(f"  - {p}" for p in problems))
    sweep = Sweep(name=str(meta.get("name", path.stem)), origin=str(path), base=base_path,
                  driver=driver, axes=tuple(axes))
    # every point must make a valid scenario: check them all before anything runs
    bad = []
    for overrides in sweep.points():
        try:
            load_run_scenario(base_path, overrides)
        except (ScenarioError, SetError) as exc:
            bad.append(f"{' '.join(overrides)}: {exc}")
    if bad:
        raise SweepError(f"invalid sweep {path}: {len(bad)} of {len(sweep.points())} runs are "
                         "not valid scenarios:\n" + "\n".join(f"  - {b}" for b in bad[:10]))
    return sweep


def run_point(base: str, driver: str, overrides: tuple[str, ...], fmus: dict | None,
              result_path: str) -> dict:
    """One run of the grid (in a worker): scenario, driver, statistics, stored at once."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"overrides": list(overrides)}
    try:
        scenario, _ = load_run_scenario(base, overrides)
        outcome = run_scenario(scenario, driver,
                               {k: Path(v) for k, v in fmus.items()} if fmus else None)
        if outcome.status != "done":
            row.update(status="failed", error=outcome.error)
        else:
            metrics = evaluate(outcome.ts, scenario.evaluation_spans, scenario.cutoff_hz,
                               scenario.speed_m_s)
            row.update(status="ok", metrics=metrics)
    except (InputError, ScenarioError, ValueError) as exc:
        row.update(status="failed", error=str(exc))
    row["wall_time_s"] = time.perf_counter() - t0
    tmp = Path(result_path).with_suffix(".tmp")
    tmp.write_text(json.dumps(row, default=float))
    tmp.replace(result_path)  # atomic: a killed sweep never leaves half a result
    return row


def run_sweep(sweep: Sweep, out: Path, workers: int | None = None, scheduler: str | None = None,
              say=log.info) -> list[dict]:
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    points = sweep.points()
    todo, rows = [], {}
    for overrides in points:
        path = runs_dir / f"{sweep.key(overrides)}.json"
        if path.exists():
            rows[overrides] = json.loads(path.read_text())
        else:
            todo.append((overrides, str(path)))
    say(f"sweep {sweep.name}: {len(points)} runs, {len(points) - len(todo)} already done, "
        f"{len(todo)} to run")
    fmus = None
    if todo and sweep.driver in ("fmu", "in-process"):
        n_pans = max(len(load_run_scenario(sweep.base, o)[0].pantographs) for o, _ in todo)
        fmus = {k: str(v) for k, v in prepare_fmus(fmu_dir(), n_pans,
                                                   say=say).items()}
    done = 0
    t0 = time.perf_counter()

    def report(overrides, row):
        nonlocal done
        done += 1
        rows[overrides] = row
        std = row.get("metrics", [{}])[0].get("std") if row.get("status") == "ok" else None
        elapsed = time.perf_counter() - t0
        eta = elapsed / done * (len(todo) - done)
        bar = "#" * int(20 * done / len(todo))
        say(f"  [{bar:<20}] {done}/{len(todo)} ({100 * done / len(todo):.0f} %, "
            f"{elapsed:.0f} s, about {eta:.0f} s to go) {' '.join(overrides)}: "
            + (f"std {std:.2f} N" if std is not None else row.get("error", "failed")))

    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--scheduler needs dask.distributed: pip install "
                             "'dask[distributed]'") from None
        _check_reachable(scheduler)
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect to a dask scheduler "
                             f"there ({exc}); start one with `dask scheduler` (docs/sweeps.md)"
                             ) from None
        try:
            futures = {client.submit(run_point, str(sweep.base), sweep.driver, o, fmus, p,
                                     pure=False): o for o, p in todo}
            from distributed import as_completed as dask_completed
            for fut in dask_completed(futures):
                report(futures[fut], fut.result())
        finally:
            client.close()
    elif todo:
        with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
            futures = {pool.submit(run_point, str(sweep.base), sweep.driver, o, fmus, p): o
                       for o, p in todo}
            for fut in as_completed(futures):
                report(futures[fut], fut.result())
    wall = time.perf_counter() - t0
    table = [rows[o] for o in points]
    write_table(sweep, table, out)
    say(f"sweep {sweep.name}: {len(todo)} runs in {wall:.1f} s; results in {out}")
    return table


def _check_reachable(address: str) -> None:
    """A SweepError at once when nothing listens at a tcp://HOST:PORT scheduler address (dask
    itself retries until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp" or not parts.hostname or not parts.port:
        raise SweepError(f"--scheduler {address}: expected tcp://HOST:PORT (e.g. "
                         "tcp://head-node:8786)")
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=10).close()
    except OSError as exc:
        raise SweepError(f"--scheduler {address}: cannot connect to a dask scheduler there "
                         f"({exc.strerror or exc}); start one with `dask scheduler` "
                         "(docs/sweeps.md)") from None


def write_table(sweep: Sweep, rows: list[dict], out: Path) -> None:
    import pandas as pd

    records = []
    keys = [k for k, _ in sweep.axes]
    for row in rows:
        rec: dict[str, Any] = {}
        for key, text in zip(keys, row["overrides"]):
            value = text.split("=", 1)[1]
            rec[key] = tomllib.loads(f"v = {value}")["v"]
        rec["status"] = row.get("status")
        for k, m in enumerate(row.get("metrics") or []):
            for q in QUANTITIES:
                rec[f"{q}_{k + 1}" if k else q] = m.get(q, math.nan)
        rec["error"] = row.get("error", "")
        rec["wall_time_s"] = row.get("wall_time_s")
        records.append(rec)
    frame = pd.DataFrame.from_records(records)
    frame.to_csv(out / "results.csv", index=False)
    frame.to_parquet(out / "results.parquet", index=False)

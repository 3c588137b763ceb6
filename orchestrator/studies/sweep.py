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

Each run is stored in DIR/runs/<key>.json by the sweep's process the moment its worker
returns it (key: a hash of the base scenario's text, the driver, the run's overrides and the
contents of its line files and vendor FMUs; a point that comes back twice is stored once), so a sweep that is killed and started
again skips every finished run and loses none. A run that is stopped (Ctrl-C, SIGTERM to the
sweep, its process killed) is not stored, so a resumed sweep redoes it; runs stored as failed
are redone with `--retry-failed`. Stopping the sweep's process ends its workers: at once when
it is signalled, after their current run when it is killed. At the end DIR/results.csv and .parquet hold one
row per run (axes values, statistics of each pantograph, status, wall time). Runs go to a local
process pool (--workers, default the CPU count) or to a dask.distributed scheduler
(--scheduler tcp://HOST:8786; its workers need no file of the client: `cluster.py`,
docs/sweeps.md).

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from ..analysis.quantities import QUANTITIES
from ..problems import InputProblem
from ..runs.fmus import fmu_dir, prepare_fmus
from ..scenario import ScenarioError, SetError, load_run_scenario
from ..scenario.checks import support_count
from .shipping import point_files
from .workers import PoolError, run_pool

log = logging.getLogger(__name__)


class SweepError(InputProblem):
    """A sweep file (or option) that cannot run; the message says what and where."""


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
        """The stored run's name: a hash of the base scenario's text, the driver, the overrides
        and the contents of the files the point reads besides (its line file and every file
        it extends, its vendor FMUs): editing a line file or replacing an FMU makes the
        points that use it new, never a stale result. (A point with none of them has the key
        it had before files were hashed.)"""
        h = hashlib.sha256()
        h.update(self.base.read_bytes())
        h.update(self.driver.encode())
        for o in overrides:
            h.update(b"\0" + o.encode())
        for name, digest in point_files(self.base, overrides):
            h.update(b"\0file\0" + name.encode() + b"\0" + digest.encode())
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


def run_sweep(sweep: Sweep, out: Path, workers: int | None = None, scheduler: str | None = None,
              say=log.info, stop: Callable[[], bool] | None = None,
              retry_failed: bool = False) -> list[dict]:
    """Every point of the grid not yet stored (with `retry_failed` also those stored as
    failed), stored as each finishes; the table of all points. When `stop()` becomes true the
    running points end at their next step and are not stored (a resumed sweep redoes them);
    the table then shows them as "not run"."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    points = sweep.points()
    todo, rows, retried = [], {}, 0
    for overrides in points:
        path = runs_dir / f"{sweep.key(overrides)}.json"
        row = _stored(path)
        if row is not None and not (retry_failed and row.get("status") != "ok"):
            rows[overrides] = row
        else:
            retried += row is not None
            todo.append((overrides, str(path)))
    say(f"sweep {sweep.name}: {len(points)} runs, {len(points) - len(todo)} already done, "
        f"{len(todo)} to run" + (f" ({retried} failed before, run again)" if retried else ""))
    fmus = None
    if todo and sweep.driver in ("fmu", "in-process"):
        scenarios = [load_run_scenario(sweep.base, o)[0] for o, _ in todo]
        fmus = {k: str(v) for k, v in prepare_fmus(
            fmu_dir(), max(len(sc.pantographs) for sc in scenarios), say=say,
            n_supports=max(support_count(sc) for sc in scenarios)).items()}
    done = 0
    paths = dict(todo)  # overrides -> where its row is stored
    stored: set[tuple[str, ...]] = set()
    t0 = time.perf_counter()

    def report(overrides, row):
        nonlocal done
        if row.get("status") in ("interrupted", "lost"):
            say(f"  {row['status']}, not stored: {' '.join(overrides)}"
                + (f" ({row['error']})" if row["status"] == "lost" else ""))
            return
        if overrides in stored:  # a point that came back twice is stored once
            log.warning("%s came back a second time; the first result is kept",
                        " ".join(overrides))
            return
        store_row(Path(paths[overrides]), row)
        stored.add(overrides)
        done += 1
        rows[overrides] = row
        std = row.get("metrics", [{}])[0].get("std") if row.get("status") == "ok" else None
        elapsed = time.perf_counter() - t0
        eta = elapsed / done * (len(todo) - done)
        bar = "#" * int(20 * done / len(todo))
        say(f"  [{bar:<20}] {done}/{len(todo)} ({100 * done / len(todo):.0f} %, "
            f"{elapsed:.0f} s, about {eta:.0f} s to go) {' '.join(overrides)}: "
            + (f"std {std:.2f} N" if std is not None else row.get("error", "failed")))

    complete = True
    try:
        if todo and scheduler:
            complete = _run_dask(todo, sweep, fmus, scheduler, report, stop, say)
        elif todo:
            complete = run_pool(todo, sweep, fmus, workers, report, stop)
    except PoolError as exc:
        raise SweepError(str(exc)) from None
    wall = time.perf_counter() - t0
    table = [rows.get(o, {"overrides": list(o), "status": "not run"}) for o in points]
    write_table(sweep, table, out)
    if complete:
        say(f"sweep {sweep.name}: {len(todo)} runs in {wall:.1f} s; results in {out}")
    else:
        say(f"sweep {sweep.name}: stopped after {done} of {len(todo)} runs ({wall:.1f} s); "
            f"what finished is stored in {out / 'runs'}: run the same command again to "
            "resume")
    return table


def _run_dask(todo, sweep, fmus, scheduler, report, stop, say) -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise PoolError("--scheduler needs dask.distributed: pip install "
                        "'ocl-cosim[cluster]' (or 'dask[distributed]')") from None
    from .cluster import run_dask

    return run_dask(todo, sweep, fmus, scheduler, report, stop, say)


def store_row(path: Path, row: dict) -> None:
    """A finished run's row at path, atomically: a killed sweep never leaves half a result."""
    tmp = path.with_suffix(".tmp")
    try:
        tmp.write_text(json.dumps(row, default=float))
        tmp.replace(path)
    except OSError as exc:
        raise SweepError(f"cannot store the run {' '.join(row['overrides'])} in {path}: "
                         f"{exc.strerror or exc}") from None


def _stored(path: Path) -> dict | None:
    """A stored run's row, None when there is none (or it cannot be read: it is redone)."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        log.warning("%s cannot be read; the run is done again", path)
        return None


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

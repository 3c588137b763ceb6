"""`ocl-cosim optimize SWEEP.toml [--out DIR] [--workers N]`: the pre-sag that minimises the
contact-force standard deviation for every case of a sweep (seed Sec. 4).

The sweep file's axes (say speed and tension class) make the cases; the pre-sag axis, if the
file has one, is the coarse grid (a sweep file runs as it is), or an `[optimize]` table gives
the grid and the tolerance::

    [optimize]
    grid_per_mille = [0.0, 0.25, 0.5, 0.75, 1.0]   # coarse grid, run first (in parallel)
    tolerance_per_mille = 0.02                     # Brent's method stops here

Each case: the coarse grid, then a bounded scalar minimisation (Brent, scipy's
minimize_scalar) between the grid neighbours of the best grid point. Every run is a sweep run,
stored at once under DIR/runs and reused (a second optimisation, or a sweep over the same
points, recomputes nothing). Writes DIR/optimum.csv (case, best pre-sag, its std, the grid's).
"""

from __future__ import annotations

import json
import logging
import math
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from .sweep import Sweep, SweepError, load_sweep, store_row, toml_value
from .workers import many_runs_process, run_point

log = logging.getLogger(__name__)

PRESAG = "line.presag_per_mille"


def _std(sweep: Sweep, runs: Path, case: tuple[str, ...], presag: float) -> float:
    overrides = case + (f"{PRESAG}={toml_value(float(presag))}",)
    path = runs / f"{sweep.key(overrides)}.json"
    if path.exists():
        row = json.loads(path.read_text())
    else:
        row = run_point(str(sweep.base), sweep.driver, overrides, None)
        if row.get("status") != "interrupted":
            store_row(path, row)
    if row.get("status") != "ok":
        return math.inf
    return float(row["metrics"][0]["std"])


def optimise_case(sweep: Sweep, runs: Path, case: tuple[str, ...], grid: list[float],
                  tol: float) -> dict:
    from scipy.optimize import minimize_scalar

    stds = [_std(sweep, runs, case, p) for p in grid]
    i = min(range(len(grid)), key=stds.__getitem__)
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best_p, best_s = grid[i], stds[i]
    if hi > lo:
        res = minimize_scalar(lambda p: _std(sweep, runs, case, round(p, 6)), bounds=(lo, hi),
                              method="bounded", options={"xatol": tol, "maxiter": 12})
        if res.fun < best_s:
            best_p, best_s = float(round(res.x, 6)), float(res.fun)
    return {"case": list(case), "best_presag_per_mille": best_p, "best_std_N": best_s,
            "grid_per_mille": grid, "grid_std_N": stds}


def _read_settings(path: Path) -> tuple[list[float], float]:
    """The coarse grid (optimize.grid_per_mille, else the sweep's own pre-sag axis, else
    0..1 per mille by 0.25) and Brent's tolerance."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    opt = data.get("optimize", {})
    axis = data.get("axes", {}).get(PRESAG)
    if axis is not None and "grid_per_mille" in opt:
        raise SweepError(f"{path}: the pre-sag grid is given twice (axes.\"{PRESAG}\" and "
                         "optimize.grid_per_mille): keep one")
    grid = opt.get("grid_per_mille", axis if axis is not None else [0.0, 0.25, 0.5, 0.75, 1.0])
    if isinstance(grid, list) and all(isinstance(g, (int, float)) for g in grid):
        grid = sorted(grid)
    tol = opt.get("tolerance_per_mille", 0.02)
    if (not isinstance(grid, list) or len(grid) < 2
            or not all(isinstance(g, (int, float)) and not isinstance(g, bool) for g in grid)
            or sorted(grid) != grid):
        raise SweepError(f"{path}: optimize.grid_per_mille: expected an increasing list of at "
                         f"least two pre-sags, got {grid!r}")
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise SweepError(f"{path}: optimize.tolerance_per_mille: expected a positive number, "
                         f"got {tol!r}")
    return [float(g) for g in grid], float(tol)


def run_optimize(path: Path, out: Path, workers: int | None, say=log.info) -> list[dict]:
    text = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    stripped = {k: v for k, v in text.items() if k != "optimize"}
    grid, tol = _read_settings(Path(path))
    stripped.get("axes", {}).pop(PRESAG, None)  # the pre-sag axis is the coarse grid
    if stripped.get("sweep", {}).get("driver", "fmu") != "direct":
        raise SweepError(f"{path}: sweep.driver: optimize runs the models in-process; set "
                         "driver = \"direct\"")
    tmp = out / "sweep.toml"
    out.mkdir(parents=True, exist_ok=True)
    base = (Path(path).parent / stripped["sweep"]["base"]).resolve()
    stripped["sweep"]["base"] = str(base)
    stripped.setdefault("axes", {})
    axes = dict(stripped["axes"])
    axes[PRESAG] = grid  # validates the grid points as scenarios too
    lines = ["[sweep]"] + [f"{k} = {toml_value(v)}" for k, v in stripped["sweep"].items()]
    lines += ["[axes]"] + [f"{json.dumps(k)} = [{', '.join(toml_value(x) for x in v)}]"
                           for k, v in axes.items()]
    tmp.write_text("\n".join(lines) + "\n")
    sweep = load_sweep(tmp)
    runs = out / "runs"
    runs.mkdir(exist_ok=True)
    case_axes = Sweep(sweep.name, sweep.origin, sweep.base, sweep.driver,
                      tuple(a for a in sweep.axes if a[0] != PRESAG))
    cases = case_axes.points() if case_axes.axes else [()]
    say(f"optimize {sweep.name}: {len(cases)} cases, grid {grid} per mille")
    results: list[dict | None] = [None] * len(cases)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, initializer=many_runs_process) as pool:
        futures = {pool.submit(optimise_case, sweep, runs, case, grid, tol): i
                   for i, case in enumerate(cases)}
        for n, fut in enumerate(as_completed(futures), 1):
            r = results[futures[fut]] = fut.result()
            elapsed = time.perf_counter() - t0
            say(f"  [{n}/{len(cases)}, {elapsed:.0f} s, about "
                f"{elapsed / n * (len(cases) - n):.0f} s to go] {' '.join(r['case']) or '(base)'}"
                f": best pre-sag {r['best_presag_per_mille']:.3f} per mille, std "
                f"{r['best_std_N']:.2f} N")
    import pandas as pd
    rows = []
    for r in results:
        row = {text.split("=", 1)[0]: tomllib.loads(f"v = {text.split('=', 1)[1]}")["v"]
               for text in r["case"]}
        row.update(best_presag_per_mille=r["best_presag_per_mille"], best_std_N=r["best_std_N"])
        row.update({f"std_at_{g:g}": s for g, s in zip(r["grid_per_mille"], r["grid_std_N"])})
        rows.append(row)
    pd.DataFrame(rows).to_csv(out / "optimum.csv", index=False)
    return results

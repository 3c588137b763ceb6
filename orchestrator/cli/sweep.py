"""`ocl-cosim sweep SWEEP.toml [--out DIR] [--workers N] [--scheduler ADDRESS]`: a grid of runs
(`studies/sweep.py`)."""

from __future__ import annotations

from pathlib import Path

from ..studies.sweep import SweepError, load_sweep, run_sweep
from .progress import error, say
from .signals import StopRequest


def register(sub) -> None:
    p = sub.add_parser("sweep", help="a grid of runs in parallel, resumable, one result table",
                       description="Run every combination of a sweep file's axes (scenario "
                                   "keys) on its base scenario, in parallel; each run is stored "
                                   "as it finishes, so the same command resumes an interrupted "
                                   "sweep; one result table (docs/sweeps.md).")
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (docs/sweeps.md)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="results folder (default results/sweep-NAME)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the number of CPUs)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a dask.distributed scheduler to run on instead (tcp://host:8786)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the points stored as failed (finished points are kept; "
                        "interrupted ones are always run again)")
    p.set_defaults(handler=main)


def main(args) -> int:
    if args.workers is not None and args.workers < 1:
        error(f"--workers: expected at least 1, got {args.workers}")
        return 2
    try:
        sweep = load_sweep(args.sweep)
    except SweepError as exc:
        error(str(exc))
        return 2
    out = Path(args.out or f"results/sweep-{sweep.name}")
    with StopRequest() as stop:
        try:
            rows = run_sweep(sweep, out, args.workers, args.scheduler, say=say, stop=stop,
                             retry_failed=args.retry_failed)
        except SweepError as exc:
            error(str(exc))
            return 2
    if stop():
        n_done = sum(r.get("status") not in ("not run",) for r in rows)
        error(f"interrupted ({stop.signal}): {n_done} of {len(rows)} runs stored in "
              f"{out / 'runs'}; the same command resumes")
        return 130
    failed = [r for r in rows if r.get("status") != "ok"]
    print(f"{len(rows) - len(failed)} of {len(rows)} runs ok; table: {out / 'results.csv'}")
    return 0 if not failed else 1

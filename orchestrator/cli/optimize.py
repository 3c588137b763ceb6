"""`ocl-cosim optimize SWEEP.toml [--out DIR] [--workers N]`: the pre-sag that minimises the
contact-force standard deviation per case (`studies/optimize.py`)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..studies.optimize import run_optimize
from ..studies.sweep import SweepError
from .progress import error, say


def register(sub) -> None:
    p = sub.add_parser("optimize", help="the pre-sag minimising the contact-force std per case",
                       description="Find, for every case of a sweep file (the combinations of "
                                   "its axes other than the pre-sag), the contact-wire pre-sag "
                                   "that minimises the contact-force standard deviation: a "
                                   "coarse grid (the file's pre-sag axis or [optimize] "
                                   "grid_per_mille), then a bounded search between its best "
                                   "neighbours. Runs are stored and reused (docs/sweeps.md).")
    p.add_argument("sweep", metavar="SWEEP.toml",
                   help="sweep file: the cases as axes; the pre-sag grid as its "
                        "line.presag_per_mille axis or an [optimize] table")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="results folder: runs/ and optimum.csv (default results/optimize-NAME)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="cases optimised in parallel (default: the number of CPUs)")
    p.set_defaults(handler=main)


def main(args) -> int:
    path = Path(args.sweep)
    if not path.exists():
        error(f"{path}: no such file")
        return 2
    try:
        name = tomllib.loads(path.read_text()).get("sweep", {}).get("name", path.stem)
        out = Path(args.out or f"results/optimize-{name}")
        results = run_optimize(path, out, args.workers, say=say)
    except (SweepError, tomllib.TOMLDecodeError, KeyError) as exc:
        error(str(exc))
        return 2
    print(f"{len(results)} cases optimised; table: {out / 'optimum.csv'}")
    return 0

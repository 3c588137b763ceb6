"""`ocl-cosim optimize SWEEP.toml [--out DIR] [--workers N]`: the pre-sag that minimises the
contact-force standard deviation per case (`studies/optimize.py`)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..studies import optimize as optimize_study
from ..studies.optimize import run_optimize
from ..studies.sweep import SweepError
from .progress import error, say


def register(sub) -> None:
    p = sub.add_parser("optimize", help="the pre-sag minimising the contact-force std per case",
                       description=optimize_study.__doc__.split("\n\n")[0])
    p.add_argument("sweep", help="sweep file with the cases as axes and an [optimize] table")
    p.add_argument("--out", default=None, metavar="DIR")
    p.add_argument("--workers", type=int, default=None, metavar="N")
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

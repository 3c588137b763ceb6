"""`ocl-cosim build-fmus [--out DIR] [--slots K] [--supports S]`: Catenary.fmu and Pantograph.fmu
(`build/fmus.py` builds them)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..build.fmus import FmuBuildError, build_fmus


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build-fmus", help="build Catenary.fmu and Pantograph.fmu",
        description="Build Catenary.fmu and Pantograph.fmu (FMI 2.0 co-simulation, pythonfmu). "
                    "The importing machine needs Python 3 with numpy and scipy (docs/fmus.md).")
    p.add_argument("--out", type=Path, default=Path("fmus"), metavar="DIR",
                   help="where the FMUs go (default fmus/)")
    p.add_argument("--slots", type=int, default=2, metavar="K",
                   help="pantograph slots of Catenary.fmu (default 2)")
    p.add_argument("--supports", type=int, default=32, metavar="S",
                   help="support (steady-arm uplift) channels of Catenary.fmu (default 32)")
    p.set_defaults(handler=_main)


def _main(args) -> int:
    bad = [f"--{name} {value}: expected a whole number of at least {low}"
           for name, value, low in (("slots", args.slots, 1), ("supports", args.supports, 1))
           if value < low]
    if bad:
        for b in bad:
            print(f"error: build-fmus {b}", file=sys.stderr)
        return 2  # a usage error, as everywhere else
    try:
        paths = build_fmus(args.out, slots=args.slots, supports=args.supports)
    except FmuBuildError as exc:
        print(f"build-fmus: {exc}", file=sys.stderr)
        return 1
    for model, path in paths.items():
        print(f"{model}: {path}")
    return 0

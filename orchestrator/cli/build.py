"""`ocl-cosim build-fmus [--out DIR] [--slots K] [--supports S] [--events E]`: Catenary.fmu,
Pantograph.fmu and Train.fmu (`build/fmus.py` builds them)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..build.fmus import DEFAULT_EVENTS, FmuBuildError, build_fmus


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build-fmus", help="build Catenary.fmu, Pantograph.fmu and Train.fmu",
        description="Build Catenary.fmu, Pantograph.fmu and Train.fmu (the train's kinematics) "
                    "(FMI 2.0 co-simulation, pythonfmu). "
                    "The importing machine needs Python 3 with numpy and scipy (docs/fmus.md).")
    p.add_argument("--out", type=Path, default=Path("fmus"), metavar="DIR",
                   help="where the FMUs go (default fmus/)")
    p.add_argument("--slots", type=int, default=2, metavar="K",
                   help="pantograph slots of Catenary.fmu and Train.fmu (default 2)")
    p.add_argument("--supports", type=int, default=32, metavar="S",
                   help="support (steady-arm uplift) channels of Catenary.fmu (default 32)")
    p.add_argument("--events", type=int, default=DEFAULT_EVENTS, metavar="E",
                   help=f"speed-event slots of Train.fmu (default {DEFAULT_EVENTS})")
    p.set_defaults(handler=_main)


def _main(args) -> int:
    bad = [f"--{name} {value}: expected a whole number of at least {low}"
           for name, value, low in (("slots", args.slots, 1), ("supports", args.supports, 1),
                                    ("events", args.events, 0))
           if value < low]
    if bad:
        for b in bad:
            print(f"error: build-fmus {b}", file=sys.stderr)
        return 2  # a usage error, as everywhere else
    try:
        paths = build_fmus(args.out, slots=args.slots, supports=args.supports,
                           events=args.events)
    except FmuBuildError as exc:
        print(f"build-fmus: {exc}", file=sys.stderr)
        return 1
    for model, path in paths.items():
        print(f"{model}: {path}")
    return 0

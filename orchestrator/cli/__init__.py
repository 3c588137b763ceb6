"""The `ocl-cosim` command line: argument parsing, printing and progress (the only layer that
prints). One module per command: build, run, sweep, optimize, validate (seed), inspect, export.

Sub-commands come from two places: the orchestrator's own (registered below as they are built)
and the `ocl_cosim.commands` entry points of the installed distribution, through which the model
packages contribute theirs (e.g. `statics` from catenary_fmu) without the orchestrator importing
them. Each registration function takes the argparse sub-parsers object and sets a `handler`
returning the exit code.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import entry_points

from .. import __version__
from . import build, export, inspect, optimize, run, sweep, validate
from .progress import show_model_notes

BUILT_IN = (build.register, run.register, sweep.register, optimize.register,
            validate.register, inspect.register, export.register)

ENTRY_POINT_GROUP = "ocl_cosim.commands"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ocl-cosim",
        description="Pantograph / overhead contact line co-simulation (FMI 2.0 FMUs; vendor FMUs in FMI 2.0 or 3.0).")
    parser.add_argument("--version", action="version", version=f"ocl-cosim {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in BUILT_IN:
        register(sub)
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            register = ep.load()
        except Exception as exc:  # a broken plug-in must not take the whole command down
            logging.getLogger(__name__).warning("command %s could not be loaded: %s", ep.name, exc)
            continue
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=(logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)],
                        format="%(levelname)s %(name)s: %(message)s")
    show_model_notes()
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def console_main() -> int:
    """The `ocl-cosim` executable: `main`, then an exit without the interpreter's final garbage
    collections. They walk every object the run left (numpy, scipy, matplotlib, pandas, the
    FMUs' modules: ~180,000 after an EN 50318 run) several times and took 0.4-0.5 s of a 6 s
    command; `gc.freeze()` moves the objects out of their reach (finalisers, atexit handlers
    and the files' flushing are unchanged). Not in `main`, which tests call in-process."""
    import gc

    from ..runs.clock import mark_command_start, process_started

    mark_command_start(process_started())
    code = main()
    sys.stdout.flush()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(console_main())

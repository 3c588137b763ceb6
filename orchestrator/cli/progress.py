"""Progress on the terminal (stderr): a percentage that rewrites itself on a terminal, every
quarter otherwise (logs, pipes)."""

from __future__ import annotations

import logging
import sys

# the models' notes on long set-up work: the name is their contract (catenary_fmu/cache.py),
# written out here because the orchestrator does not import the model packages
NOTES_LOGGER = "ocl_cosim.progress"


def progress_printer(label: str):
    tty = sys.stderr.isatty()
    state = {"last": -1}

    def show(fraction: float) -> None:
        pct = int(fraction * 100)
        if tty:
            print(f"\r  {label}: {pct:3d} %", end="" if pct < 100 else "\n", file=sys.stderr,
                  flush=True)
        elif pct // 25 != state["last"]:
            state["last"] = pct // 25
            print(f"  {label}: {pct} %", file=sys.stderr, flush=True)
    return show


def say(*args, **kwargs) -> None:
    """A note for the user, on stderr."""
    print(*args, **{**kwargs, "file": sys.stderr}, flush=True)


def error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr, flush=True)


class _Notes(logging.Handler):
    """The models' notes (NOTES_LOGGER) on stderr as they come, indented like the progress; the
    stream looked up at each note (tests replace sys.stderr)."""

    ocl_notes = True

    def emit(self, record: logging.LogRecord) -> None:
        try:
            print(f"  {record.getMessage()}", file=sys.stderr, flush=True)
        except Exception:  # noqa: BLE001 - logging's own way of reporting a broken handler
            self.handleError(record)


def show_model_notes() -> None:
    """Print the models' notes on long set-up work (the eigen-analysis of a new line, a few
    seconds to minutes) while it runs, whatever the -v level; once per process."""
    notes = logging.getLogger(NOTES_LOGGER)
    if not any(getattr(h, "ocl_notes", False) for h in notes.handlers):
        notes.addHandler(_Notes())
    notes.setLevel(logging.INFO)
    notes.propagate = False  # not again through the root logger's handler (-v)

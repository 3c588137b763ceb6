"""Progress on the terminal (stderr): a percentage that rewrites itself on a terminal, every
quarter otherwise (logs, pipes)."""

from __future__ import annotations

import sys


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

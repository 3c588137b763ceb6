"""When the command started: the whole command's wall time in run.json counts from the process's
start (interpreter, imports, scenario check), not from the run's, so that what a user waits for
is what is reported."""

from __future__ import annotations

import os
import time

_IMPORTED = time.perf_counter()  # the fallback where the process's age cannot be read
_COMMAND: dict[str, float] = {}  # the command's start, when the process is the command


def process_age_s() -> float | None:
    """Seconds since this process started (Linux: /proc/self/stat's start time against
    /proc/uptime, 10 ms resolution); None where that cannot be read."""
    try:
        with open("/proc/self/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()  # after "(comm)": field 3 onwards
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK"))  # field 22
    except (OSError, ValueError, IndexError, AttributeError):
        return None


PLAUSIBLE_START_S = 30.0  # a command's process is at most this much older than its import here


def process_started() -> float:
    """The process's start on the `time.perf_counter()` clock; where /proc is missing, or its
    start time is not plausible (a clock of another time namespace: older than this module's
    import by more than PLAUSIBLE_START_S), when this module was imported (after the
    interpreter's start and the first imports)."""
    now = time.perf_counter()
    age = process_age_s()
    if age is None or age > now - _IMPORTED + PLAUSIBLE_START_S:
        return _IMPORTED
    return now - age


def mark_command_start(t: float) -> None:
    """The process is one command (the `ocl-cosim` executable), started at t (perf_counter)."""
    _COMMAND["started"] = t


def command_started() -> float:
    """When the command began: its process's start where `mark_command_start` said so, else
    now (a command called in a running Python process: tests, scripts)."""
    return _COMMAND.get("started", time.perf_counter())

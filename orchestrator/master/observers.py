"""Observers: they see each tick after the step that made it and change nothing (libcosim's
`observer`). `Recorder` fills a `TimeSeries` with the tick's named quantities and any further
FMU variables by name; `ProgressObserver` reports the fraction done.

Call order: `started(tick)` once after the static start (tick 0) -> `step_complete(i, tick)`
after each step i-1 -> i -> `finished()`.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .tick import Tick
from .timeseries import TimeSeries


class Recorder:
    """Records every tick into a TimeSeries of `n_ticks` samples; `extras` are (column, getter)
    pairs of further variables, read at every tick."""

    def __init__(self, n_ticks: int, n_pantographs: int, support_x_m, time_step_s: float,
                 info: dict, extras: Sequence[tuple[str, Callable[[], float]]] = ()):
        self.series = TimeSeries.allocate(n_ticks, n_pantographs, support_x_m, time_step_s, info)
        self.extras = list(extras)
        self.series.extra = {name: np.full(n_ticks, np.nan) for name, _ in self.extras}
        self.ticks = 0  # how many ticks are recorded

    def started(self, tick: Tick) -> None:
        self.step_complete(0, tick)

    def step_complete(self, i: int, tick: Tick) -> None:
        ts = self.series
        ts.x_m[i] = tick.x_m
        ts.contact_force_N[i] = tick.contact_force_N
        ts.wire_height_m[i] = tick.wire_height_m
        ts.head_height_m[i] = tick.head_height_m
        ts.support_uplift_m[i] = tick.support_uplift_m
        for name, get in self.extras:
            ts.extra[name][i] = get()
        self.ticks = i + 1

    def finished(self) -> None:
        pass

    def partial(self) -> TimeSeries:
        """What is recorded so far (after a failure or an interruption)."""
        return self.series.truncated(self.ticks)


class ProgressObserver:
    """Calls `callback(fraction)` every 2 % of `total` ticks and once at the end."""

    def __init__(self, callback: Callable[[float], None], total: int):
        self.callback, self.total, self.next = callback, total, 0.0

    def started(self, tick: Tick) -> None:
        pass

    def step_complete(self, i: int, tick: Tick) -> None:
        if i / self.total >= self.next:
            self.callback(i / self.total)
            self.next += 0.02

    def finished(self) -> None:
        self.callback(1.0)

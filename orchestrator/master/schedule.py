"""Train kinematics and scenario events (the master's manipulators), on the integer clock.

A scenario's `[[event]]` tables change the run at a given time:

    [[event]]
    time_s = 1.0
    speed_km_h = 250.0        # the train's speed from time_s on ...
    ramp_s = 0.5              # ... reached linearly over ramp_s (default 0: a step)

    [[event]]
    time_s = 1.5
    uplift_change_N = 20.0    # the static uplift F0 changes by this much (from F0 as set) ...
    pantograph = 1            # ... of this pantograph (1-based; default: every pantograph)
    ramp_s = 0.0

Times are snapped to the clock's ticks (`time_s / time_step_s` rounded); `Schedule` then gives
per tick the leading pantograph's position and per step the speed and each pantograph's uplift
change, all as arrays computed before the run starts, so a master only indexes them.

Kinematics (`kinematics.py`, the one implementation, which Train.fmu runs too): the speed is piecewise linear in time between the events' breakpoints; each step
moves the train by its mean speed (the speed at mid-step: exact for piecewise-linear speed with
breakpoints on ticks) times the step, and that mean speed is what the models are told for the
step. A step change at tick e acts from the step that starts at e; uplift changes likewise. The run ends
at the first tick at which the leading pantograph reaches `end_m`. Without speed events the
positions are start + v i h exactly, as before events existed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..scenario.events import SpeedEvent, UpliftEvent
from .kinematics import lead_positions, ramp_values


class ScheduleError(ValueError):
    pass


@dataclass(frozen=True)
class Schedule:
    """Per tick i = 0..T-1: `lead_x_m[i]`; per step i -> i+1 (i = 0..T-2): `step_speed_m_s[i]`
    and `uplift_change_N[i, k]`. `applied` lists the events as they act (snapped times)."""

    lead_x_m: np.ndarray
    step_speed_m_s: np.ndarray
    uplift_change_N: np.ndarray
    applied: tuple[dict, ...]

    @property
    def n_ticks(self) -> int:
        return int(self.lead_x_m.size)

    @property
    def start_speed_m_s(self) -> float:
        return float(self.step_speed_m_s[0]) if self.step_speed_m_s.size else 0.0

    def positions(self, offsets) -> np.ndarray:
        """(T, P) positions of pantographs `offsets` metres behind the leading one."""
        return self.lead_x_m[:, None] - np.asarray(offsets, float)[None, :]


def build_schedule(start_m: float, end_m: float | None, speed_m_s: float, time_step_s: float,
                   n_pantographs: int, events: Sequence[SpeedEvent | UpliftEvent] = (),
                   max_ticks: int = 50_000_000, end_time_s: float | None = None) -> Schedule:
    """The run ends where the leading pantograph reaches `end_m`, or with `end_time_s` (then
    `end_m` is None) at the tick nearest to that time."""
    dt = float(time_step_s)
    if end_time_s is not None:
        n_steps = int(round(end_time_s / dt))
        if n_steps < 1:
            raise ScheduleError(f"end_time_s ({end_time_s:g}) must be at least one time step "
                                f"({dt:g} s)")
        if n_steps > max_ticks:
            raise ScheduleError(f"the run would take more than {max_ticks} steps of {dt:g} s")
    speed_events = sorted((e for e in events if isinstance(e, SpeedEvent)),
                          key=lambda e: e.time_s)
    uplift_events = sorted((e for e in events if isinstance(e, UpliftEvent)),
                           key=lambda e: e.time_s)
    for e in uplift_events:  # before any work
        bad = [k + 1 for k in (e.pantographs or ()) if k >= n_pantographs]
        if bad:
            raise ScheduleError(f"uplift event at {e.time_s:g} s: no pantograph "
                                f"{', '.join(map(str, bad))} (the train has {n_pantographs})")
    tick = lambda t: int(round(t / dt))  # noqa: E731
    applied = []
    if not speed_events:
        if end_time_s is None:
            n_steps = int(round((end_m - start_m) / (speed_m_s * dt)))
        if n_steps < 1:
            raise ScheduleError(f"end_m ({end_m:g}) must lie beyond start_m ({start_m:g})")
        lead, step_speed = lead_positions(start_m, speed_m_s, dt, n_steps)
    else:
        spec = [(tick(e.time_s), tick(e.ramp_s), e.speed_m_s) for e in speed_events]
        # the slowest speed bounds the duration: ticks enough to reach end_m at that speed
        slowest = min([speed_m_s] + [e.speed_m_s for e in speed_events])
        if not slowest > 0:
            raise ScheduleError("speed events: every speed must be > 0 (the train must reach "
                                "end_m)")
        last_event = max(a + b for a, b, _ in spec)
        bound = (n_steps if end_time_s is not None else
                 last_event + int(math.ceil((end_m - start_m) / (slowest * dt))) + 2)
        if bound > max_ticks:
            raise ScheduleError(f"the run would take more than {max_ticks} steps of "
                                f"{dt:g} s; check the speeds and end_m")
        lead_all, mean = lead_positions(start_m, speed_m_s, dt, bound, spec)
        if end_time_s is None:
            reached = np.nonzero(lead_all >= end_m - 1e-9 * max(1.0, abs(end_m)))[0]
            n_steps = int(reached[0])
        if n_steps < 1:
            raise ScheduleError(f"end_m ({end_m:g}) must lie beyond start_m ({start_m:g})")
        lead, step_speed = lead_all[:n_steps + 1], mean[:n_steps]
        for e, (a, b, _) in zip(speed_events, spec):
            applied.append({"time_s": a * dt, "speed_km_h": e.speed_m_s * 3.6,
                            "ramp_s": b * dt, "in_run": a < n_steps})
    change = np.zeros((n_steps, n_pantographs))
    for k in range(n_pantographs):
        spec = [(tick(e.time_s), tick(e.ramp_s), e.change_N) for e in uplift_events
                if e.pantographs is None or k in e.pantographs]
        if spec:
            change[:, k] = ramp_values(np.arange(n_steps) + 0.5, 0.0, spec)
    for e in uplift_events:
        a = tick(e.time_s)
        applied.append({"time_s": a * dt, "uplift_change_N": e.change_N,
                        "pantographs": ("all" if e.pantographs is None
                                        else [k + 1 for k in e.pantographs]),
                        "ramp_s": tick(e.ramp_s) * dt, "in_run": a < n_steps})
    return Schedule(lead, step_speed, change, tuple(applied))


def schedule_of(scenario) -> Schedule:
    """The schedule of a parsed `scenario.Scenario`: its kinematics, end and events."""
    return build_schedule(scenario.start_m, scenario.end_m, scenario.speed_m_s,
                          scenario.time_step_s, len(scenario.pantographs), scenario.events,
                          end_time_s=scenario.end_time_s)

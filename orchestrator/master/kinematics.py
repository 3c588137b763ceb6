"""The train's kinematics on the integer clock: one implementation for the orchestrator's schedule
(`schedule.py`) and for Train.fmu, whose slave runs a verbatim copy of this file.

Self-contained on purpose: numpy only, no import of the orchestrator (`build/fmus.py` copies this
file into Train.fmu's resources as `ocl_train_kinematics.py`, and hashes it into the build
record, so a change here makes Train.fmu stale).

Speed events are (tick, ramp ticks, speed) triples on the clock of step `dt`: the speed is
piecewise linear in time between the breakpoints; each step moves the train by its mean speed
(the speed at mid-step: exact for piecewise-linear speed with breakpoints on ticks) times the
step, and that mean speed is what the models are told for the step. Without speed events the
leading position at tick i is start + v i dt exactly.

Call order: `ramp_values(times, initial, events)` (a piecewise-linear signal), `step_speeds(n,
speed, events)` (the mean speed of steps 0..n-1), `lead_positions(start, speed, dt, n, events)`
(the leading pantograph's position at ticks 0..n and the step speeds).
"""

from __future__ import annotations

import numpy as np


def ramp_values(times, initial: float, events) -> np.ndarray:
    """A piecewise-linear signal at `times` (in ticks; mid-step times give each step's mean
    when the breakpoints are on ticks): `initial`, then each event (tick, ramp ticks, value) in
    turn: from its tick the signal goes linearly, over the ramp, from the value it had there to
    the event's value."""
    times = np.asarray(times, float)
    pieces = []  # (tick, ramp, start value, value)

    def at(t, upto):
        out = np.full(np.shape(t), float(initial))
        for e, r, v0, v in pieces[:upto]:
            frac = np.clip((t - e) / r, 0.0, 1.0) if r > 0 else 1.0
            out = np.where(t >= e, v0 + frac * (v - v0), out)
        return out

    for e, r, v in events:
        pieces.append((e, r, float(at(np.array(float(e)), len(pieces))), float(v)))
    return at(times, len(pieces))


def step_speeds(n_steps: int, speed_m_s: float, speed_events=()) -> np.ndarray:
    """The mean speed of steps 0..n_steps-1 (the speed at mid-step)."""
    if not speed_events:
        return np.full(int(n_steps), float(speed_m_s))
    return ramp_values(np.arange(int(n_steps)) + 0.5, speed_m_s, speed_events)


def lead_positions(start_m: float, speed_m_s: float, dt: float, n_steps: int,
                   speed_events=()) -> tuple[np.ndarray, np.ndarray]:
    """(positions at ticks 0..n_steps, mean speeds of steps 0..n_steps-1) of the leading
    pantograph. The positions are start + v i dt without speed events, else the running sum of
    the steps' mean speeds times dt (a prefix of a longer run's arrays is the shorter run's)."""
    n = int(n_steps)
    if not speed_events:
        return (start_m + speed_m_s * (np.arange(n + 1) * dt),
                np.full(n, float(speed_m_s)))
    mean = step_speeds(n, speed_m_s, speed_events)
    return start_m + np.concatenate(([0.0], np.cumsum(mean * dt))), mean

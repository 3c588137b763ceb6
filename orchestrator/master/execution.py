"""One run of a coupled system on the integer clock (libcosim's `execution`).

The execution owns the clock (tick i is at t = i h, an integer count, never an accumulated
float), the static start, the manipulators (the scenario's uplift events, set before each step;
speed events are in the schedule's kinematics), the algorithm's step, the observers after each
step (the recorder first), progress, and what is kept when a step fails or the run is stopped.

Call order: `Execution(scenario, system[, algorithm])` (checks before anything runs: the
schedule, the recorded names, the manipulators' inputs, the algorithm) -> `run(progress, stop)`
-> `TimeSeries`; a failing step raises `CouplingError` and a stop between steps `Interrupted`,
each with the time series recorded so far (`partial`).
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from ..scenario.events import SpeedEvent, UpliftEvent
from .choice import choose_algorithm
from .observers import ProgressObserver, Recorder
from .schedule import schedule_of
from .timeseries import TimeSeries


class CouplingError(RuntimeError):
    """A step could not be taken (a model misbehaves); keeps what was recorded (`partial`)."""

    def __init__(self, message: str, partial: TimeSeries | None = None):
        super().__init__(message)
        self.partial = partial


class Interrupted(RuntimeError):
    """The run was stopped between two steps (Ctrl-C, SIGTERM); keeps what was recorded."""

    def __init__(self, message: str, partial: TimeSeries | None = None):
        super().__init__(message)
        self.partial = partial


class Execution:
    def __init__(self, scenario, system, algorithm=None, schedule=None):
        """`system`: an `fmu_system.FmuSystem` or a `monolithic.CoreSystem`; `algorithm`:
        chosen from the scenario's `run.algorithm` when None; `schedule`: the scenario's."""
        self.scenario, self.system = scenario, system
        self.schedule = schedule if schedule is not None else schedule_of(scenario)
        self.offsets = np.array([p.get("offset_m", 0.0) for p in scenario.pantographs], float)
        self.algorithm = (algorithm if algorithm is not None
                          else choose_algorithm(system, scenario.algorithm))
        self.extras = system.observables(scenario.record)
        wanted: set[int] = set()
        for e in scenario.events:
            if isinstance(e, UpliftEvent):
                wanted |= (set(range(system.n_pantographs)) if e.pantographs is None
                           else set(e.pantographs))
        system.check_uplift_inputs(sorted(wanted))
        system.check_speed_events(any(isinstance(e, SpeedEvent) for e in scenario.events))
        self.manipulated = sorted(wanted)

    def run(self, progress: Callable[[float], None] | None = None,
            stop: Callable[[], bool] | None = None) -> TimeSeries:
        sched, dt = self.schedule, self.scenario.time_step_s
        positions = sched.positions(self.offsets)  # (T, P), from the integer clock
        T = sched.n_ticks
        tick = self.system.static_start(positions[0], sched.start_speed_m_s, dt)
        self.algorithm.start(tick)
        info = {"time_step_s": dt, "speed_m_s": sched.start_speed_m_s,
                "master": self.algorithm.name, "master_reason": self.algorithm.reason,
                **self.system.info()}
        if sched.applied:
            info["events"] = list(sched.applied)
        recorder = Recorder(T, self.system.n_pantographs, self.system.support_x_m, dt, info,
                            self.extras)
        observers = [recorder] + ([ProgressObserver(progress, T)] if progress else [])
        for obs in observers:
            obs.started(tick)
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(1, T):
            if stop is not None and stop():
                raise Interrupted(f"stopped at t = {(i - 1) * dt:.4f} s", recorder.partial())
            if self.manipulated:  # the manipulators: the scenario's uplift changes
                change = sched.uplift_change_N[i - 1]
                for k in self.manipulated:
                    self.system.set_uplift_change(k, change[k])
            try:
                tick = self.algorithm.do_step((i - 1) * dt, dt, positions[i - 1], positions[i],
                                              float(sched.step_speed_m_s[i - 1]))
            except Exception as exc:  # keep what was recorded
                raise CouplingError(f"step to t = {i * dt:.4f} s (x = {positions[i][0]:.2f} m) "
                                    f"failed: {exc}", recorder.partial()) from exc
            for obs in observers:
                obs.step_complete(i, tick)
        info["wall_time_s"] = time.perf_counter() - t0
        info["cpu_time_s"] = time.process_time() - c0  # this process's CPU (a shared machine)
        info.update(self.algorithm.summary(T - 1))
        for obs in observers:
            obs.finished()
        return recorder.series

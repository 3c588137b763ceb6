"""The interface of a master algorithm: how one macro step of the coupled system is taken.

Call order (by `execution.Execution`): `Algorithm(system)` (tells the system which outputs it
needs) -> `start(tick)` after the static start -> `do_step(t, dt, x0, x1, speed)` per step,
returning the `Tick` at the step's end -> `summary(n_steps)` for the run record. An algorithm
owns the coupling state it carries between steps (forces, slopes, Jacobians); the system owns
the slaves (or model cores), the clock is the execution's.

`FmuAlgorithm` is the common part of the algorithms over an `fmu_system.FmuSystem`: the step's
end values become the next step's start values, and a non-finite output is an error.
"""

from __future__ import annotations

import math

import numpy as np

from .tick import Tick


class Algorithm:
    name: str = ""
    reason: str = "asked for"  # why this algorithm runs (set by `choice.choose_algorithm`)

    def start(self, tick: Tick) -> None:
        raise NotImplementedError

    def do_step(self, t: float, dt: float, x0: np.ndarray, x1: np.ndarray,
                speed: float) -> Tick:
        raise NotImplementedError

    def summary(self, n_steps: int) -> dict:
        return {}


class FmuAlgorithm(Algorithm):
    """An algorithm over an FmuSystem. Subclasses give `advance(t, dt, x0, speed)` -> (end
    forces, the catenary's end answer); the start values of the step are `self.f` (forces),
    `self.f_prev` (the step before's) and `self.answer` / `self.prev` (the catenary's)."""

    predicted = False  # whether the catenary's step prediction is read

    def __init__(self, system):
        self.system = system
        system.read_prediction(self.predicted)

    def start(self, tick: Tick) -> None:
        self.f = self.f_prev = np.asarray(tick.contact_force_N, float)
        self.answer = self.prev = self.system.catenary_answer()

    def do_step(self, t, dt, x0, x1, speed) -> Tick:
        f1, answer = self.advance(t, dt, x0, speed)
        self.prev, self.f_prev, self.answer = self.answer, self.f, answer
        if not math.isfinite(answer.total + sum(f1.tolist())):  # floats: a few us less
            raise self.system.non_finite(t + dt, answer, f1)
        self.f = f1
        return Tick(x1, f1, answer.wire_height, answer.wire_velocity, self.system.heads,
                    answer.support_uplift)

    def advance(self, t, dt, x0, speed):
        raise NotImplementedError

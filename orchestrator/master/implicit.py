"""Implicit coupling with rollback, for FMUs that can roll back but whose catenary does not
predict its step.

Per step, every FMU is rolled back and re-stepped until the pantographs' end forces are the
forces the catenary was stepped with (`coupling.solve_interface_forces`: Newton with an
interface Jacobian by finite differences, then Broyden updates carried between steps). The
catenary gets the force ramped from the start force to the trial end force; each pantograph the
wire height ramped to the catenary's answer (with `wire_height_rate`), or held at the answer
when it has no such input. Needs canGetAndSetFMUstate of every FMU, not the prediction outputs.
"""

from __future__ import annotations

import numpy as np

from ..slaves.base import SlaveError
from .algorithm import FmuAlgorithm
from .coupling import ContactSolveError, solve_interface_forces


class Implicit(FmuAlgorithm):
    name = "implicit"

    def __init__(self, system):
        super().__init__(system)
        self.A = None  # the interface Jacobian, carried between steps
        self.evaluations = 0

    def advance(self, t, dt, x0, speed):
        sys_, P = self.system, self.system.n_pantographs
        f0, w0, wv0 = self.f, self.answer.wire_height, self.answer.wire_velocity
        cat_state = sys_.cat.get_state()
        pan_states = [p.get_state() for p in sys_.pans]
        result = {}

        def evaluate(f1):
            if evaluate.calls:
                sys_.cat.set_state(cat_state)
                for k, p in enumerate(sys_.pans):
                    p.set_state(pan_states[k])
            evaluate.calls += 1
            out = sys_.step_catenary(t, dt, x0, speed, f0, (f1 - f0) / dt)
            w1 = out.wire_height
            F = np.empty(P)
            for k, p in enumerate(sys_.pans):
                if sys_.rated[k]:
                    p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
                               [w0[k], wv0[k], speed, (w1[k] - w0[k]) / dt])
                else:
                    p.set_real(["wire_height", "wire_velocity", "speed"],
                               [w1[k], out.wire_velocity[k], speed])
                p.do_step(t, dt)
                F[k], sys_.heads[k] = p.get_real(["contact_force", "head_height"])
            if not np.all(np.isfinite(F)) or not np.all(np.isfinite(out.values)):
                raise sys_.non_finite(t + dt, out, F)
            result["answer"] = out
            return F

        evaluate.calls = 0
        guess = f0 + (f0 - self.f_prev)  # linear extrapolation of the force history
        try:
            f1, self.A, calls = solve_interface_forces(evaluate, guess, self.A)
        except ContactSolveError as exc:
            raise SlaveError(f"at t = {t:.4f} s: {exc}", "master") from None
        finally:
            for state, slave in ((cat_state, sys_.cat), *zip(pan_states, sys_.pans)):
                slave.free_state(state)
        self.evaluations += calls
        return f1, result["answer"]

    def summary(self, n_steps: int) -> dict:
        return {"implicit_evaluations_per_step": self.evaluations / max(n_steps, 1)}

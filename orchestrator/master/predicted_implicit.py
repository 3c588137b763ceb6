"""Predicted-implicit coupling: the catenary predicts its step, so each step is solved
monolithically, with no splitting error (the direct driver's coupling carried through FMI).

Per macro step h (equal to the catenary's prediction step):
1. the catenary's answer at the step start includes its prediction of the step,
   w_end = w_free + G f_end (outputs `pantograph_k.wire_height_free`, `pantograph_k.compliance_j`);
2. the pantographs' end-of-step contact forces solve f = P(w_free + G f): pantographs that take
   the prediction (`wire_height_free`, `wire_compliance`) solve it inside their own step; the
   others by trial steps (state saved and restored; Newton with secant slopes,
   `coupling.solve_contact_forces`), the last trial, at the converged force, kept;
3. the catenary steps with the start force and the rate (f_end - f) / h, so that it takes exactly
   the predicted step (one back-substitution inside the FMU).
"""

from __future__ import annotations

import numpy as np

from ..slaves.base import SlaveError
from .algorithm import FmuAlgorithm
from .coupling import ContactSolveError, solve_contact_forces


class PredictedImplicit(FmuAlgorithm):
    name = "predicted-implicit"
    predicted = True

    def __init__(self, system):
        super().__init__(system)
        self.slope = np.zeros(system.n_pantographs)  # dP/dw, Newton's first guess next step
        self._pan_io = self._pan_out = None

    def advance(self, t, dt, x0, speed):
        sys_ = self.system
        if sys_.compliant:
            f1 = self._solve_in_pantographs(t, dt, speed)
        else:
            f1 = self._solve_by_trials(t, dt, speed)
            sys_.read_heads()
        return f1, sys_.step_catenary(t, dt, x0, speed, self.f, (f1 - self.f) / dt)

    def _solve_by_trials(self, t, dt, speed):
        a, pans, P = self.answer, self.system.pans, self.system.n_pantographs
        w0, wv0, w_free, G = a.wire_height, a.wire_velocity, a.wire_height_free, a.compliance
        saved = [p.get_state() for p in pans]

        def trial(f):
            w1 = w_free + G @ f
            out = np.empty(P)
            for k, p in enumerate(pans):
                if trial.calls:
                    p.set_state(saved[k])
                p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
                           [w0[k], wv0[k], speed, (w1[k] - w0[k]) / dt])
                p.do_step(t, dt)
                out[k] = p.get_real(["contact_force"])[0]
            trial.calls += 1
            return out

        trial.calls = 0
        try:
            f, _, self.slope = solve_contact_forces(trial, self.f, G, self.slope)
            return f
        except ContactSolveError as exc:
            raise SlaveError(f"at t = {t:.4f} s: {exc}", "pantograph") from None
        finally:
            for k, p in enumerate(pans):
                p.free_state(saved[k])

    def _solve_in_pantographs(self, t, dt, speed):
        """Pantograph FMUs that take the wire's prediction solve the contact themselves in one
        step: the coupling is implicit with no trial steps. The other pantographs' share of G
        (small: 1 ms of wave travel) enters with their last force."""
        a, sys_, f0 = self.answer, self.system, self.f
        G = a.compliance
        if self._pan_io is None:
            self._pan_io = [p.fast(["wire_height", "wire_velocity", "speed", "wire_height_free",
                                    "wire_compliance"])[0] for p in sys_.pans]
            self._pan_out = [p.fast(["contact_force", "head_height"])[1] for p in sys_.pans]
        f = np.empty(sys_.n_pantographs)
        for k, p in enumerate(sys_.pans):
            cross = float(G[k] @ f0) - G[k, k] * f0[k] if sys_.n_pantographs > 1 else 0.0
            try:
                self._pan_io[k]([a.wire_height[k], a.wire_velocity[k], speed,
                                 a.wire_height_free[k] + cross, G[k, k]])
                p.raw_step(t, dt)
                f[k], sys_.heads[k] = self._pan_out[k]()
            except Exception as exc:
                raise p.error(f"step at t = {t:.6f} s", exc) from None
        return f

"""Explicit master algorithms: each FMU steps once per macro step, on inputs from the step start.

- Jacobi: every FMU gets the others' outputs of the step start, held over the step;
- Gauss-Seidel: the catenary first (the pantographs' start forces held), then the pantographs on
  the wire as it is at the step end (held);
- extrapolation: Jacobi with the inputs' slopes of the last step (the force's rate into the
  catenary, the wire height's rate into the pantographs that take one; a pantograph without a
  rate input gets the wire height extrapolated to the step's end, held: its end-of-step contact
  force, the one the catenary gets, then sees the wire where it will be, as the implicit scheme
  does for such pantographs).

They need nothing of the FMUs but doStep (no prediction, no rollback) and hold stiff inputs
constant, which is their error (docs/coupling.md, FMI_NOTES.md). Predicted-explicit (below)
needs the catenary's prediction and nothing of the pantographs.
"""

from __future__ import annotations

import numpy as np

from .algorithm import FmuAlgorithm


class Jacobi(FmuAlgorithm):
    name = "jacobi"
    extrapolate = False

    def advance(self, t, dt, x0, speed):
        sys_, a, P = self.system, self.answer, self.system.n_pantographs
        if self.extrapolate:
            w_rate = (a.wire_height - self.prev.wire_height) / dt
            rate = (self.f - self.f_prev) / dt
            w = np.where(sys_.rated, a.wire_height, a.wire_height + dt * w_rate)
        else:
            w_rate = rate = np.zeros(P)
            w = a.wire_height
        f1 = sys_.step_pantographs(t, dt, w, a.wire_velocity, w_rate, speed)
        return f1, sys_.step_catenary(t, dt, x0, speed, self.f, rate)


class Extrapolation(Jacobi):
    name = "extrapolation"
    extrapolate = True



class GaussSeidel(FmuAlgorithm):
    name = "gauss-seidel"

    def advance(self, t, dt, x0, speed):
        sys_, P = self.system, self.system.n_pantographs
        end = sys_.step_catenary(t, dt, x0, speed, self.f, np.zeros(P))
        f1 = sys_.step_pantographs(t, dt, end.wire_height, end.wire_velocity, np.zeros(P),
                                   speed)
        return f1, end


class PredictedExplicit(FmuAlgorithm):
    """For pantographs that can neither roll back nor take the catenary's prediction: each
    pantograph steps once on the wire the catenary predicts at the step's end under the
    extrapolated force, w_end = w_free + G (2 f - f_prev) (ramped from the step start when it
    takes a wire rate, held at w_end when it does not), and the catenary then steps with the
    force ramped to the pantographs' own end forces, so it carries exactly the force the
    pantographs made (the prediction's error is only the force extrapolation's)."""

    name = "predicted-explicit"
    predicted = True

    def advance(self, t, dt, x0, speed):
        sys_, a = self.system, self.answer
        w_end = a.wire_height_free + a.compliance @ (2.0 * self.f - self.f_prev)
        w = np.where(sys_.rated, a.wire_height, w_end)
        f1 = sys_.step_pantographs(t, dt, w, a.wire_velocity, (w_end - a.wire_height) / dt,
                                   speed)
        return f1, sys_.step_catenary(t, dt, x0, speed, self.f, (f1 - self.f) / dt)

"""Explicit master algorithms: each FMU steps once per macro step, on inputs from the step start.

- Jacobi: every FMU gets the others' outputs of the step start, held over the step;
- Gauss-Seidel: the catenary first (the pantographs' start forces held), then the pantographs on
  the wire as it is at the step end (held);
- extrapolation: Jacobi with the inputs' slopes of the last step (the force's rate into the
  catenary, the wire height's rate into the pantographs that take one).

They need nothing of the FMUs but doStep (no prediction, no rollback) and hold stiff inputs
constant, which is their error (docs/coupling.md, FMI_NOTES.md).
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
        else:
            w_rate = rate = np.zeros(P)
        f1 = sys_.step_pantographs(t, dt, a.wire_height, a.wire_velocity, w_rate, speed)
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

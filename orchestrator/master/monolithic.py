"""The monolithic in-process coupling: the catenary and pantograph model cores stepped together,
no FMI. It is the reference the co-simulation algorithms are measured against.

`CoreSystem(catenary, pantographs)` holds the cores (found by name through `slaves.cores`; the
orchestrator never imports the model packages) and makes their static start; `Monolithic` steps
them: within each step the catenary predicts its response to the end-of-step contact forces,
w = w_free + G f (an affine map, exact for its piecewise-linear step), the pantographs'
end-of-step forces are found from f = P(w_free + G f) by Newton's method on trial steps of the
pantographs (state saved and restored; a single pantograph whose core has `step_against` solves
the same equation inside its own step), and both then take the step with that force; when a
dropper changes state the catenary updates its guess and the step is redone. The result is the
coupled solution of the two integrators with no splitting error.

Call order (by `execution.Execution`): `CoreSystem(...)` -> `Monolithic(system)` ->
`static_start` -> `start(tick)` -> `do_step(...)` per step.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .algorithm import Algorithm
from .coupling import solve_contact_forces
from .tick import Tick

STATIC_PASSES = 50  # fixed point between the pantographs' statics and the wire's
DROPPER_PASSES = 8  # redone steps while the droppers' states settle


class CoreSystem:
    """The model cores as a coupled system (CatenaryCore / PantographCore protocols of
    `slaves.cores`)."""

    def __init__(self, catenary, pantographs: Sequence):
        self.catenary, self.pantographs = catenary, list(pantographs)
        self.n_pantographs = len(self.pantographs)
        self.support_x_m = np.asarray(catenary.info["support_x_m"], float)

    def static_start(self, x, speed: float, time_step_s: float) -> Tick:
        """Pantographs in equilibrium against the statically deflected wire; the pantographs
        give F0 (+ F_aero) at the line's nominal contact-wire height."""
        cat, pans = self.catenary, self.pantographs
        working = float(cat.info["contact_wire_height_m"])
        f = np.zeros(len(pans))
        for _ in range(STATIC_PASSES):
            cat.initialize(x, f)
            w = cat.wire_height(x)
            for k, p in enumerate(pans):
                p.initialize(float(w[k]), speed, working_height=working)
            f_new = np.array([p.contact_force for p in pans])
            if np.max(np.abs(f_new - f)) < 1e-9:
                break
            f = f_new
        cat.initialize(x, f)
        w = cat.wire_height(x)
        for k, p in enumerate(pans):
            p.initialize(float(w[k]), speed, working_height=working)
        f = np.array([p.contact_force for p in pans])
        return Tick(np.asarray(x, float), f, np.asarray(w, float),
                    np.asarray(cat.wire_velocity(x), float), self.head_heights(),
                    np.asarray(cat.support_uplift(), float))

    def head_heights(self) -> np.ndarray:
        return np.array([p.head_height for p in self.pantographs], float)

    def info(self) -> dict:
        return {"catenary": self.catenary.info,
                "static_start": {"method": "fixed point of the cores' statics"}}

    def check_speed_events(self, has_speed_events: bool) -> None:
        pass  # the built-in pantograph core takes the speed at every step

    def observables(self, names):
        if names:
            raise ValueError("output.record names FMU variables; the direct driver has no FMUs: "
                             "use --driver fmu or in-process")
        return []

    def check_uplift_inputs(self, pantographs) -> None:
        pass  # the built-in pantograph core takes uplift changes

    def set_uplift_change(self, k: int, value: float) -> None:
        self.pantographs[k].uplift_change = float(value)

    def close(self) -> None:
        pass


class Monolithic(Algorithm):
    name = "monolithic, in-process"
    reason = ("the model cores are stepped together in one process: each step is solved "
              "exactly (the reference)")

    def __init__(self, system: CoreSystem):
        self.system = system

    def start(self, tick: Tick) -> None:
        self.f, self.w, self.wv = tick.contact_force_N, tick.wire_height_m, tick.wire_velocity_m_s
        self.slope = np.zeros(self.system.n_pantographs)  # dP/dw, Newton's first guess
        # one pantograph whose core solves the contact against the catenary's prediction in
        # its own step (PantographCore.step_against: Newton, the second trial as the first's
        # affine update): the same root as the trial steps below, for a third of their cost
        pans = self.system.pantographs
        self._against = getattr(pans[0], "step_against", None) if len(pans) == 1 else None

    def do_step(self, t, dt, x0, x1, speed) -> Tick:
        cat, pans = self.system.catenary, self.system.pantographs
        f0, w0, wv0 = self.f, self.w, self.wv
        saved = [p.get_state() for p in pans]
        against = self._against
        for attempt in range(DROPPER_PASSES):
            pred = cat.predict(dt, x1, f0, x0)
            if against is not None:  # one pantograph that solves its contact in its step
                if attempt:
                    pans[0].set_state(saved[0])
                against(dt, float(w0[0]), float(wv0[0]), speed, float(pred.w_free[0]),
                        float(pred.G[0, 0]))
                f = np.array([pans[0].contact_force])
            else:
                def trial(f):
                    w1 = pred.w_free + pred.G @ f
                    wv1 = pred.v_free + pred.H @ f
                    out = np.empty(len(pans))
                    for k, p in enumerate(pans):
                        p.set_state(saved[k])
                        p.step(dt, float(w0[k]), float(wv0[k]), speed, float(w1[k]),
                               float(wv1[k]))
                        out[k] = p.contact_force
                    return out

                f, _, self.slope = solve_contact_forces(trial, f0, pred.G, self.slope)
            if cat.commit(pred, f, force=attempt == DROPPER_PASSES - 1):
                self.f = f
                self.w = pred.w_free + pred.G @ f
                self.wv = pred.v_free + pred.H @ f
                return Tick(np.asarray(x1, float), f, self.w, self.wv,
                            self.system.head_heights(),
                            np.asarray(cat.support_uplift(), float))
            # a dropper changed state: the catenary updated its guess; redo the step
        raise RuntimeError("dropper states did not settle")

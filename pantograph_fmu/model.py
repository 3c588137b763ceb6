"""Lumped pantograph in penalty contact with a wire: the model core an FMU slave wraps.

What this module owns: `system_matrices` (mass, damping and stiffness of the chain of
reference/pantographs.toml), `LumpedPantograph` (the time-stepping model and its state) and
`PantographState` (an immutable snapshot for rollback). It knows nothing of FMI.

Call order: ``LumpedPantograph(params)`` -> ``initialize(wire_height, speed)`` -> ``step(...)``
repeatedly, reading the output properties after each step; ``get_state()`` / ``set_state()`` at any
point after `initialize`. Calling `initialize` again starts over.

Coordinates. The displacements z_i (head first, upward positive) are measured from a reference
configuration in which the head touches the wire without penetration and the springs between the
masses are unstrained; `initialize` fixes that reference at the given wire height, i.e. the lumped
model is linearised about the working height. Absolute head height = reference height + z_1.

Equations (reference/pantographs.toml, seed Eq. (11)):
    M z'' + C z' + K z = (F0 + P) e_low + F_aero(v) e_aero - f_c e_head,
    f_c = k_s (z_head - z_wire)  if positive, else 0 (loss of contact),
with f_c the force that pushes the wire up and P the constant roof-spring preload below: the roof
spring acts on the lowest mass with -k_roof z_low + P, so it is unstrained at z_low = P / k_roof.

Static uplift convention. The static uplift force F0 is the contact force the pantograph exerts on
the wire at standstill at its working height (EN 50206-1 definition, recalled; EN 50318 practice).
The roof spring k_roof (the last spring of the chain, lowest mass to roof) gives the height
dependence of that force, not an offset at the working height. So `initialize` fixes the preload
P = k_roof z_low, with z the static contact equilibrium of the chain *without* the roof spring
under F0 + F_aero(speed): the roof spring is unstrained there, so z is also the equilibrium of the
full chain and the initial static contact force is F0 + F_aero(speed) exactly (to round-off),
whatever k_roof. (Taking all springs unstrained with the head touching the wire, as this module
did before, gave less, e.g. 118.47 N instead of 120 N for en50318-2002: its 50 N/m roof spring
took up the ~31 mm static deflection of the chain.) P is part of the state and does not change
after `initialize`; away from that state the roof spring acts with its stiffness: a wire held dz
above the initial height lowers the steady contact force by k_eff dz, with k_eff the series
stiffness of the contact spring and the whole chain down to the roof, and a later speed change
adds the share of the change of F_aero that the chain passes to the wire. Where no static contact
exists without the roof spring, P = 0 (all springs unstrained at the reference, as before): when
the net uplift F0 + F_aero is not positive (the head then rests off the wire) or a spring between
head and lowest mass is zero (a warning is logged).

Integrator. Newmark's average-acceleration rule (beta = 1/4, gamma = 1/2, the trapezoidal rule):
implicit, unconditionally stable for the stiff contact spring, second order, no numerical
damping, and for a linear undamped system it conserves the energy exactly. A step of length dt is
split into n = ceil(dt / max_substep) equal sub-steps. The contact is piecewise linear in z_head,
so each sub-step is solved exactly by an active-set (semi-smooth Newton) iteration: solve with the
contact set of the previous sub-step, and if the resulting penetration contradicts it, solve with
the other set; the equation is strictly monotone, so one of the two is consistent. A contact
switch inside a sub-step costs a local error of O(h^2) once per switch, so the global order stays
two. Inputs are either held over the step or ramped linearly from start to end values; the wire
height enters at each sub-step end, the speed is held.

Cost. With the contact set held the n sub-steps are linear in the state, the wire's start and
ramp and the load, so a step is one matrix product (`_affine_operator`, made once per step
length and contact set) that also gives the penetration at each sub-step's end; when every
penetration agrees with the held set the product is the step, otherwise (a contact switch) the
sub-steps are taken one by one. The two agree to round-off (tests/test_pantograph.py): the
product costs about 1/8 of the sub-step loop, most steps of a run in contact take it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .params import PantographParams

__all__ = ["DEFAULT_MAX_SUBSTEP_S", "LumpedPantograph", "PantographState", "system_matrices"]

logger = logging.getLogger(__name__)

DEFAULT_MAX_SUBSTEP_S = 1.0e-4
_HEAD = 0


def system_matrices(params: PantographParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) of the free chain, without the contact spring (reference/pantographs.toml).

    Spring/damper i joins mass i to mass i + 1; the last one joins the lowest mass to the roof.
    """
    n = params.n_masses
    mass = np.diag(np.asarray(params.masses_kg, dtype=float))
    return mass, _chain(params.damping_Ns_per_m, n), _chain(params.stiffness_N_per_m, n)


def _chain(values: tuple[float, ...], n: int) -> np.ndarray:
    matrix = np.zeros((n, n))
    for i, k in enumerate(values):
        matrix[i, i] += k
        if i + 1 < n:
            matrix[i + 1, i + 1] += k
            matrix[i, i + 1] -= k
            matrix[i + 1, i] -= k
    return matrix


@dataclass(frozen=True, eq=False)
class PantographState:
    """A snapshot of `LumpedPantograph`; arrays are private read-only copies.

    A snapshot made by `LumpedPantograph.get_state` holds the state vectors as tuples of floats
    (private ``_vectors``) and builds the three read-only arrays on first access, so taking a
    snapshot for a trial step costs no array work; `set_state` restores from the tuples.
    """

    time: float
    time_error: float               # Kahan compensation of `time`
    reference_height: float         # absolute head height of the reference configuration [m]
    roof_preload: float             # constant roof-spring preload P fixed at initialize [N]
    displacements: np.ndarray       # [m], head first
    velocities: np.ndarray          # [m/s]
    accelerations: np.ndarray       # [m/s^2], needed by the Newmark rule
    in_contact: bool
    contact_force: float            # [N]
    wire_height: float              # last wire input [m]
    wire_velocity: float            # last wire input [m/s]
    speed: float                    # last speed input [m/s]

    def __getattr__(self, name: str):
        # Only reached for attributes missing from the instance: the lazy arrays of a snapshot.
        if name in _VECTOR_FIELDS:
            vectors = self.__dict__.get("_vectors")
            if vectors is not None:
                u, v, a = vectors
                n = len(u)
                packed = np.array(u + v + a)    # one read-only buffer, three views of it
                packed.setflags(write=False)
                self.__dict__.update(displacements=packed[:n], velocities=packed[n:2 * n],
                                     accelerations=packed[2 * n:])
                return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


_VECTOR_FIELDS = frozenset({"displacements", "velocities", "accelerations"})


def _snapshot(fields: dict) -> PantographState:
    """A PantographState without the per-field frozen __setattr__ of the generated __init__.

    `fields` holds the scalar fields and ``_vectors`` (the state vectors as tuples of floats),
    from which the array fields are built on first access (`PantographState.__getattr__`).
    """
    state = object.__new__(PantographState)
    state.__dict__.update(fields)
    return state


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return value


def _vector(name: str, values, n: int) -> tuple[float, ...]:
    if np.shape(values) != (n,):
        raise ValueError(f"state.{name}: expected {n} values (one per mass), got shape "
                         f"{np.shape(values)}")
    return tuple(np.array(values, dtype=float).tolist())


class _Plan(NamedTuple):
    """What the sub-steps of a step of length dt need: fixed per (model, dt)."""

    h: float                        # sub-step length [s]
    fractions: tuple[float, ...]    # k / n, k = 1..n: where each sub-step ends in the ramp
    c4h: float                      # 4 / h
    c2h: float                      # 2 / h
    c4h2: float                     # 4 / h^2
    stiffness_dot: Callable         # K @ x
    damping_dot: Callable           # C @ x
    inv_free_dot: Callable          # K_eff^-1 @ x, head off the wire
    inv_contact_dot: Callable       # (K_eff + k_s e_head e_head^T)^-1 @ x
    masses: tuple[float, ...]       # diag M
    ks: float                       # contact stiffness
    x: np.ndarray                   # scratch input vector of the products (filled in place)


# The sub-step loops, unrolled for two and three masses. Newmark (beta = 1/4, gamma = 1/2) in
# increments du (less round-off than in u_new):
#     K_eff du = F - K u + M (4/h v + a) + C v,   K_eff = K + 4/h^2 M + 2/h C,
#     u <- u + du,  v <- 2/h du - v,  a <- 4/h^2 (du - h v) - a,
# with the active set of seed Eq. (11): solve with the contact set of the previous sub-step and
# switch once if the resulting penetration contradicts it (in contact the head row of the
# right-hand side gets -k_s (u_head - gap)). Each line is the component of that array expression,
# term by term in the same order, so the rounding is that of the array form; only the products
# with K, C and the inverses are numpy (BLAS) calls. `gap` is the wire displacement at the
# sub-step end. Returns (u, v, a, contact, penetration at the end).

def _substeps_2(u, v, a, contact, force, w0, dw, ref, plan):
    (u0, u1), (v0, v1), (a0, a1) = u, v, a
    h, fractions, c4h, c2h, c4h2, k_dot, c_dot, free_dot, contact_dot, masses, ks, x = plan
    (f0, f1), (m0, m1) = force, masses
    penetration = 0.0
    for fraction in fractions:
        gap = w0 + dw * fraction - ref
        x[0] = u0; x[1] = u1                            # noqa: E702
        ku0, ku1 = k_dot(x).tolist()
        x[0] = v0; x[1] = v1                            # noqa: E702
        cv0, cv1 = c_dot(x).tolist()
        r0 = f0 - ku0 + m0 * (c4h * v0 + a0) + cv0
        r1 = f1 - ku1 + m1 * (c4h * v1 + a1) + cv1
        for _ in range(2):
            x[1] = r1
            if contact:
                x[0] = r0 - ks * (u0 - gap)
                d0, d1 = contact_dot(x).tolist()
            else:
                x[0] = r0
                d0, d1 = free_dot(x).tolist()
            penetration = (u0 + d0) - gap
            if (penetration >= 0.0) == contact:
                break
            contact = not contact
        u0, u1 = u0 + d0, u1 + d1
        a0, a1 = c4h2 * (d0 - h * v0) - a0, c4h2 * (d1 - h * v1) - a1
        v0, v1 = c2h * d0 - v0, c2h * d1 - v1
    return (u0, u1), (v0, v1), (a0, a1), contact, penetration


def _substeps_3(u, v, a, contact, force, w0, dw, ref, plan):
    (u0, u1, u2), (v0, v1, v2), (a0, a1, a2) = u, v, a
    h, fractions, c4h, c2h, c4h2, k_dot, c_dot, free_dot, contact_dot, masses, ks, x = plan
    (f0, f1, f2), (m0, m1, m2) = force, masses
    penetration = 0.0
    for fraction in fractions:
        gap = w0 + dw * fraction - ref
        x[0] = u0; x[1] = u1; x[2] = u2                 # noqa: E702
        ku0, ku1, ku2 = k_dot(x).tolist()
        x[0] = v0; x[1] = v1; x[2] = v2                 # noqa: E702
        cv0, cv1, cv2 = c_dot(x).tolist()
        r0 = f0 - ku0 + m0 * (c4h * v0 + a0) + cv0
        r1 = f1 - ku1 + m1 * (c4h * v1 + a1) + cv1
        r2 = f2 - ku2 + m2 * (c4h * v2 + a2) + cv2
        for _ in range(2):
            x[1] = r1; x[2] = r2                        # noqa: E702
            if contact:
                x[0] = r0 - ks * (u0 - gap)
                d0, d1, d2 = contact_dot(x).tolist()
            else:
                x[0] = r0
                d0, d1, d2 = free_dot(x).tolist()
            penetration = (u0 + d0) - gap
            if (penetration >= 0.0) == contact:
                break
            contact = not contact
        u0, u1, u2 = u0 + d0, u1 + d1, u2 + d2
        a0, a1, a2 = (c4h2 * (d0 - h * v0) - a0, c4h2 * (d1 - h * v1) - a1,
                      c4h2 * (d2 - h * v2) - a2)
        v0, v1, v2 = c2h * d0 - v0, c2h * d1 - v1, c2h * d2 - v2
    return (u0, u1, u2), (v0, v1, v2), (a0, a1, a2), contact, penetration


_SUBSTEPS = {2: _substeps_2, 3: _substeps_3}


class LumpedPantograph:
    """A 2- or 3-mass pantograph stepped against a prescribed wire height.

    Owns its parameters (immutable), the cached sub-step operators and the state (time,
    displacements, velocities, accelerations, contact set, roof preload, last inputs). The caller
    owns the clock: `time` only sums the step lengths it is given.

    Speed: the state vectors are kept as tuples of Python floats; a step whose contact set holds
    is one matrix product (module docstring, "Cost"); a step with a contact switch runs the
    unrolled sub-steps, whose element-wise Newmark updates are done on floats in the same order
    of operations as the array expressions of the docstring (IEEE arithmetic is the same either
    way; only the matrix-vector products go through numpy).
    """

    def __init__(self, params: PantographParams, *, max_substep: float = DEFAULT_MAX_SUBSTEP_S):
        if not isinstance(params, PantographParams):
            raise TypeError(f"params: expected PantographParams, got {type(params).__name__}")
        max_substep = float(max_substep)
        if not (math.isfinite(max_substep) and max_substep > 0.0):
            raise ValueError(f"max_substep: expected a time > 0 s, got {max_substep!r}")
        self._params = params
        self._max_substep = max_substep
        self._n = params.n_masses
        self._mass, self._damping, self._stiffness = system_matrices(params)
        self._masses = tuple(np.diag(self._mass).tolist())
        self._substeps = _SUBSTEPS[self._n]
        self._ks = params.contact_stiffness_N_per_m
        self._head_spring = np.zeros_like(self._stiffness)
        self._head_spring[_HEAD, _HEAD] = self._ks
        self._roof_stiffness = params.stiffness_N_per_m[-1]
        # The chain without its roof spring (the last spring set to 0: the same matrix otherwise).
        self._chain_without_roof = _chain(params.stiffness_N_per_m[:-1] + (0.0,), self._n)
        self._operators: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._plans: dict[float, _Plan] = {}
        # `_affine_operator`: (operator, its height-ramp column as floats) per (dt, contact)
        self._affine: dict[tuple[float, bool], tuple[np.ndarray, list]] = {}
        self._last_affine = None  # (ramp column, output) of the last step, when it used one
        self._force_key: tuple[float, float, float] | None = None  # (speed, preload, change)
        self._force_vector: tuple[float, ...] = ()
        self._uplift_change = 0.0
        self._initialized = False

    # -- set-up --------------------------------------------------------------------------------

    def initialize(self, wire_height: float, speed: float = 0.0,
                   working_height: float | None = None) -> None:
        """Time 0, at rest in static equilibrium against a wire held at `wire_height` [m].

        Fixes the roof-spring preload (module docstring) so that the roof spring is unstrained in
        the static equilibrium against a wire at `working_height` [m] (default: `wire_height`):
        there the contact force is F0 + F_aero(speed), whatever the roof stiffness. Give the
        line's nominal contact-wire height so that the result does not depend on where along the
        line the run starts; against a wire dz higher the static force is lower by k_eff dz.
        If the net uplift is not positive the head rests off the wire with zero force.
        """
        wire_height = _finite("wire_height", wire_height)
        speed = _finite("speed", speed)
        self._uplift_change = 0.0               # the static start is at F0 itself
        working = wire_height if working_height is None else _finite("working_height",
                                                                     working_height)
        u, preload = self._preloaded_static_solution(self._external_force(speed, 0.0))
        contact = True
        if u is not None and working != wire_height:
            # u is relative to a wire at the working height; displacements are measured from a
            # reference at wire_height, so the unstrained roof spring sits (working - wire) higher
            preload = self._roof_stiffness * (float(u[-1]) + working - wire_height)
            u, contact = self._static_solution(self._external_force(speed, preload))
        if u is None:
            u, contact = self._static_solution(self._external_force(speed, 0.0))
        self._time, self._time_error = 0.0, 0.0
        self._ref = wire_height
        self._preload = preload
        self._u = tuple(u.tolist())
        self._v = self._a = (0.0,) * self._n
        self._contact = contact
        self._force = self._ks * self._u[_HEAD] if contact else 0.0
        self._wire, self._wire_velocity, self._speed = wire_height, 0.0, speed
        self._force_key = None
        self._initialized = True
        logger.debug("pantograph initialised at %.4f m: contact force %.3f N, roof preload "
                     "%.4f N", wire_height, self._force, preload)

    def _external_force(self, speed: float, preload: float) -> np.ndarray:
        force = np.zeros(self._n)
        force[-1] += self._params.static_force_N            # F0 on the lowest mass
        force[-1] += self._uplift_change                    # a manipulator's change of F0
        force[-1] += preload                                # roof-spring preload P
        if self._params.aero_mass_index is not None:         # pantographs.toml aerodynamic law
            force[self._params.aero_mass_index] += self._params.aerodynamic_force(speed)
        return force

    def _preloaded_static_solution(self, force: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(u, P): contact equilibrium of the chain without the roof spring and the preload P.

        With the preload P = k_roof u_low on the lowest mass the roof spring is unstrained at u,
        so u is also the equilibrium of the full chain. (None, 0.0) when there is no roof spring
        or no such equilibrium (module docstring).
        """
        if self._roof_stiffness == 0.0:
            return None, 0.0                    # no roof spring: nothing to preload
        try:
            u = np.linalg.solve(self._chain_without_roof + self._head_spring, force)
        except np.linalg.LinAlgError:
            logger.warning("pantograph: a spring between head and lowest mass is 0, so the "
                           "uplift cannot reach the wire; the roof spring is not preloaded")
            return None, 0.0
        if not u[_HEAD] >= 0.0:
            return None, 0.0                    # net uplift <= 0: the head rests off the wire
        return u, self._roof_stiffness * float(u[-1])

    def _static_solution(self, force: np.ndarray) -> tuple[np.ndarray, bool]:
        """Equilibrium K z + f_c e_head = force with the wire at the reference (seed Eq. (11))."""
        for contact, matrix in ((True, self._stiffness + self._head_spring),
                                (False, self._stiffness)):
            try:
                u = np.linalg.solve(matrix, force)
            except np.linalg.LinAlgError:
                continue
            if (u[_HEAD] >= 0.0) == contact:
                return u, contact
        raise ValueError("no static equilibrium: some mass is held by neither the wire nor a "
                         "spring (check stiffness_N_per_m and the uplift)")

    # -- stepping ------------------------------------------------------------------------------

    def step(self, dt: float, wire_height: float, wire_velocity: float, speed: float,
             wire_height_end: float | None = None, wire_velocity_end: float | None = None) -> None:
        """Advance by `dt` [s] with the wire at `wire_height` [m] and the train at `speed` [m/s].

        The wire inputs are held over the step, or ramped linearly to the *_end values when
        those are given. Eq. (11) has no contact damping, so the wire velocity does not enter the
        force; it is kept as the last input.
        """
        if not self._initialized:
            self._require_initialized()
        try:                                    # fast path: one finiteness test for all inputs
            step_s, w0 = float(dt), float(wire_height)
            w1 = w0 if wire_height_end is None else float(wire_height_end)
            wv0 = float(wire_velocity)
            wv1 = wv0 if wire_velocity_end is None else float(wire_velocity_end)
            v = float(speed)
            valid = step_s > 0.0 and math.isfinite(step_s + w0 + w1 + wv0 + wv1 + v)
        except Exception:                       # noqa: BLE001 - reported by the exact checks
            valid = False
        if not valid:                           # one by one: the named error (or an overflow)
            step_s, w0, w1, wv1, v = self._checked_step_inputs(
                dt, wire_height, wire_velocity, speed, wire_height_end, wire_velocity_end)

        plan = self._plans.get(step_s)
        if plan is None:
            plan = self._plan(step_s)
        key = (v, self._preload, self._uplift_change)  # the load vector, cached
        if key != self._force_key:
            self._force_vector = tuple(self._external_force(v, self._preload).tolist())
            self._force_key = key

        contact = self._contact
        affine = self._affine.get((step_s, contact))
        if affine is None:
            affine = self._affine_operator(step_s, contact, plan)
        op = affine[0]
        n = self._n
        y = op.dot(np.array(self._u + self._v + self._a + (w0 - self._ref, w1 - w0)
                            + self._force_vector)).tolist()
        ends = y[3 * n:]  # the penetration at each sub-step's end
        if (min(ends) >= 0.0) if contact else (max(ends) < 0.0):  # no contact switch
            self._u, self._v, self._a = tuple(y[:n]), tuple(y[n:2 * n]), tuple(y[2 * n:3 * n])
            penetration = ends[-1]
            self._last_affine = (affine[1], y)  # step_against's correction of the end height
        else:  # the contact switches within the step: sub-step by sub-step
            self._last_affine = None
            self._u, self._v, self._a, contact, penetration = self._substeps(
                self._u, self._v, self._a, contact, self._force_vector, w0, w1 - w0,
                self._ref, plan)
        self._contact = contact
        self._force = self._ks * penetration if contact and penetration > 0.0 else 0.0

        # Kahan summation: many steps do not drift (STYLE.md, "time += step").
        y = step_s - self._time_error
        t = self._time + y
        self._time_error = (t - self._time) - y
        self._time = t
        self._wire, self._wire_velocity, self._speed = w1, wv1, v

    def step_against(self, dt: float, wire_height: float, wire_velocity: float, speed: float,
                     wire_height_free: float, compliance: float) -> float:
        """Advance by `dt` against a wire whose end-of-step height answers this pantograph's own
        end-of-step force: w_end = wire_height_free + compliance * f_end (a catenary's prediction
        of the step, `compliance` in m/N). The wire height is ramped from `wire_height` to
        w_end and the contact is solved implicitly with it (monolithic coupling, no splitting
        error); returns w_end. Newton on f with the slope dP/dw of the last call (exact when
        the contact state does not change, so usually two trial steps); trial steps are rolled
        back internally.
        """
        g = float(compliance)
        if not (math.isfinite(g) and g >= 0.0):
            raise ValueError(f"compliance: expected a wire compliance >= 0 m/N, got {compliance!r}")
        w_free = float(wire_height_free)
        saved = self._fields()  # what a step changes, restored before each further trial
        # h(f) = P(w_free + g f) - f is strictly decreasing (P falls as the wire rises): one root,
        # kept in a bracket [lo, hi]; Newton steps with the secant slope, bisection when a step
        # leaves the bracket (the contact switch makes P piecewise linear).
        lo, hi = 0.0, math.inf
        f = max(self._force, 0.0)
        slope = self.__dict__.get("_slopes", {}).get(float(dt))
        if slope is None:
            slope = self._contact_slope(float(dt), self.get_state())
        w_prev = p_prev = None
        for it in range(40):
            w_end = w_free + g * f
            if it:
                (self._time, self._time_error, self._u, self._v, self._a, self._contact,
                 self._force, self._wire, self._wire_velocity, self._speed) = saved
            self.step(dt, wire_height, wire_velocity, speed, wire_height_end=w_end)
            p = self._force
            r = p - f
            if abs(r) <= 1e-9 * max(1.0, abs(p)) or g == 0.0:
                return w_end
            if r > 0:
                lo = max(lo, f)
            else:
                hi = min(hi, f)
            if w_prev is not None and abs(w_end - w_prev) > 1e-15:
                slope = (p - p_prev) / (w_end - w_prev)
            w_prev, p_prev = w_end, p
            f_new = f + r / (1.0 - slope * g)
            if not lo < f_new < hi:
                f_new = 0.5 * (lo + hi) if math.isfinite(hi) else max(2.0 * f, f + abs(r))
            if it == 0 and self._end_height_moved(g * (f_new - f), f_new, w_free + g * f_new):
                return w_free + g * f_new
            f = f_new
        logger.warning("pantograph: implicit contact with the wire did not converge in 40 trial "
                       "steps (residual %.3e N)", r)
        return w_end

    def _end_height_moved(self, dw: float, f_end: float, w_end: float) -> bool:
        """After an in-contact step without a contact switch (the affine operator's): the same
        step with its end wire height moved by dw, as the operator's column of the height ramp
        times dw (the step is affine in it: the full step's numbers to round-off, for a sixth
        of its cost), kept if the contact holds through it and the end force is f_end (to the
        tolerance of `step_against`); otherwise nothing changes and False."""
        last = self._last_affine
        if last is None or not self._contact:
            return False
        ramp, y = last
        n = self._n
        y2 = [a + dw * b for a, b in zip(y, ramp)]
        if min(y2[3 * n:]) < 0.0:  # the contact would open within the step
            return False
        p = self._ks * y2[-1]
        if abs(p - f_end) > 1e-9 * max(1.0, abs(p)):
            return False
        self._u, self._v, self._a = tuple(y2[:n]), tuple(y2[n:2 * n]), tuple(y2[2 * n:3 * n])
        self._force, self._wire = p, w_end
        self._last_affine = (ramp, y2)
        return True

    def _fields(self) -> tuple:
        """The state a step changes (the reference height and the preload it does not), as
        `step_against` saves it between trials: the values themselves (floats and tuples of
        floats), so restoring them is exact."""
        return (self._time, self._time_error, self._u, self._v, self._a, self._contact,
                self._force, self._wire, self._wire_velocity, self._speed)

    def _contact_slope(self, dt: float, saved: PantographState) -> float:
        """d(end contact force)/d(end wire height) of a step of dt in contact: a property of the
        linear step alone (not of the state), measured once per dt from a canonical state so
        that results never depend on the history (rollback stays bit-identical)."""
        cache = self.__dict__.setdefault("_slopes", {})
        slope = cache.get(dt)
        if slope is None:
            n = self._n
            canonical = _snapshot({
                "time": 0.0, "time_error": 0.0, "reference_height": 0.0, "roof_preload": 0.0,
                "in_contact": True, "contact_force": 0.0, "wire_height": 0.0,
                "wire_velocity": 0.0, "speed": saved.speed,
                "_vectors": ((0.01,) + (0.0,) * (n - 1), (0.0,) * n, (0.0,) * n)})
            forces = []
            for w_end in (0.0, 1e-3):
                self.set_state(canonical)
                self.step(dt, 0.0, 0.0, saved.speed, wire_height_end=w_end)
                forces.append(self._force)
            self.set_state(saved)
            slope = (forces[1] - forces[0]) / 1e-3
            cache[dt] = slope
        return slope

    @staticmethod
    def _checked_step_inputs(dt, wire_height, wire_velocity, speed, wire_height_end,
                             wire_velocity_end) -> tuple[float, float, float, float, float]:
        """The inputs of `step` as floats, checked one by one (named errors)."""
        dt = _finite("dt", dt)
        if dt <= 0.0:
            raise ValueError(f"dt: expected a step > 0 s, got {dt!r}")
        w0 = _finite("wire_height", wire_height)
        w1 = w0 if wire_height_end is None else _finite("wire_height_end", wire_height_end)
        wv = _finite("wire_velocity", wire_velocity)
        if wire_velocity_end is not None:
            wv = _finite("wire_velocity_end", wire_velocity_end)
        return dt, w0, w1, wv, _finite("speed", speed)

    def _plan(self, dt: float) -> _Plan:
        """Sub-step length, ramp fractions, operators and Newmark coefficients for a step dt."""
        n = max(1, math.ceil(dt / self._max_substep - 1e-9))
        h = dt / n
        inv_free, inv_contact = self._operator(h)
        if len(self._plans) > 8:
            self._plans.clear()
        plan = _Plan(h, tuple(k / n for k in range(1, n + 1)), 4.0 / h, 2.0 / h, 4.0 / h**2,
                     self._stiffness.dot, self._damping.dot, inv_free.dot, inv_contact.dot,
                     self._masses, self._ks, np.empty(self._n))
        self._plans[dt] = plan
        return plan

    def _affine_operator(self, dt: float, contact: bool, plan: _Plan) -> tuple[np.ndarray, list]:
        """(A, A's height-ramp column as floats, `_end_height_moved`'s), cached per (dt,
        contact). A is the step of length dt with the contact set held, as one matrix: the
        sub-steps are linear in z = (u, v, a, w0 - ref, w1 - w0, load), so [u, v, a at the end; the
        penetration at each sub-step's end] = A z. Built by running the sub-step recursion of
        `_substeps_2` on the coefficient rows of z (the same formula, applied to the unit
        vectors). `step` uses it when every penetration agrees with the held contact set,
        i.e. when the sub-step loop would not switch; the result then differs from the loop's
        by round-off only (about 1e-16 relative per step: tests/test_pantograph.py)."""
        n = self._n
        unit = np.eye(4 * n + 2)
        u, v, a = unit[:n].copy(), unit[n:2 * n].copy(), unit[2 * n:3 * n].copy()
        start, ramp, load = unit[3 * n], unit[3 * n + 1], unit[3 * n + 2:]
        inv_free, inv_contact = self._operator(plan.h)
        inverse = inv_contact if contact else inv_free
        masses = np.asarray(self._masses)[:, None]
        ends = []
        for fraction in plan.fractions:
            gap = start + ramp * fraction
            rhs = load - self._stiffness @ u + masses * (plan.c4h * v + a) + self._damping @ v
            if contact:
                rhs[_HEAD] -= self._ks * (u[_HEAD] - gap)
            du = inverse @ rhs
            ends.append(u[_HEAD] + du[_HEAD] - gap)
            u, a, v = u + du, plan.c4h2 * (du - plan.h * v) - a, plan.c2h * du - v
        op = np.vstack([u, v, a, np.array(ends)])
        if len(self._affine) > 16:
            self._affine.clear()
        entry = self._affine[(dt, contact)] = (op, op[:, 3 * n + 1].tolist())
        return entry

    def _operator(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Inverse effective stiffness (free, in contact) of a Newmark sub-step of length h."""
        if h not in self._operators:
            if len(self._operators) > 8:
                self._operators.clear()
            k_eff = self._stiffness + (4.0 / h**2) * self._mass + (2.0 / h) * self._damping
            self._operators[h] = (np.linalg.inv(k_eff), np.linalg.inv(k_eff + self._head_spring))
        return self._operators[h]

    def _require_initialized(self) -> None:
        if not self._initialized:
            raise RuntimeError("LumpedPantograph: call initialize() before step() or get_state()")

    @property
    def uplift_change(self) -> float:
        """A change of the static uplift F0 [N] from the next step on (a manipulator: a scenario
        event or a controller); 0 after `initialize`, which always starts at F0 itself."""
        return self._uplift_change

    @uplift_change.setter
    def uplift_change(self, value: float) -> None:
        self._uplift_change = _finite("uplift_change", value)

    # -- outputs -------------------------------------------------------------------------------

    @property
    def params(self) -> PantographParams:
        return self._params

    @property
    def max_substep(self) -> float:
        return self._max_substep

    @property
    def time(self) -> float:
        """Sum of the step lengths since `initialize` [s]."""
        self._require_initialized()
        return self._time

    @property
    def contact_force(self) -> float:
        """Contact force [N] pushing the wire up, >= 0 (seed Eq. (11))."""
        self._require_initialized()
        return self._force

    @property
    def in_contact(self) -> bool:
        self._require_initialized()
        return self._contact

    @property
    def roof_preload(self) -> float:
        """Constant roof-spring preload P [N] fixed by `initialize` (module docstring)."""
        self._require_initialized()
        return self._preload

    @property
    def head_height(self) -> float:
        """Absolute head height [m]."""
        self._require_initialized()
        return self._ref + self._u[_HEAD]

    @property
    def head_velocity(self) -> float:
        """Head velocity [m/s], upward positive."""
        self._require_initialized()
        return self._v[_HEAD]

    @property
    def reference_height(self) -> float:
        """Absolute head height of the reference configuration (module docstring) [m]."""
        self._require_initialized()
        return self._ref

    @property
    def displacements(self) -> np.ndarray:
        """Displacements from the reference [m], head first (a copy)."""
        self._require_initialized()
        return np.array(self._u)

    @property
    def velocities(self) -> np.ndarray:
        """Velocities [m/s], head first (a copy)."""
        self._require_initialized()
        return np.array(self._v)

    # -- state ---------------------------------------------------------------------------------

    def get_state(self) -> PantographState:
        """An independent snapshot; `set_state` of it restores the model exactly."""
        if not self._initialized:
            self._require_initialized()
        return _snapshot({           # the state tuples are immutable: shared, not copied
            "time": self._time, "time_error": self._time_error, "reference_height": self._ref,
            "roof_preload": self._preload, "in_contact": self._contact,
            "contact_force": self._force, "wire_height": self._wire,
            "wire_velocity": self._wire_velocity, "speed": self._speed,
            "_vectors": (self._u, self._v, self._a)})

    def set_state(self, state: PantographState) -> None:
        """Restore a snapshot from `get_state` (of a model with the same number of masses)."""
        if type(state) is not PantographState and not isinstance(state, PantographState):
            raise TypeError(f"state: expected PantographState, got {type(state).__name__}")
        vectors = state.__dict__.get("_vectors")
        n = self._n
        if vectors is not None and len(vectors[0]) == n:
            u, v, a = vectors                   # tuples of floats made by get_state
        else:                                   # built by hand, or another model's snapshot
            u = _vector("displacements", state.displacements, n)
            v = _vector("velocities", state.velocities, n)
            a = _vector("accelerations", state.accelerations, n)
        self._time, self._time_error = state.time, state.time_error
        self._ref, self._preload = state.reference_height, state.roof_preload
        self._u, self._v, self._a = u, v, a
        self._contact, self._force = state.in_contact, state.contact_force
        self._wire, self._wire_velocity = state.wire_height, state.wire_velocity
        self._speed = state.speed
        self._initialized = True

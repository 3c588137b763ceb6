"""Lumped pantograph in penalty contact with a wire: the model core an FMU slave wraps.

What this module owns: `system_matrices` (mass, damping and stiffness of the chain of
reference/pantographs.toml), `LumpedPantograph` (the time-stepping model and its state) and
`PantographState` (an immutable snapshot for rollback). It knows nothing of FMI.

Call order: ``LumpedPantograph(params)`` -> ``initialize(wire_height, speed)`` -> ``step(...)``
repeatedly, reading the output properties after each step; ``get_state()`` / ``set_state()`` at any
point after `initialize`. Calling `initialize` again starts over.

Coordinates. The displacements z_i (head first, upward positive) are measured from a reference
configuration in which every spring is unstrained and the head touches the wire without
penetration; `initialize` fixes that reference at the given wire height, i.e. the lumped model is
linearised about the working height. Absolute head height = reference height + z_1.

Equations (reference/pantographs.toml, seed Eq. (11)):
    M z'' + C z' + K z = F0 e_low + F_aero(v) e_aero - f_c e_head,
    f_c = k_s (z_head - z_wire)  if positive, else 0 (loss of contact),
with f_c the force that pushes the wire up.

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
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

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
    """A snapshot of `LumpedPantograph`; arrays are private read-only copies."""

    time: float
    time_error: float               # Kahan compensation of `time`
    reference_height: float         # absolute height of the unstrained reference [m]
    displacements: np.ndarray       # [m], head first
    velocities: np.ndarray          # [m/s]
    accelerations: np.ndarray       # [m/s^2], needed by the Newmark rule
    in_contact: bool
    contact_force: float            # [N]
    wire_height: float              # last wire input [m]
    wire_velocity: float            # last wire input [m/s]
    speed: float                    # last speed input [m/s]


def _frozen_copy(array: np.ndarray) -> np.ndarray:
    copy = np.array(array, dtype=float, copy=True)
    copy.setflags(write=False)
    return copy


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return value


class LumpedPantograph:
    """A 2- or 3-mass pantograph stepped against a prescribed wire height.

    Owns its parameters (immutable), the cached sub-step operators and the state (time,
    displacements, velocities, accelerations, contact set, last inputs). The caller owns the
    clock: `time` only sums the step lengths it is given.
    """

    def __init__(self, params: PantographParams, *, max_substep: float = DEFAULT_MAX_SUBSTEP_S):
        if not isinstance(params, PantographParams):
            raise TypeError(f"params: expected PantographParams, got {type(params).__name__}")
        max_substep = float(max_substep)
        if not (math.isfinite(max_substep) and max_substep > 0.0):
            raise ValueError(f"max_substep: expected a time > 0 s, got {max_substep!r}")
        self._params = params
        self._max_substep = max_substep
        self._mass, self._damping, self._stiffness = system_matrices(params)
        self._masses = np.diag(self._mass).copy()
        self._ks = params.contact_stiffness_N_per_m
        self._head_spring = np.zeros_like(self._stiffness)
        self._head_spring[_HEAD, _HEAD] = self._ks
        self._operators: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._initialized = False

    # -- set-up --------------------------------------------------------------------------------

    def initialize(self, wire_height: float, speed: float = 0.0) -> None:
        """Time 0, at rest in static equilibrium against a wire held at `wire_height` [m].

        The equilibrium is solved with the contact spring (so the contact force follows from the
        statics, e.g. slightly below F0 + F_aero when the roof spring is not soft). If the net
        uplift is not positive the head rests off the wire with zero force.
        """
        wire_height = _finite("wire_height", wire_height)
        speed = _finite("speed", speed)
        force = self._external_force(speed)
        u, contact = self._static_solution(force)
        self._time, self._time_error = 0.0, 0.0
        self._ref = wire_height
        self._u, self._v, self._a = u, np.zeros_like(u), np.zeros_like(u)
        self._contact = contact
        self._force = self._ks * u[_HEAD] if contact else 0.0
        self._wire, self._wire_velocity, self._speed = wire_height, 0.0, speed
        self._initialized = True
        logger.debug("pantograph initialised at %.4f m: contact force %.3f N", wire_height,
                     self._force)

    def _external_force(self, speed: float) -> np.ndarray:
        force = np.zeros(self._params.n_masses)
        force[-1] += self._params.static_force_N            # F0 on the lowest mass
        if self._params.aero_mass_index is not None:         # pantographs.toml aerodynamic law
            force[self._params.aero_mass_index] += self._params.aerodynamic_force(speed)
        return force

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
        self._require_initialized()
        dt = _finite("dt", dt)
        if dt <= 0.0:
            raise ValueError(f"dt: expected a step > 0 s, got {dt!r}")
        w0 = _finite("wire_height", wire_height)
        w1 = w0 if wire_height_end is None else _finite("wire_height_end", wire_height_end)
        wv = _finite("wire_velocity", wire_velocity)
        if wire_velocity_end is not None:
            wv = _finite("wire_velocity_end", wire_velocity_end)
        speed = _finite("speed", speed)

        n = max(1, math.ceil(dt / self._max_substep - 1e-9))
        h = dt / n
        inv_free, inv_contact = self._operator(h)
        force = self._external_force(speed)
        for k in range(1, n + 1):
            gap = w0 + (w1 - w0) * (k / n) - self._ref
            self._substep(h, gap, force, inv_free, inv_contact)
        self._advance_time(dt)
        self._wire, self._wire_velocity, self._speed = w1, wv, speed

    def _operator(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Inverse effective stiffness (free, in contact) of a Newmark sub-step of length h."""
        if h not in self._operators:
            if len(self._operators) > 8:
                self._operators.clear()
            k_eff = self._stiffness + (4.0 / h**2) * self._mass + (2.0 / h) * self._damping
            self._operators[h] = (np.linalg.inv(k_eff), np.linalg.inv(k_eff + self._head_spring))
        return self._operators[h]

    def _substep(self, h: float, gap: float, force: np.ndarray, inv_free: np.ndarray,
                 inv_contact: np.ndarray) -> None:
        """One Newmark average-acceleration sub-step; `gap` is the wire displacement at its end."""
        u, v, a = self._u, self._v, self._a
        # Newmark (beta = 1/4, gamma = 1/2) in increments du (less round-off than in u_new):
        # K_eff du = F - K u + M (4/h v + a) + C v,  K_eff = K + 4/h^2 M + 2/h C.
        rhs = force - self._stiffness @ u + self._masses * ((4.0 / h) * v + a) + self._damping @ v
        contact = self._contact
        for _ in range(2):                      # active set of seed Eq. (11)
            if contact:
                shifted = rhs.copy()
                shifted[_HEAD] -= self._ks * (u[_HEAD] - gap)
                du = inv_contact @ shifted
            else:
                du = inv_free @ rhs
            penetration = (u[_HEAD] + du[_HEAD]) - gap
            if (penetration >= 0.0) == contact:
                break
            contact = not contact
        self._u = u + du
        self._v = (2.0 / h) * du - v
        self._a = (4.0 / h**2) * (du - h * v) - a
        self._contact = contact
        self._force = self._ks * penetration if contact and penetration > 0.0 else 0.0

    def _advance_time(self, dt: float) -> None:
        # Kahan summation: many steps do not drift (STYLE.md, "time += step").
        y = dt - self._time_error
        t = self._time + y
        self._time_error = (t - self._time) - y
        self._time = t

    def _require_initialized(self) -> None:
        if not self._initialized:
            raise RuntimeError("LumpedPantograph: call initialize() before step() or get_state()")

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
    def head_height(self) -> float:
        """Absolute head height [m]."""
        self._require_initialized()
        return self._ref + float(self._u[_HEAD])

    @property
    def head_velocity(self) -> float:
        """Head velocity [m/s], upward positive."""
        self._require_initialized()
        return float(self._v[_HEAD])

    @property
    def reference_height(self) -> float:
        """Absolute head height of the unstrained reference configuration [m]."""
        self._require_initialized()
        return self._ref

    @property
    def displacements(self) -> np.ndarray:
        """Displacements from the reference [m], head first (a copy)."""
        self._require_initialized()
        return self._u.copy()

    @property
    def velocities(self) -> np.ndarray:
        """Velocities [m/s], head first (a copy)."""
        self._require_initialized()
        return self._v.copy()

    # -- state ---------------------------------------------------------------------------------

    def get_state(self) -> PantographState:
        """An independent snapshot; `set_state` of it restores the model exactly."""
        self._require_initialized()
        return PantographState(
            time=self._time, time_error=self._time_error, reference_height=self._ref,
            displacements=_frozen_copy(self._u), velocities=_frozen_copy(self._v),
            accelerations=_frozen_copy(self._a), in_contact=self._contact,
            contact_force=self._force, wire_height=self._wire, wire_velocity=self._wire_velocity,
            speed=self._speed)

    def set_state(self, state: PantographState) -> None:
        """Restore a snapshot from `get_state` (of a model with the same number of masses)."""
        if not isinstance(state, PantographState):
            raise TypeError(f"state: expected PantographState, got {type(state).__name__}")
        n = self._params.n_masses
        for name in ("displacements", "velocities", "accelerations"):
            if np.shape(getattr(state, name)) != (n,):
                raise ValueError(f"state.{name}: expected {n} values (one per mass), got shape "
                                 f"{np.shape(getattr(state, name))}")
        self._time, self._time_error = state.time, state.time_error
        self._ref = state.reference_height
        self._u = np.array(state.displacements, dtype=float)
        self._v = np.array(state.velocities, dtype=float)
        self._a = np.array(state.accelerations, dtype=float)
        self._contact, self._force = state.in_contact, state.contact_force
        self._wire, self._wire_velocity = state.wire_height, state.wire_velocity
        self._speed = state.speed
        self._initialized = True

"""The catenary model core as a factory from plain configuration (what a scenario, the FMU slave
or the in-process driver hands over): line, pre-sag, tensions, mesh and time-step options.

`create_catenary(config)` -> `CatenaryDynamics` (form-found, ready for `initialize`), with an
`info` dict describing the line (supports, spans, wave-speed data). Registered as the
`ocl_cosim.cores` entry point `catenary`.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from .catenary import MeshOptions
from .dynamics import CatenaryDynamics, DynamicsOptions
from .line import CONTACT_WIRE_SHAPES, LineDefinitionError, load_line
from .modal import ModalCatenaryDynamics
from .window import WindowedCatenaryDynamics
from .statics import form_find


MODELS = ("full", "modal", "window")
# the modal fast path's cut-off: the convergence table in docs/fast_catenary.md
MODAL_CUTOFF_HZ = 120.0
# the moving window (window.py): the fine mesh behind the last load and ahead of the first, the
# middle zone (every second node) beyond it, then the droppers' nodes: the convergence table in
# docs/fast_catenary.md
WINDOW_BEHIND_M = 60.0
WINDOW_AHEAD_M = 60.0
WINDOW_MID_M = 600.0
# form-found lines kept per process (_form_found): a sweep worker's runs share a few lines
FORM_FOUND_KEPT = 16


class CatenaryConfigError(ValueError):
    """A configuration value the catenary cannot use; names the key and what was expected."""


@dataclass(frozen=True)
class CatenaryConfig:
    line: str = "en50318-2002"  # a preset name or the path of a line definition file
    presag_per_mille: float | None = None  # None: as the line definition says
    contact_wire_tension_N: float = 0.0  # 0: as the line definition says
    messenger_wire_tension_N: float = 0.0
    # None: as the line definition says; "sagging" | "straight" (line.CONTACT_WIRE_SHAPES): the
    # contact wire straight between droppers is for studies (docs/statics.md), not a default
    contact_wire_shape: str | None = None
    element_length_m: float = 0.5
    time_step_s: float = 1e-3
    rho_inf: float = 1.0
    # "full": every finite-element DOF (the reference); "modal": the modes of the taut catenary
    # below modal_cutoff_hz (modal.py; docs/fast_catenary.md); "window": the full mesh in a
    # window moving with the loads, an element per dropper interval elsewhere (window.py)
    model: str = "full"
    modal_cutoff_hz: float = MODAL_CUTOFF_HZ
    window_behind_m: float = WINDOW_BEHIND_M
    window_ahead_m: float = WINDOW_AHEAD_M
    window_mid_m: float = WINDOW_MID_M

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any]) -> "CatenaryConfig":
        known = {f.name: f for f in fields(cls)}
        problems = []
        values = {}
        for key, value in config.items():
            if key not in known:
                problems.append(f"{key}: unknown catenary setting (expected one of "
                                f"{', '.join(known)})")
                continue
            if key == "model":
                if value not in MODELS:
                    problems.append(f"model: expected one of {', '.join(MODELS)}, got {value!r}")
                values[key] = value
                continue
            if key == "line":
                if not isinstance(value, str) or not value:
                    problems.append(f"line: expected a preset name or a file path, got {value!r}")
                values[key] = value
                continue
            if key == "contact_wire_shape":
                if value not in (None, *CONTACT_WIRE_SHAPES):
                    problems.append(f"contact_wire_shape: expected one of "
                                    f"{', '.join(map(repr, CONTACT_WIRE_SHAPES))} (the contact "
                                    f"wire between droppers), got {value!r}")
                values[key] = value
                continue
            if value is None and key == "presag_per_mille":
                values[key] = None
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                    value):
                problems.append(f"{key}: expected a finite number, got {value!r}")
                continue
            values[key] = float(value)
        for key in ("contact_wire_tension_N", "messenger_wire_tension_N"):
            if values.get(key, 0.0) < 0:
                problems.append(f"{key}: expected a tension >= 0 N (0 keeps the line's), got "
                                f"{values[key]!r}")
        for key in ("element_length_m", "time_step_s", "modal_cutoff_hz"):
            if key in values and not values[key] > 0:
                problems.append(f"{key}: expected a positive value, got {values[key]!r}")
        for key in ("window_behind_m", "window_ahead_m", "window_mid_m"):
            if key in values and not values[key] >= 0:
                problems.append(f"{key}: expected a length >= 0 m, got {values[key]!r}")
        if "rho_inf" in values and not 0 <= values["rho_inf"] <= 1:
            problems.append(f"rho_inf: expected a value in [0, 1], got {values['rho_inf']!r}")
        if problems:
            raise CatenaryConfigError("; ".join(problems))
        return cls(**values)


def create_catenary(config: Mapping[str, Any] | CatenaryConfig) -> CatenaryDynamics:
    cfg = config if isinstance(config, CatenaryConfig) else CatenaryConfig.from_mapping(config)
    try:
        line = _line(cfg)
    except LineDefinitionError as exc:
        raise CatenaryConfigError(str(exc)) from None
    statics = _form_found(line, MeshOptions(element_length_m=cfg.element_length_m, dim=2))
    options = DynamicsOptions(time_step_s=cfg.time_step_s, rho_inf=cfg.rho_inf)
    if cfg.model == "modal":
        dyn = ModalCatenaryDynamics.from_statics(statics, options, cutoff_hz=cfg.modal_cutoff_hz)
    elif cfg.model == "window":
        dyn = WindowedCatenaryDynamics.from_statics(
            statics, options, behind_m=cfg.window_behind_m, ahead_m=cfg.window_ahead_m,
            mid_m=cfg.window_mid_m)
    else:
        dyn = CatenaryDynamics.from_statics(statics, options)
    dyn.info = {
        "line": line.name,
        "origin": line.origin,
        "support_x_m": list(line.support_x_m),
        "span_lengths_m": list(line.span_lengths_m),
        "length_m": line.length_m,
        "contact_wire_tension_N": line.contact_wire.tension_N,
        "contact_wire_mass_kg_per_m": line.contact_wire.mass_kg_per_m,
        "messenger_wire_tension_N": line.messenger_wire.tension_N,
        "presag": line.presag.per_mille,
        "contact_wire_shape": line.contact_wire_shape,
        "contact_wire_height_m": line.contact_wire_height_m,
        "config": {f.name: getattr(cfg, f.name) for f in fields(cfg)},
    }
    if cfg.model == "window":
        dyn.info["window"] = dyn.stats  # the same dict: moves and coordinates as the run goes
    if cfg.model == "modal":
        dyn.info["modal"] = {"modes": dyn.n_modes, "cutoff_hz": dyn.cutoff_hz,
                             "fe_dofs": dyn.n_fe_dofs, "mode_setup_s": dyn.setup_time_s,
                             "mode_source": dyn.mode_source}
    return dyn


_FORM_FOUND: OrderedDict[tuple[str, str], Any] = OrderedDict()


def _form_found(line, mesh: MeshOptions):
    """form_find(line, mesh), kept for the process's later models of the same line (a sweep
    worker runs several speeds of each line; form-finding is 0.14 s of a seed run's 1.3 s): a
    copy of what was found (1 ms), so no model can change another's statics. Keyed by the
    definitions' full repr (every field, floats to the last digit)."""
    key = (repr(line), repr(mesh))
    hit = _FORM_FOUND.get(key)
    if hit is None:
        hit = form_find(line, mesh)
        _FORM_FOUND[key] = hit
        while len(_FORM_FOUND) > FORM_FOUND_KEPT:
            _FORM_FOUND.popitem(last=False)
    else:
        _FORM_FOUND.move_to_end(key)
    return copy.deepcopy(hit)


def _line(cfg: CatenaryConfig):
    """The line definition with the configuration's pre-sag, tensions and contact-wire shape."""
    line = load_line(cfg.line)
    if cfg.presag_per_mille is not None:
        line = line.with_presag(cfg.presag_per_mille)
    line = line.with_tensions(cfg.contact_wire_tension_N, cfg.messenger_wire_tension_N)
    if cfg.contact_wire_shape is not None:
        line = line.with_contact_wire_shape(cfg.contact_wire_shape)
    return line


class CatenaryStepper:
    """The catenary as a co-simulation slave sees it, FMI-agnostic: K load slots, each with its
    position, speed, force and force rate at the start of a step; after each step the wire height
    and velocity at every slot and a *prediction* of the next step.

    The prediction makes implicit coupling cheap for any master: after a step of length h the
    stepper has already solved the next step of the same length up to its end forces, so the
    wire height at each slot's end position is w_next = w_free + G f_end (G[k, j] in m/N, the
    step's compliance). A master that reads w_free and G can solve the contact with the
    pantographs (whose trial steps are cheap) and hand over f_end as force + force_rate * h: the
    catenary step then costs one back-substitution for the following prediction. Any other input
    (another step length, a position or force that does not match) is stepped exactly as given.

    Call order: `initialize(x, f, speed)` -> repeatedly `do_step(dt, x, speed, f, f_rate)` ->
    outputs `wire_height`, `wire_velocity`, `w_free`, `G` (valid for a next step of
    `prediction_step` s, computed when first read); `get_state()` / `set_state()` restore
    everything (the prediction is made again when read).
    """

    def __init__(self, dynamics: CatenaryDynamics, n_slots: int):
        if n_slots < 1:
            raise CatenaryConfigError(f"n_slots: expected at least 1, got {n_slots!r}")
        self.dyn = dynamics
        self.n = n_slots
        self._one = n_slots == 1  # one slot: its step and prediction on floats (_do_step_one)
        self.prediction_step = dynamics.options.time_step_s
        self._line_ends = (float(dynamics.setup.node_x[0]), float(dynamics.setup.node_x[-1]))
        self._pred = None
        self._pred_key = None

    # -- set-up --------------------------------------------------------------------------------
    def initialize(self, x, f, speed) -> None:
        x, f, speed = (np.asarray(a, float).reshape(self.n) for a in (x, f, speed))
        x = self._clamp(x)
        self.dyn.initialize(x, f)
        self._active = f != 0.0  # slots that have carried a force (the others cost no solve)
        self._all_active = bool(self._active.all())
        self._x, self._speed, self._f = x, speed, f
        self._rate = np.zeros(self.n)
        self._outputs()

    # -- stepping ------------------------------------------------------------------------------
    def do_step(self, dt: float, x, speed, f, f_rate) -> None:
        n = self.n
        x, speed, f, f_rate = (_slots(x, n), _slots(speed, n), _slots(f, n), _slots(f_rate, n))
        if self._one and self._all_active:
            return self._do_step_one(dt, x, speed, f, f_rate)
        x1 = self._clamp(x + speed * dt, fresh=True)
        f1 = f + f_rate * dt
        new = None if self._all_active else ~self._active & ((f != 0.0) | (f1 != 0.0))
        heights = None
        if new is not None and new.any():  # a slot starts carrying force: not predicted
            self._active |= new
            self._all_active = bool(self._active.all())
            self.dyn.step(dt, x, x1, f, f1)
        elif self._pred is not None and self._matches(dt, x.tolist() + x1.tolist() + f.tolist()):
            pred = self._pred
            if self.dyn.commit(pred, f1):  # the predicted step: its end values are affine in f1
                if n == 1:  # G @ f1 of one slot: its product (the same number, no matmul)
                    heights = (pred.w_free + pred.G[:, 0] * f1[0],
                               pred.v_free + pred.H[:, 0] * f1[0])
                else:
                    heights = (pred.w_free + pred.G @ f1, pred.v_free + pred.H @ f1)
                # the positions the committed step ended at (within 1 nm of x1): the next
                # prediction starts from them, so the model finds their tables made (the modal
                # core's position tables, the start loads' term) instead of making them again
                # for positions a rounding apart
                x1 = pred.x1
            else:
                self.dyn.step(dt, x, x1, f, f1)  # a dropper changed state: solve it exactly
        else:
            self.dyn.step(dt, x, x1, f, f1)
        self._x, self._speed, self._f, self._rate = x1, speed, f1, f_rate
        self._outputs(heights)

    def _do_step_one(self, dt: float, x, speed, f, f_rate) -> None:
        """`do_step` of one slot that carries force: the same operations on floats (numpy's
        elementwise float64 arithmetic is Python's), a microsecond each instead of a numpy
        call's several."""
        x0, f0 = x.item(), f.item()
        x1 = self._end_one(x0 + speed.item() * dt)
        f1 = np.array([f0 + f_rate.item() * dt])
        heights = None
        if self._pred is not None and self._matches(dt, [x0, x1.item(), f0]):
            pred = self._pred
            if self.dyn.commit(pred, f1):
                f1v = f1.item()
                heights = (np.array([pred.w_free.item() + pred.G.item() * f1v]),
                           np.array([pred.v_free.item() + pred.H.item() * f1v]))
                x1 = pred.x1  # the committed step's end positions (as in do_step)
            else:
                self.dyn.step(dt, x, x1, f, f1)
        else:
            self.dyn.step(dt, x, x1, f, f1)
        self._x, self._speed, self._f, self._rate = x1, speed, f1, f_rate
        self._outputs(heights)

    def _matches(self, dt, values: list) -> bool:
        """Whether a step is the predicted one (same length, positions within 1 nm, start
        forces within 1e-9 N: a master's own arithmetic for x and f need not be bit-equal);
        values: the step's start positions, end positions and start forces as floats."""
        p = self._pred_key
        if p is None or abs(dt - p[0]) > 1e-12 * dt:
            return False
        # in floats: a few slots (a NaN never matches: every comparison with it is false); a
        # loop rather than all() over a generator: a third of the time, every step
        for a, b in zip(values, p[1]):
            if not abs(a - b) <= 1e-9:
                return False
        return True

    def _end_one(self, x1: float) -> np.ndarray:
        """One slot's end position x1 as an array, within the line (`_clamp`'s values)."""
        lo, hi = self._line_ends
        return np.array([x1]) if lo <= x1 <= hi else self._clamp(np.array([x1]))

    def _clamp(self, x, fresh: bool = False):
        """x within the line: a slot off the line carries no force and sees the end (np.clip's
        values; a tenth of its cost on arrays of a few slots). `fresh`: x is a new array of the
        caller's, returned itself when every slot is on the line (tested in floats: a NaN is
        not, and goes through np.minimum / np.maximum as before)."""
        lo, hi = self._line_ends
        if fresh and all(lo <= v <= hi for v in x.tolist()):
            return x
        return np.minimum(np.maximum(x, lo), hi)

    def _outputs(self, heights=None) -> None:
        d = self.dyn
        if heights is None:
            heights = (d.wire_height(self._x), d.wire_velocity(self._x))
        self.wire_height, self.wire_velocity = heights
        self._pred = self._pred_key = None  # the next step's prediction: made when first asked

    def _predict(self) -> None:
        d = self.dyn
        h = self.prediction_step
        if self._one:  # as below, on floats (see _do_step_one)
            x1 = self._end_one(self._x.item() + self._speed.item() * h)
            f_likely = np.array([self._f.item() + self._rate.item() * h])
        else:
            x1 = self._clamp(self._x + self._speed * h, fresh=True)
            # predict with the droppers' states that the likely end forces (the force
            # extrapolated with its last rate) will leave, so that a master's step seldom
            # changes them
            f_likely = self._f + self._rate * h
        tries = d.options.max_active_set_iterations
        for k in range(tries):
            self._pred = d.predict(h, x1, self._f, self._x, loaded=self._active)
            if k == tries - 1 or d.refine(self._pred, f_likely):
                break
        self._pred_key = (h, self._x.tolist() + x1.tolist() + self._f.tolist())  # `_matches`

    @property
    def w_free(self) -> np.ndarray:
        """Predicted wire heights at the slots' ends of a next step of `prediction_step` with
        zero end forces. The prediction is made on first use after a step (a master that does
        not read it, e.g. an explicit one, does not pay for it)."""
        return self.prediction()[0].copy()

    def prediction(self) -> tuple[np.ndarray, np.ndarray]:
        """(w_free, G) of the prediction, made on first use as for `w_free`: the stepper's own
        arrays (read them, do not keep them: a caller that copies them saves the copies)."""
        if self._pred is None:
            self._predict()
        return self._pred.w_free, self._pred.G

    @property
    def G(self) -> np.ndarray:
        """The prediction's compliance: w_next = w_free + G f_end (m/N); see `w_free`."""
        return self.prediction()[1].copy()

    # -- state ---------------------------------------------------------------------------------
    def get_state(self):
        return (self.dyn.get_state(), self._x.copy(), self._speed.copy(), self._f.copy(),
                self._rate.copy(), self._active.copy())

    def set_state(self, state) -> None:
        dyn_state, x, speed, f, rate, active = state
        self.dyn.set_state(dyn_state)
        self._x, self._speed, self._f, self._rate = x.copy(), speed.copy(), f.copy(), rate.copy()
        self._active = np.asarray(active, bool).copy()
        self._all_active = bool(self._active.all())
        self._outputs()

    def support_uplift(self):
        return self.dyn.support_uplift()


def _slots(a, n: int) -> np.ndarray:
    """a as a float array of the n slots (itself when it is one: a slave's own input arrays)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,):
        return a
    return np.asarray(a, float).reshape(n)


def check_catenary(config: Mapping[str, Any]) -> tuple[list[str], dict]:
    """(problems, line facts) of a catenary configuration, without building the model: the
    settings are checked and the line definition read (nothing is form-found), so a scenario
    check can name a bad preset or line file before anything runs. The facts: support_x_m,
    the contact wire's wave speed sqrt(T / m) and the pre-sag. Registered as the
    `ocl_cosim.checks` entry point `catenary`."""
    try:
        line = _line(CatenaryConfig.from_mapping(config))
    except (CatenaryConfigError, LineDefinitionError) as exc:
        return [str(exc)], {}
    cw = line.contact_wire
    return [], {"support_x_m": list(line.support_x_m),
                "wave_speed_m_s": math.sqrt(cw.tension_N / cw.mass_kg_per_m),
                "presag_per_mille": line.presag.per_mille}

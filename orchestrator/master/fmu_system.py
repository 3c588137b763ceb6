"""The coupled system of FMUs: a catenary slave and pantograph slaves, with the calls the master
algorithms make on them (libcosim's `simulator`s, as one object the algorithms share).

The catenary has, for each pantograph slot k, inputs `pantograph_k.x`, `.speed`, `.force`,
`.force_rate` and outputs `pantograph_k.wire_height`, `.wire_velocity` (and, when it predicts
its step, `.wire_height_free`, `.compliance_j`), `n_supports`, `support_j.x`, `support_j.uplift`.
Each pantograph (ours, or a vendor's behind `slaves.mapped.MappedSlave`) has inputs
`wire_height`, `wire_velocity`, `speed` (and optionally `wire_height_rate`, `wire_height_free`,
`wire_compliance`, `uplift_change`) and outputs `contact_force`, `head_height`.

Call order: `FmuSystem(catenary, pantographs, catenary_parameters, pantograph_parameters)` ->
`read_prediction(flag)` (by the algorithm) -> `observables(names)` / `check_uplift_inputs(...)`
(before the run) -> `static_start(x, speed, dt)` -> per step the algorithm's calls
(`step_catenary`, `step_pantographs`, states) -> `close()`. The catenary's outputs come back
as a `CatenaryAnswer` whose fields are named; the flat value array is read with one call.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from ..slaves.base import SlaveError
from ..slaves.mapped import MappedSlave
from .tick import Tick

STATIC_PASSES = 50  # fixed-point passes of the static start (a few suffice: see static_start)
# Settling of vendor pantographs before t = 0 (`static_start`): how long, and how often the
# catenary's statics are updated with their force. The EN 50318 pantograph's head-contact mode
# (13.8 Hz, damping ratio 0.008) decays by e in 1.4 s: 30 s bring a 120 N jump below 1e-6 N.
SETTLE_S = 30.0
SETTLE_UPDATE_S = 0.25  # the catenary's statics re-solved (and re-linearised) this often
SETTLE_LAG_S = 0.5  # the wire's lag behind its statics: slow against the 72 ms head mode
SETTLE_PROBE_N = 10.0  # force step of the statics' compliance by finite differences
SETTLED_N = 1e-3  # the force change over the last update that counts as settled


class CatenaryAnswer(NamedTuple):
    """The catenary's outputs after a step (or at the start), by name; `values` is the flat
    array as read (one getReal). (A named tuple: one is made every step.)"""

    values: np.ndarray
    wire_height: np.ndarray  # (P,)
    wire_velocity: np.ndarray  # (P,)
    wire_height_free: np.ndarray | None  # (P,) the prediction of the next step, when read
    compliance: np.ndarray | None  # (P, P)
    support_uplift: np.ndarray  # (S,)
    total: float  # the sum of the values (not finite when one of them is not)


class FmuSystem:
    def __init__(self, catenary, pantographs: Sequence, catenary_parameters: Mapping[str, Any],
                 pantograph_parameters: Sequence[Mapping[str, Any]]):
        """`catenary` and `pantographs`: slaves (anything with FmuSlave's methods: an FMU
        through fmpy, in-process, mapped, or a mock in tests)."""
        self.cat, self.pans = catenary, list(pantographs)
        self.catenary_parameters = dict(catenary_parameters)
        self.pantograph_parameters = [dict(p) for p in pantograph_parameters]
        P = self.n_pantographs = len(self.pans)
        self.slots = [f"pantograph_{k + 1}" for k in range(P)]
        # what the slaves can do (the algorithms' choice rests on it)
        self.predicts = "pantograph_1.wire_height_free" in self.cat.variables
        self.compliant = all({"wire_height_free", "wire_compliance"} <= set(p.variables)
                             for p in self.pans)  # pantographs that solve the contact
        self.rated = [("wire_height_rate" in p.variables) for p in self.pans]
        self.cannot_roll_back = [s.name for s in (self.cat, *self.pans)
                                 if not s.can_get_set_state]
        self.heads = np.zeros(P)  # the pantographs' head heights after their last step
        self.n_supports = 0
        self.support_x_m = np.zeros(0)
        self._prediction = False
        # vendor pantographs: their initial outputs need not be a static equilibrium (many
        # report 0 N until the first step), so they are settled before t = 0 (static_start)
        self.settled = [k for k, p in enumerate(self.pans) if isinstance(p, MappedSlave)]
        self.start_record: dict = {}

    # -- before the run -------------------------------------------------------------------------
    def read_prediction(self, flag: bool) -> None:
        """Whether the catenary's prediction outputs are read (it predicts only when asked)."""
        self._prediction = bool(flag)

    def observables(self, names: Sequence[str]) -> list[tuple[str, Callable[[], float]]]:
        """[(column, getter)] for further variables "catenary.NAME" / "pantograph_K.NAME",
        every unknown name reported at once (SlaveError)."""
        by_name = {"catenary": self.cat, **dict(zip(self.slots, self.pans))}
        out, problems = [], []
        for full in names:
            inst, _, var = full.partition(".")
            slave = by_name.get(inst)
            if slave is None:
                problems.append(f"{full}: no instance {inst!r} (expected catenary or "
                                f"{', '.join(self.slots)})")
                continue
            target = getattr(slave, "slave", slave)  # a vendor FMU: its own names
            v = target.variables.get(var)
            if v is None:
                problems.append(f"{full}: {inst} has no variable {var!r}")
            elif v.type != "Real":
                problems.append(f"{full}: {var} is {v.type}; only Real variables are recorded")
            else:
                out.append((full, lambda t=target, n=[var]: t.get_real(n)[0]))
        if problems:
            raise SlaveError("output.record:\n  - " + "\n  - ".join(problems), "master")
        return out

    def check_speed_events(self, has_speed_events: bool) -> None:
        """A pantograph that takes the train speed as a parameter cannot follow speed events."""
        fixed = [f"{p.name} ({p.mapping['speed']})" for p in self.pans
                 if "speed" in getattr(p, "parameter_roles", ())]
        if has_speed_events and fixed:
            raise SlaveError(f"speed events: {', '.join(fixed)} takes the train speed as a "
                             "parameter, set once before the run; it cannot follow the "
                             "scenario's speed changes (map a speed input, or run without "
                             "speed events)", "master")

    def check_uplift_inputs(self, pantographs: Sequence[int]) -> None:
        """Uplift events need the pantograph's `uplift_change` input: all problems at once."""
        missing = [self.pans[k].name for k in sorted(pantographs)
                   if "uplift_change" not in self.pans[k].variables]
        if missing:
            raise SlaveError(f"uplift events: {', '.join(missing)} has no input uplift_change "
                             "(a vendor FMU maps it in the scenario: map = { uplift_change = "
                             "\"...\" })", "master")

    # -- the static start -----------------------------------------------------------------------
    def static_start(self, x: np.ndarray, speed: float, time_step_s: float) -> Tick:
        """Static start, in initialisation mode: the catenary's statics under the pantographs'
        forces and the pantographs in equilibrium on that wire, iterated to a fixed point (the
        FMUs recompute their initial outputs when their inputs change; the catenary's
        compliance times the pantograph's static stiffness is ~0.03, so a few passes); vendor
        pantographs then settle before t = 0 (`_settle`). How it was found: `info()`."""
        cat_params = dict(self.catenary_parameters)
        cat_params.setdefault("time_step", time_step_s)
        self.cat.set_parameters(cat_params)
        self.cat.enter_initialization(0.0)
        height = (self.cat.get_real(["nominal_contact_wire_height"])[0]
                  if "nominal_contact_wire_height" in self.cat.variables else None)
        for k, p in enumerate(self.pans):
            params = dict(self.pantograph_parameters[k])
            if height is not None and "working_height" in p.variables:
                params.setdefault("working_height", height)
            p.set_parameters(params)
            p.enter_initialization(-SETTLE_S if k in self.settled else 0.0)
        f = self._initial_fixed_point(x, speed)
        if self.settled:
            f = self._settle(x, speed, time_step_s, f)
        else:
            self.start_record = {"method": "fixed point of the FMUs' initial outputs in "
                                           "initialisation mode"}
        self.cat.exit_initialization()
        for k, p in enumerate(self.pans):
            if k not in self.settled:
                p.exit_initialization()
        self._outputs_after_start(x, speed, f)
        self.heads = np.array([p.get_real(["head_height"])[0] for p in self.pans])
        a = self.catenary_answer()
        return Tick(np.asarray(x, float), f, a.wire_height, a.wire_velocity, self.heads.copy(),
                    a.support_uplift)

    def _initial_fixed_point(self, x, speed) -> np.ndarray:
        """The catenary's statics and the pantographs' initial outputs, iterated."""
        P = self.n_pantographs
        f = np.zeros(P)
        for _ in range(STATIC_PASSES):
            self.cat.set_real(*self._catenary_inputs(x, speed, f, np.zeros(P)))
            w = self.cat.get_real([f"{s}.wire_height" for s in self.slots])
            if not all(math.isfinite(v) for v in w):
                raise SlaveError("the catenary could not set up its static start (see its log)",
                                 "catenary", self.cat.last_log_lines())
            for k, p in enumerate(self.pans):
                p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
                           [w[k], 0.0, speed, 0.0])
            f_new = np.array([p.get_real(["contact_force"])[0] for p in self.pans])
            for k, p in enumerate(self.pans):
                if not math.isfinite(f_new[k]):
                    raise SlaveError("the pantograph could not set up its static start (see its "
                                     "log)", p.name, p.last_log_lines())
            converged = np.max(np.abs(f_new - f)) < 1e-9
            f = f_new
            if converged:
                break
        return f

    def _settle(self, x, speed, dt, f) -> np.ndarray:
        """Vendor pantographs settle before t = 0: from t = -SETTLE_S they step (the run's step)
        on a held wire whose height follows the catenary's statics under their force with a lag
        of SETTLE_LAG_S (w' = (w_static(f) - w) / lag, w_static linearised with the statics'
        compliance and re-linearised every SETTLE_UPDATE_S), while the catenary stays in
        initialisation mode. The lag keeps the loop stable: handed over at once, the wire's
        static compliance (~0.4 mm/N) times the contact stiffness (~50 N/mm) is ~20 and the
        pantograph would bounce off. Works for FMI 2.0 and 3.0 FMUs with or without state
        get/set: their clock simply starts earlier."""
        P = self.n_pantographs
        others = [k for k in range(P) if k not in self.settled]
        for k in self.settled:
            self.pans[k].exit_initialization()

        def statics(force):
            self.cat.set_real(*self._catenary_inputs(x, speed, force, np.zeros(P)))
            return np.array(self.cat.get_real([f"{s}.wire_height" for s in self.slots]))

        f0, f_ref = f.copy(), f.copy()
        w_ref = statics(f_ref)
        G = np.empty((P, P))  # the statics' compliance at the pantographs, m/N
        for k in range(P):
            G[:, k] = (statics(f_ref + SETTLE_PROBE_N * np.eye(P)[k]) - w_ref) / SETTLE_PROBE_N
        w = w_ref.copy()
        n_steps = int(round(SETTLE_S / dt))
        per_update = max(1, int(round(SETTLE_UPDATE_S / dt)))
        relax = min(1.0, dt / SETTLE_LAG_S)
        change, f_update = math.inf, f.copy()
        for j in range(n_steps):
            for k in self.settled:
                p = self.pans[k]
                p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
                           [w[k], 0.0, speed, 0.0])
                p.do_step(-SETTLE_S + j * dt, dt)
                f[k] = p.get_real(["contact_force"])[0]
                if not math.isfinite(f[k]):
                    raise SlaveError("the pantograph's force is not finite while it settles "
                                     "before the run (see its log)", p.name, p.last_log_lines())
            w += relax * (w_ref + G @ (f - f_ref) - w)
            if (j + 1) % per_update == 0 or j == n_steps - 1:
                f_ref, w_ref = f.copy(), statics(f)  # re-linearised (droppers may slacken)
                for k in others:  # the pantographs that stay in initialisation follow
                    self.pans[k].set_real(["wire_height", "wire_velocity", "speed",
                                           "wire_height_rate"], [w_ref[k], 0.0, speed, 0.0])
                    f[k] = self.pans[k].get_real(["contact_force"])[0]
                change, f_update = float(np.max(np.abs(f - f_update))), f.copy()
        statics(f)  # the catenary's start: its statics under the settled forces
        self.start_record = {
            "method": f"vendor pantographs {[k + 1 for k in self.settled]} settled from "
                      f"t = -{SETTLE_S:g} s to 0 on a wire following the catenary's statics "
                      f"under their force with a {SETTLE_LAG_S:g} s lag (the catenary in "
                      "initialisation mode)",
            "initial_force_N": f0.tolist(), "settled_force_N": f.tolist(),
            "last_change_N": change, "settled": change < SETTLED_N,
            "wire_lag_m": (w - w_ref).tolist()}
        return f

    def _catenary_inputs(self, x, speed, f, rate):
        """The catenary's input names and values (in the run only the names are used: `fast`
        setters)."""
        names, values = [], []
        for k, s in enumerate(self.slots):
            names += [f"{s}.x", f"{s}.speed", f"{s}.force", f"{s}.force_rate"]
            values += [x[k], speed, f[k], rate[k]]
        return names, values

    def _outputs_after_start(self, x, speed, f):
        """The supports and the catenary's output layout, with one setter and one getter for
        the run (the prediction outputs only where they are read)."""
        P = self.n_pantographs
        self.n_supports = int(self.cat.get_integer(["n_supports"])[0])
        self.support_x_m = np.array(self.cat.get_real(
            [f"support_{j + 1}.x" for j in range(self.n_supports)]), float)
        names = ([f"{s}.wire_height" for s in self.slots]
                 + [f"{s}.wire_velocity" for s in self.slots])
        if self._prediction:
            names += ([f"{s}.wire_height_free" for s in self.slots]
                      + [f"{s}.compliance_{j + 1}" for s in self.slots for j in range(P)])
        names += [f"support_{j + 1}.uplift" for j in range(self.n_supports)]
        self._answer_names = names
        self._set_cat = self.cat.fast(self._catenary_inputs(x, speed, f, np.zeros(P))[0])[0]
        self._get_cat = self.cat.fast(names)[1]

    def info(self) -> dict:
        """What the system tells about the line (for the run record and v/c) and how the
        static start was found."""
        out: dict[str, Any] = {"static_start": dict(self.start_record)}
        if "contact_wire_wave_speed" in self.cat.variables:
            out["wave_speed_m_s"] = self.cat.get_real(["contact_wire_wave_speed"])[0]
        return out

    # -- stepping -------------------------------------------------------------------------------
    def catenary_answer(self, values=None) -> CatenaryAnswer:
        """The catenary's outputs by name (read now when `values` is None)."""
        P = self.n_pantographs
        if values is None:
            values = self.cat.get_real(self._answer_names)
        total = sum(values) if isinstance(values, list) else float(np.sum(values))
        vals = np.array(values, float)
        if self._prediction:
            free = vals[2 * P:3 * P]
            G = vals[3 * P:3 * P + P * P].reshape(P, P)
            uplift = vals[3 * P + P * P:]
        else:
            free = G = None
            uplift = vals[2 * P:]
        return CatenaryAnswer(vals, vals[:P], vals[P:2 * P], free, G, uplift, total)

    def step_catenary(self, t, dt, x, speed, f, rate) -> CatenaryAnswer:
        """One catenary step from positions x with the force f and its rate over the step."""
        cat_in = [val for xk, fk, rk in zip(x.tolist(), f.tolist(), rate.tolist())
                  for val in (xk, speed, fk, rk)]
        try:
            self._set_cat(cat_in)
            self.cat.raw_step(t, dt)
            return self.catenary_answer(self._get_cat())
        except SlaveError:
            raise
        except Exception as exc:
            raise self.cat.error(f"step at t = {t:.6f} s", exc) from None

    def step_pantographs(self, t, dt, w, wv, w_rate, speed) -> np.ndarray:
        """An explicit step of every pantograph: the wire height given at the step start with
        a rate over the step (0: held); their end forces (head heights kept in `heads`)."""
        f = np.empty(self.n_pantographs)
        for k, p in enumerate(self.pans):
            p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
                       [w[k], wv[k], speed, w_rate[k]])
            p.do_step(t, dt)
            f[k], self.heads[k] = p.get_real(["contact_force", "head_height"])
        return f

    def non_finite(self, t: float, answer: CatenaryAnswer, forces) -> SlaveError:
        """The error for non-finite outputs after a step, naming each FMU and variable."""
        nan_pans = [k for k, f in enumerate(forces) if not math.isfinite(f)]
        bad = [f"{self.pans[k].name}.contact_force = {forces[k]}" for k in nan_pans]
        bad += [f"catenary.{n} = {v}" for n, v in zip(self._answer_names, answer.values)
                if not math.isfinite(v)]
        culprit = self.pans[nan_pans[0]] if nan_pans else self.cat
        shown = ", ".join(bad[:6]) + (f" and {len(bad) - 6} more" if len(bad) > 6 else "")
        return SlaveError(f"non-finite output at t = {t:.4f} s: {shown}", culprit.name,
                          culprit.last_log_lines())

    def read_heads(self) -> None:
        self.heads = np.array([p.get_real(["head_height"])[0] for p in self.pans])

    def set_uplift_change(self, k: int, value: float) -> None:
        """The manipulator's input: pantograph k's change of its static uplift."""
        self.pans[k].set_real(["uplift_change"], [float(value)])

    def close(self) -> None:
        for s in [self.cat, *self.pans]:
            s.terminate()

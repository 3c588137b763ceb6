"""`Pantograph`: the lumped pantograph model core as an FMI 2.0 co-simulation slave (pythonfmu).

A thin adapter over `create_pantograph(config)` of the bundled core. Built by
`orchestrator/build/fmus.py` (`ocl-cosim build-fmus`), which ships this script with a copy of
the `pantograph_fmu` package named `ocl_pantograph_core`, the slave kit (the FMI plumbing both
FMUs share, `orchestrator/build/slave_kit.py`) named `ocl_pantograph_kit` (unique module names:
FMI_NOTES.md) and `ocl_build.json`. This module never imports a host's `pantograph_fmu`.
Variables and units are in docs/fmus.md.

Parameters: `preset` names a built-in parameter set; every other parameter overrides the preset
only if it was set (tracked by the variable setters, not by comparing with start values). Before
initialisation the parameter getters show the value that will be used.

Call order (FMI 2.0 CS): instantiate (`__init__`: declarations only; it also runs at build time
and on every reset) -> set parameters and initial inputs -> enter initialisation mode -> outputs
may be read: the static contact against the current `wire_height` and `speed` is solved on first
use and again when they change -> exit initialisation mode (the same) -> repeatedly set inputs,
`do_step`, get outputs. A bad parameter is reported in the log, naming it; outputs read in
initialisation mode are then NaN and exit initialisation mode fails with fmi2Fatal (the kit's
`fatal_exit`, docs/fmus.md "Errors"). The FMI plumbing (life cycle, guarded
calls, failure values, state bytes) is the kit's `kit.Slave`; this module declares the
variables, sets the model up, steps it and says what its state is.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.variables import String

CORE = "ocl_pantograph_core"  # the bundled copy of pantograph_fmu
KIT = "ocl_pantograph_kit"  # the bundled copy of the slave kit
DEFAULT_PRESET = "en50318-2002"


# This FMU's copy of the slave kit: the file beside this script, imported under the FMU's own kit
# name, never a module of that name imported before (the host's, another build's). pythonfmu
# 0.7.0 runs this file again in this module's namespace for every instance it creates (to find
# the slave class), when the first extraction may be gone: the module keeps the kit it has.
if "kit" not in globals():
    _spec = importlib.util.spec_from_file_location(KIT, Path(__file__).with_name(KIT + ".py"))
    sys.modules[KIT] = kit = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(kit)
Real, Integer = kit.Real, kit.Integer  # with the unit, min and max pythonfmu does not write

# PantographParams field -> FMI parameter prefix (mass_1 is masses_kg[0], ...)
_CHAIN = (("masses_kg", "mass"), ("stiffness_N_per_m", "stiffness"),
          ("damping_Ns_per_m", "damping"))
_AERO = ("aero_c2", "aero_c1", "aero_c0")
# core keys -> FMI parameter names in error messages
_KEY_NAMES = {"static_force_N": "static_force", "contact_stiffness_N_per_m": "contact_stiffness",
              "aero_mass_index": "aero_mass", "aero_coefficients": "aero_c2/aero_c1/aero_c0",
              "max_substep_s": "max_substep"}


class Pantograph(kit.Slave):
    author = "ocl-cosim"
    description = ("Lumped 2- or 3-mass pantograph with static and aerodynamic uplift in "
                   "penalty contact with the contact wire (seed Eq. 11)")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)
    STATE_ARRAYS = ("_inputs", "_outputs")  # saved with the state

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = kit.bundled_core(self.resources, CORE)
        self._params: dict = {}  # the parameters that were set (they override the preset)
        self._preset_cache: dict = {}
        self._model = None
        self._model_key = None
        self._start_key = None
        # inputs, then outputs: contact_force, head_height, head_velocity, contact_force_rate
        # wire_height, wire_velocity, speed, wire_height_rate, wire_height_free, wire_compliance,
        # uplift_change
        self._inputs = np.array([5.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        self._outputs = np.zeros(4)
        self._declare()

    # -- declarations ---------------------------------------------------------------------------
    def _declare(self):
        self._parameter(String, "preset", "Built-in parameter set (en50318-2002, dsa380, "
                        "benchmark-3mass); the other parameters override it only when set")
        self._parameter(Integer, "n_masses", "Number of masses, 2 or 3 (0: as the preset; "
                        "another number needs every mass_i, stiffness_i, damping_i set)",
                        min=0, max=3)
        for i in (1, 2, 3):
            below = "the roof" if i == 3 else f"mass {i + 1} (or the roof, if mass {i} is lowest)"
            self._parameter(Real, f"mass_{i}", f"Mass {i}, head first" + (
                " (three-mass pantographs only; 0 when not used)" if i == 3 else ""),
                unit="kg", min=0.0)
            self._parameter(Real, f"stiffness_{i}", f"Spring from mass {i} to {below}",
                            unit="N/m", min=0.0)
            self._parameter(Real, f"damping_{i}", f"Damper from mass {i} to {below}",
                            unit="N.s/m", min=0.0)
        self._parameter(Real, "static_force", "Static uplift force F0 on the lowest mass (the "
                        "static contact force at the working height)", unit="N", min=0.0)
        self._parameter(Real, "aero_c2", "Aerodynamic uplift F_aero = c2 v^2 + c1 v + c0, v "
                        "in km/h: coefficient c2", unit="N/(km/h)^2")
        self._parameter(Real, "aero_c1", "Aerodynamic uplift: coefficient c1", unit="N/(km/h)")
        self._parameter(Real, "aero_c0", "Aerodynamic uplift: coefficient c0", unit="N")
        self._parameter(Integer, "aero_mass", "Mass the aerodynamic uplift acts on, 1-based "
                        "(1: head; 0: none)", min=0, max=3)
        self._parameter(Real, "contact_stiffness", "Penalty contact stiffness k_s (seed Eq. "
                        "11)", unit="N/m", min=0.0)
        self._parameter(Real, "working_height", "Wire height at which the static contact "
                        "force is F0 + F_aero (0: the wire height at initialisation)", unit="m",
                        min=0.0)
        self._parameter(Real, "max_substep", "Longest integration sub-step", unit="s", min=0.0)
        for i, (name, unit, description) in enumerate((
                ("wire_height", "m", "Contact-wire height at the head at the start of the step"),
                ("wire_velocity", "m/s", "Vertical velocity of the contact wire at the head"),
                ("speed", "m/s", "Train speed (enters the aerodynamic uplift)"),
                ("wire_height_rate", "m/s", "Rate of the wire height over the step (at its "
                 "end: wire_height + wire_height_rate * h; 0: held)"),
                ("wire_height_free", "m", "With wire_compliance > 0: the catenary's predicted "
                 "wire height at the step end if this pantograph's end force were zero"),
                ("wire_compliance", "m/N", "The catenary's step compliance at the head: when > 0 "
                 "the wire height at the step end is wire_height_free + wire_compliance * "
                 "contact_force, and the contact is solved implicitly with it (0: off)"),
                ("uplift_change", "N", "Change of the static uplift force from static_force, "
                 "from the next step on (a manipulator: a scenario event or a controller; the "
                 "static start is always at static_force)"))):
            self._input(name, self._inputs, i, unit, description)
        for i, (name, unit, description) in enumerate((
                ("contact_force", "N", "Contact force pushing the wire up (>= 0)"),
                ("head_height", "m", "Height of the pantograph head"),
                ("head_velocity", "m/s", "Vertical velocity of the head, upward positive"),
                ("contact_force_rate", "N/s", "Mean rate of the contact force over the last "
                 "step (for masters that extrapolate inputs)"))):
            self._output(name, self._outputs, i, description, unit=unit)

    # -- parameter values -----------------------------------------------------------------------
    def _parameter_value(self, name):
        """A parameter's value: as set, else what the model uses (or will use: the preset's)."""
        if name in self._params:
            return self._params[name]
        if name == "preset":
            return DEFAULT_PRESET
        if name in ("n_masses", "working_height"):
            return 0
        if name == "max_substep":
            return self._core.DEFAULT_MAX_SUBSTEP_S
        params = self._model.params if self._mode == kit.STEPPING else self._preset()
        if params is None:
            return math.nan
        prefix, _, index = name.rpartition("_")
        for field, fmi in _CHAIN:
            if prefix == fmi:
                values = getattr(params, field)
                return values[int(index) - 1] if int(index) <= len(values) else 0.0
        if name in _AERO:
            return params.aero_coefficients[_AERO.index(name)]
        if name == "aero_mass":
            return 0 if params.aero_mass_index is None else params.aero_mass_index + 1
        return {"static_force": params.static_force_N,
                "contact_stiffness": params.contact_stiffness_N_per_m}[name]

    def _preset(self):
        name = self._params.get("preset", DEFAULT_PRESET)
        if name not in self._preset_cache:
            try:
                self._preset_cache[name] = self._core.load_preset(name)
            except self._core.PantographParameterError:
                self._preset_cache[name] = None
        return self._preset_cache[name]

    def _config(self) -> dict:
        """create_pantograph's configuration: the preset and the parameters that were set."""
        s, core = self._params, self._core
        preset = s.get("preset", DEFAULT_PRESET)
        base = core.load_preset(preset)
        n = s.get("n_masses", 0) or base.n_masses
        if n not in (2, 3):
            raise core.PantographParameterError(
                f"n_masses: expected 0 (as the preset), 2 or 3, got {s['n_masses']!r}",
                key="n_masses")
        config = {"preset": preset}
        for field, fmi in _CHAIN:
            values = list(getattr(base, field)) if n == base.n_masses else [None] * n
            touched = n != base.n_masses
            for i in range(3):
                name = f"{fmi}_{i + 1}"
                if name not in s:
                    continue
                if i >= n:
                    raise core.PantographParameterError(
                        f"{name}: set, but the pantograph has {n} masses (set n_masses = "
                        f"{i + 1} to use it)", key=name)
                values[i], touched = s[name], True
            if None in values:
                missing = f"{fmi}_{values.index(None) + 1}"
                raise core.PantographParameterError(
                    f"{missing}: expected a value: n_masses = {n} differs from the "
                    f"{base.n_masses} masses of preset {preset!r}, so every {fmi}_1..{fmi}_{n} "
                    "must be set", key=missing)
            if touched:
                config[field] = values
        if "static_force" in s:
            config["static_force_N"] = s["static_force"]
        if any(name in s for name in _AERO):
            config["aero_coefficients"] = [s.get(name, base.aero_coefficients[i])
                                           for i, name in enumerate(_AERO)]
        if "aero_mass" in s:
            if not 0 <= s["aero_mass"] <= n:
                raise core.PantographParameterError(
                    f"aero_mass: expected 0 (none) or a mass 1..{n}, got {s['aero_mass']!r}",
                    key="aero_mass")
            config["aero_mass_index"] = s["aero_mass"] - 1 if s["aero_mass"] else None
        if "contact_stiffness" in s:
            config["contact_stiffness_N_per_m"] = s["contact_stiffness"]
        if "max_substep" in s:
            config["max_substep_s"] = s["max_substep"]
        working = s.get("working_height", 0.0)
        if not (math.isfinite(working) and working >= 0.0):
            raise core.PantographParameterError(
                f"working_height: expected a height >= 0 m (0: the wire height at "
                f"initialisation), got {working!r}", key="working_height")
        return config

    # -- set-up ---------------------------------------------------------------------------------
    def _ensure_model(self):
        set_key = repr(sorted(self._params.items()))  # cheap: rollbacks call this every trial
        if self._model is not None and set_key == getattr(self, "_set_key", None):
            return self._model
        try:
            config = self._config()
            key = json.dumps(config, sort_keys=True)
            if self._model is None or key != self._model_key:
                self._model = self._core.core.create_pantograph(config)
                self._model_key, self._start_key = key, None
            self._set_key = set_key
        except self._core.PantographParameterError as exc:
            self._fail(_fmi_names(str(exc), exc.key))
        return self._model

    def _static_start(self):
        """The static contact against the current wire height and speed (when they changed)."""
        model = self._ensure_model()
        key = (self._inputs[0], self._inputs[2], self._model_key)
        if key == self._start_key:
            return
        working = self._params.get("working_height", 0.0)
        try:
            model.initialize(self._inputs[0], self._inputs[2],
                             working_height=working if working > 0.0 else None)
        except ValueError as exc:
            self._fail(f"static start failed (wire_height = {self._inputs[0]!r} m, speed = "
                       f"{self._inputs[2]!r} m/s): {exc}")
        self._start_key = key
        self._copy_outputs()
        self._outputs[3] = 0.0

    def _copy_outputs(self):
        m = self._model
        self._outputs[:3] = (m.contact_force, m.head_height, m.head_velocity)

    # -- stepping -------------------------------------------------------------------------------
    def _advance(self, current_time: float, step_size: float) -> bool:
        w, wv, speed, rate, w_free, compliance, change = self._inputs.tolist()
        before = self._outputs[0]
        try:
            self._model.uplift_change = change
            if compliance > 0.0:
                self._model.step_against(step_size, w, wv, speed, w_free, compliance)
            else:
                self._model.step(step_size, w, wv, speed, wire_height_end=w + rate * step_size)
        except Exception as exc:  # e.g. non-finite inputs
            return self._step_failed(current_time, step_size, exc)
        self._copy_outputs()
        self._outputs[3] = (self._outputs[0] - before) / step_size
        return True

    # -- state (rollback and serialisation of the whole model, not only the variables) ----------
    def _save_model_state(self) -> dict:
        if self._model is None or self._start_key is None:
            return {}
        st = self._model.get_state()
        return {f"core.{name}": getattr(st, name) for name in _STATE_FIELDS}

    def _restore_model_state(self, state: dict):
        if "core.time" in state:
            self._ensure_model().set_state(self._core.PantographState(
                **{name: state[f"core.{name}"] for name in _STATE_FIELDS}))
            self._start_key = (self._inputs[0], self._inputs[2], self._model_key)


_STATE_FIELDS = ("time", "time_error", "reference_height", "roof_preload", "displacements",
                 "velocities", "accelerations", "in_contact", "contact_force", "wire_height",
                 "wire_velocity", "speed")


def _fmi_names(message: str, key: str | None) -> str:
    """A core message with its parameter key replaced by the FMI parameter name."""
    for field, fmi in _CHAIN:
        message = re.sub(re.escape(field) + r"\[(\d)\]",
                         lambda m, fmi=fmi: f"{fmi}_{int(m.group(1)) + 1}", message)
    for core_key, name in _KEY_NAMES.items():
        message = message.replace(core_key, name)
    return " ".join(message.split())

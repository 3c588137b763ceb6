"""`Catenary`: the catenary model core as an FMI 2.0 co-simulation slave (pythonfmu).

A thin adapter over `CatenaryStepper(create_catenary(config), K)` of the bundled core. Built by
`orchestrator/build/fmus.py` (`ocl-cosim build-fmus`), which ships this script with a copy of the
`catenary_fmu` package named `ocl_catenary_core`, the slave kit (the FMI plumbing both FMUs
share, `orchestrator/build/slave_kit.py`) named `ocl_catenary_kit` (unique module names:
FMI_NOTES.md) and `ocl_build.json` (the slot count K, the support channel count S and the source
hashes). This module never imports a host's `catenary_fmu`. Variables, units and the coupling
recipe are in docs/fmus.md.

Call order (FMI 2.0 CS): instantiate (`__init__`: declarations only, no model work: it also runs
at build time and on every reset) -> set parameters and initial inputs -> enter initialisation
mode -> outputs may be read: form-finding and the static start under the current inputs run on
first use and again when an input or parameter changed -> exit initialisation mode (the same, if
not done yet) -> repeatedly set inputs, `do_step`, get outputs. A bad parameter is reported in the log, naming it; outputs read in
initialisation mode are then NaN and exit initialisation mode fails with fmi2Fatal (the kit's
`fatal_exit`, docs/fmus.md "Errors").
The FMI plumbing (life cycle, guarded calls, failure values, state bytes) is the kit's
`kit.Slave`; this module declares the variables, sets the model up, steps it and says what its
state is.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import logging
import math
import sys
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, String

CORE = "ocl_catenary_core"  # the bundled copy of catenary_fmu
KIT = "ocl_catenary_kit"  # the bundled copy of the slave kit
DEFAULT_SLOTS, DEFAULT_SUPPORTS = 2, 32


# This FMU's copy of the slave kit: the file beside this script, imported under the FMU's own kit
# name, never a module of that name imported before (the host's, another build's). pythonfmu
# 0.7.0 runs this file again in this module's namespace for every instance it creates (to find
# the slave class), when the first extraction may be gone: the module keeps the kit it has.
if "kit" not in globals():
    _spec = importlib.util.spec_from_file_location(KIT, Path(__file__).with_name(KIT + ".py"))
    sys.modules[KIT] = kit = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(kit)
Real, Integer = kit.Real, kit.Integer  # with the unit, min and max pythonfmu does not write

# FMI parameter -> CatenaryConfig key, for set-up and for naming a bad value in messages
CONFIG_KEYS = {"line": "line", "presag_per_mille": "presag_per_mille",
               "contact_wire_tension": "contact_wire_tension_N",
               "messenger_wire_tension": "messenger_wire_tension_N",
               "element_length": "element_length_m", "time_step": "time_step_s",
               "rho_inf": "rho_inf", "model": "model",
               "contact_wire_shape": "contact_wire_shape"}


class Catenary(kit.Slave):
    author = "ocl-cosim"
    description = ("Overhead contact line (catenary) FE model with pre-sag form-finding; K "
                   "pantograph load slots with a one-step prediction for implicit coupling")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)
    # every variable array: saved with the state
    STATE_ARRAYS = ("_x", "_speed", "_force", "_force_rate", "_wire_height", "_wire_velocity",
                    "_wire_height_rate", "_w_free", "_compliance", "_n_supports", "_support_x",
                    "_uplift", "_calculated")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = kit.bundled_core(self.resources, CORE).core
        K, S = self.n_slots, self.n_channels = kit.build_counts(
            self.resources, {"slots": DEFAULT_SLOTS, "supports": DEFAULT_SUPPORTS},
            "slot and support counts")
        self._params = {"line": "en50318-2002", "presag_from_line": True,
                        "presag_per_mille": 0.0, "contact_wire_tension": 0.0,
                        "messenger_wire_tension": 0.0, "element_length": 1.0,
                        "time_step": 0.001, "rho_inf": 1.0, "model": "full",
                        "contact_wire_shape": ""}
        self._params.update({f"pantograph_{k + 1}.start_force": 0.0 for k in range(K)})
        self._stepper = None
        self._model_key = None  # the parameters the stepper was set up with
        self._start_key = None  # the inputs of the static start
        self._prediction_copied = True  # nothing to copy before the first start
        # inputs (start of the step) and outputs (end of the last step), updated in place
        self._x, self._speed, self._force, self._force_rate = (np.zeros(K) for _ in range(4))
        self._wire_height, self._wire_velocity, self._wire_height_rate, self._w_free = (
            np.zeros(K) for _ in range(4))
        self._compliance = np.zeros((K, K))
        self._n_supports = np.zeros(1, dtype=np.int64)
        self._support_x, self._uplift = np.zeros(S), np.zeros(S)
        self._calculated = np.zeros(3)  # line length, nominal contact-wire height, wave speed
        self._declare_parameters()
        self._declare_slots()
        self._declare_supports()

    # -- declarations ---------------------------------------------------------------------------
    def _declare_parameters(self):
        self._parameter(String, "line", "Line definition: a preset name (en50318-2002, "
                        "benchmark-2018-type, seed-base, seed-low, seed-high; shipped in the "
                        "FMU) or the path of a line definition TOML file")
        self._parameter(Boolean, "presag_from_line",
                        "true: the pre-sag of the line definition; false: presag_per_mille")
        self._parameter(Real, "presag_per_mille", "Contact-wire pre-sag at mid-span, per mille "
                        "of the span length (used when presag_from_line is false)",
                        unit="permille", min=0.0)
        self._parameter(Real, "contact_wire_tension", "Contact-wire tension (0: as the line "
                        "definition says)", unit="N", min=0.0)
        self._parameter(Real, "messenger_wire_tension", "Messenger-wire tension (0: as the "
                        "line definition says)", unit="N", min=0.0)
        self._parameter(Real, "element_length", "Target finite-element length of the wires",
                        unit="m", min=0.0)
        self._parameter(Real, "time_step", "Integration step; also the step the prediction "
                        "outputs (wire_height_free, compliance_j) are made for", unit="s",
                        min=0.0)
        self._parameter(String, "model", "The catenary model: full (the finite-element "
                        "reference), modal (taut modes below a cut-off, the droppers' release "
                        "shapes, residual flexibility) or window (the full mesh in a window "
                        "moving with the pantographs, coarser elsewhere: a cost that hardly "
                        "grows with the line); docs/fast_catenary.md")
        self._parameter(String, "contact_wire_shape", "The contact wire between droppers: "
                        "empty (as the line definition says), sagging (its weight where it is: "
                        "a few mm of sag, as a real wire) or straight (its weight carried at the "
                        "droppers and supports; for studies: docs/statics.md)")
        self._parameter(Real, "rho_inf", "Generalised-alpha spectral radius at infinite "
                        "frequency (1: trapezoidal rule, no numerical damping)", unit="1",
                        min=0.0, max=1.0)
        for name, index, unit, description in (
                ("line_length", 0, "m", "Length of the line from its first to its last support"),
                ("nominal_contact_wire_height", 1, "m",
                 "Design contact-wire height at the supports (a pantograph's working height)"),
                ("contact_wire_wave_speed", 2, "m/s",
                 "Transverse wave speed of the contact wire, sqrt(T / m'); v / c bounds what "
                 "a line can carry")):
            self.register_variable(Real(
                name, causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                description=description, unit=unit, getter=self._calculated_getter(index)))

    def _declare_slots(self):
        for k in range(self.n_slots):
            p = f"pantograph_{k + 1}"
            self._parameter(Real, f"{p}.start_force", f"Slot {k + 1}: the force of the static "
                            "start when > 0 (0: the input force); for masters that cannot "
                            "iterate the start with a pantograph that reports no force in "
                            "initialisation (an SSP archive's vendor pantograph)", unit="N",
                            min=0.0)
            self._input(f"{p}.x", self._x, k, "m", f"Slot {k + 1}: position along the line at "
                        "the start of the step (at its end: x + speed * h)")
            self._input(f"{p}.speed", self._speed, k, "m/s",
                        f"Slot {k + 1}: speed along the line over the step")
            self._input(f"{p}.force", self._force, k, "N", f"Slot {k + 1}: contact force "
                        "pushing the wire up at the start of the step (0: unused slot)")
            self._input(f"{p}.force_rate", self._force_rate, k, "N/s", f"Slot {k + 1}: rate of "
                        "the contact force over the step (at its end: force + force_rate * h)")
        for k in range(self.n_slots):
            p = f"pantograph_{k + 1}"
            self._output(f"{p}.wire_height", self._wire_height, k,
                         f"Slot {k + 1}: contact-wire height at the slot", unit="m")
            self._output(f"{p}.wire_velocity", self._wire_velocity, k,
                         f"Slot {k + 1}: vertical velocity of the contact wire at the slot",
                         unit="m/s")
            self._output(f"{p}.wire_height_rate", self._wire_height_rate, k,
                         f"Slot {k + 1}: mean rate of the wire height at the moving slot over "
                         "the last step (for masters that extrapolate inputs)", unit="m/s")
            self._output(f"{p}.wire_height_free", self._w_free, k,
                         f"Slot {k + 1}: predicted wire height at the end of a next step of "
                         "time_step if every slot's end force were zero", unit="m",
                         refresh=self._copy_prediction)
            for j in range(self.n_slots):
                self._output(f"{p}.compliance_{j + 1}", self._compliance[k], j,
                             f"Slot {k + 1}: predicted change of its end-of-step wire height "
                             f"per newton of slot {j + 1}'s end-of-step force", unit="m/N",
                             refresh=self._copy_prediction)

    def _declare_supports(self):
        self._output("n_supports", self._n_supports, 0, "Number of support channels in use (the "
                     f"line's supports, at most {self.n_channels})", kind=Integer,
                     variability=Fmi2Variability.discrete)
        for j in range(self.n_channels):
            self._output(f"support_{j + 1}.x", self._support_x, j,
                         f"Support {j + 1}: position along the line (0 when unused)",
                         variability=Fmi2Variability.discrete, unit="m")
            self._output(f"support_{j + 1}.uplift", self._uplift, j,
                         f"Support {j + 1}: uplift of the contact wire at the steady arm from "
                         "its static position (0 when unused)", unit="m")

    def _calculated_getter(self, index):
        def get():
            if self._mode == kit.INITIALIZING:
                self._model()
            return self._calculated[index]
        return get

    # -- set-up ---------------------------------------------------------------------------------
    def _config(self) -> dict:
        p = self._params
        config = {key: p[name] for name, key in CONFIG_KEYS.items()}
        config["line"] = self._line_path(p["line"])
        if p["presag_from_line"]:
            config["presag_per_mille"] = None
        config["contact_wire_shape"] = p["contact_wire_shape"] or None
        return config

    def _line_path(self, line: str) -> str:
        """A relative line file that is not found from the working directory but is in this
        FMU's resources (an SSP archive's Catenary.fmu carries its line there: `resources/lines/`,
        orchestrator/runs/ssp.py) is taken from there; anything else as given."""
        path = Path(str(line))
        if self.resources and not path.is_absolute() and not path.exists():
            bundled = Path(self.resources) / path
            if bundled.is_file():
                return str(bundled)
        return line

    def _model(self):
        """The stepper for the current parameters: form-found on first use and again after a
        parameter changed."""
        key = tuple(sorted((k, v) for k, v in self._params.items()
                           if not k.endswith(".start_force")))  # not the model's
        if self._stepper is not None and key == self._model_key:
            return self._stepper
        core = self._core
        notes = _FmiNotes(self)  # the set-up's notes (a new line's modes) to the host's log too
        progress = logging.getLogger(importlib.import_module(CORE + ".cache").PROGRESS_LOGGER)
        progress.addHandler(notes)
        if progress.level == logging.NOTSET:  # in a host that set nothing: the notes pass
            progress.setLevel(logging.INFO)
        try:
            self._stepper = core.CatenaryStepper(core.create_catenary(self._config()),
                                                 self.n_slots)
        except core.CatenaryConfigError as exc:
            self._fail(_fmi_names(str(exc), self._params["line"]))
        except Exception as exc:  # form-finding or set-up failed: report, do not crash the host
            self._fail(f"set-up of line {self._params['line']!r} failed: "
                       f"{type(exc).__name__}: {exc}")
        finally:
            progress.removeHandler(notes)
        self._model_key, self._start_key = key, None
        info = self._stepper.dyn.info
        support_x = np.asarray(info["support_x_m"], float)
        used = min(support_x.size, self.n_channels)
        if support_x.size > self.n_channels:
            self.log(f"the line has {support_x.size} supports but this Catenary.fmu has "
                     f"{self.n_channels} support channels: uplift is reported at the first "
                     f"{used} (rebuild with `ocl-cosim build-fmus --supports "
                     f"{support_x.size}`)", Fmi2Status.warning)
        self._n_supports[0] = used
        self._support_x[:] = 0.0
        self._support_x[:used] = support_x[:used]
        self._calculated[:] = (info["length_m"], info["contact_wire_height_m"],
                               math.sqrt(info["contact_wire_tension_N"]
                                         / info["contact_wire_mass_kg_per_m"]))
        return self._stepper

    def _static_start(self):
        """Form-finding (when due) and the static deflection under the current inputs."""
        stepper = self._model()
        force = self._start_force()
        key = (self._x.tobytes(), force.tobytes(), self._speed.tobytes())
        if key == self._start_key:
            return
        try:
            stepper.initialize(self._x, force, self._speed)
        except Exception as exc:
            self._fail(f"static start failed (inputs pantograph_k.x = {self._x.tolist()} m, "
                       f"pantograph_k.force = {self._force.tolist()} N): {exc}")
        self._start_key = key
        self._wire_height_rate[:] = 0.0
        self._copy_outputs()

    def _start_force(self) -> np.ndarray:
        start = np.array([self._params[f"pantograph_{k + 1}.start_force"]
                          for k in range(self.n_slots)])
        return np.where(start > 0.0, start, self._force)

    def _copy_outputs(self):
        s = self._stepper
        self._wire_height[:] = s.wire_height
        self._wire_velocity[:] = s.wire_velocity
        self._prediction_copied = False  # copied when a prediction output is read
        used = int(self._n_supports[0])
        self._uplift[:used] = s.support_uplift()[:used]

    def _copy_prediction(self):
        """The next step's prediction into its outputs, once after each step (made by the stepper
        when first read, so masters that do not read it do not pay for it)."""
        if self._prediction_copied:
            return
        if self._stepper is not None:
            self._w_free[:], self._compliance[:] = self._stepper.prediction()
        self._prediction_copied = True

    # -- stepping -------------------------------------------------------------------------------
    def _advance(self, current_time: float, step_size: float) -> bool:
        try:
            self._stepper.do_step(step_size, self._x, self._speed, self._force,
                                  self._force_rate)
        except Exception as exc:  # e.g. non-finite inputs
            return self._step_failed(current_time, step_size, exc)
        # (new - old) / h in place: the numbers of the difference of a copy, without the copy
        np.subtract(self._stepper.wire_height, self._wire_height, out=self._wire_height_rate)
        self._wire_height_rate /= step_size
        self._copy_outputs()
        return True

    # -- state (rollback and serialisation of the whole model, not only the variables) ----------
    def _save_model_state(self) -> dict:
        if self._stepper is None or self._start_key is None:
            return {}
        # the stepper's state: (CatenaryState, arrays of the stepper's own...), flattened
        dyn, *arrays = self._stepper.get_state()
        state = {f"core.dyn.{f.name}": getattr(dyn, f.name) for f in dataclasses.fields(dyn)}
        state.update({f"core.{i}": a for i, a in enumerate(arrays)})
        state["core.count"] = len(arrays)
        return state

    def _restore_model_state(self, state: dict):
        if "core.dyn.u" in state:
            dyn = importlib.import_module(CORE + ".dynamics").CatenaryState(
                **{k[9:]: v for k, v in state.items() if k.startswith("core.dyn.")})
            arrays = [state[f"core.{i}"] for i in range(state["core.count"])]
            self._model().set_state((dyn, *arrays))
            self._start_key = (self._x.tobytes(), self._start_force().tobytes(),
                               self._speed.tobytes())
            self._prediction_copied = False  # the restored stepper predicts again when asked


class _FmiNotes(logging.Handler):
    """The core's notes on long set-up work into this FMU's log (pythonfmu hands the log to
    the host when the FMI call returns: a host that is not Python sees them after the set-up;
    the ocl-cosim command line, whose interpreter the FMU shares, prints them as they come)."""

    def __init__(self, slave):
        super().__init__(logging.INFO)
        self._slave = slave

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self._slave.log(record.getMessage(), Fmi2Status.ok)
        except Exception:  # noqa: BLE001 - a note must never fail the set-up
            self.handleError(record)


def _fmi_names(message: str, line: str) -> str:
    """A core message with its configuration keys replaced by the FMI parameter names."""
    for name, key in CONFIG_KEYS.items():
        if key != name:
            message = message.replace(key, name)
    if message.startswith("invalid line definition"):
        problems = message.split(":", 1)[1]
        message = (f"line: expected a preset name or the path of a valid line definition file, "
                   f"got {line!r}:{problems}")
    return " ".join(message.split())


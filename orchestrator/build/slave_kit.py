"""The FMI plumbing our two pythonfmu slaves share: the slave kit, copied into each FMU.

Nothing in the orchestrator imports this module, and the model packages never import the
orchestrator: `build/fmus.py` copies this file verbatim into each FMU's resources under a name
unique per FMU model (`ocl_catenary_kit.py`, `ocl_pantograph_kit.py`: two FMUs in one process
must not share a module, FMI_NOTES.md), and the slave script imports that copy from the file
beside it (the few lines at its top: this module cannot load itself), never a module of that
name the host or another build imported. It needs pythonfmu and numpy only and knows nothing of
the models.

What is in it: `Real` and `Integer` with the unit, min and max pythonfmu does not write;
`bundled_core`, the FMU's copy of its model package, guarded by build id; `ParameterError`;
`fmi_entry`, which keeps every exception away from pythonfmu (`failure_value`); and `Slave`, the
base class of a slave: the life-cycle modes, parameter / input / output declarations over plain
values and numpy arrays, the initialisation calls, `do_step`'s guards, pythonfmu's own calls
wrapped, the failure log, and the state (parameters, arrays and the model's own state, as npz
bytes).

A subclass (its class statement in the slave script, where pythonfmu looks for it) provides, in
the order they are called: `__init__` (declarations only: it also runs at build time and on
every reset), `_static_start()` (set-up and the static start when due; called by the outputs'
getters in initialisation mode and at `exit_initialization_mode`), `_advance(current_time,
step_size) -> bool` (one step, called by `do_step` once stepping is allowed; a step the model
cannot take returns `self._step_failed(...)`), `_save_model_state() -> dict` and
`_restore_model_state(state)` (the model's own state beyond parameters and arrays: rollback and
serialisation).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Integer as _Integer
from pythonfmu.variables import Real as _Real

BUILD_RECORD = "ocl_build.json"  # resources/ocl_build.json, written by build/fmus.py
INSTANTIATED, INITIALIZING, STEPPING = "instantiated", "initializing", "stepping"


# -- variables ----------------------------------------------------------------------------------
class Real(_Real):
    """pythonfmu's Real with the unit, min and max it does not write (build/fmus.py adds the
    UnitDefinitions they refer to)."""

    def __init__(self, name, unit=None, min=None, max=None, **kwargs):
        super().__init__(name, **kwargs)
        self._extra = {k: v for k, v in (("unit", unit), ("min", min), ("max", max))
                       if v is not None}

    def to_xml(self):
        node = super().to_xml()
        for key, value in self._extra.items():
            node.find("Real").set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


class Integer(_Integer):
    """pythonfmu's Integer with min and max."""

    def __init__(self, name, min=None, max=None, **kwargs):
        super().__init__(name, **kwargs)
        self._extra = {k: str(v) for k, v in (("min", min), ("max", max)) if v is not None}

    def to_xml(self):
        node = super().to_xml()
        for key, value in self._extra.items():
            node.find("Integer").set(key, value)
        return node


# -- the bundled model core ---------------------------------------------------------------------
def bundled_core(resources: str | None, name: str):
    """This FMU's copy of its model package, bundled as `name` (`ocl_catenary_core`, ...), with
    its `core` module imported.

    Python caches modules by name for the whole process. A copy imported by an earlier instance
    is reused unless its folder is gone (an importer deleted that extraction) or it belongs to
    another build of this FMU: then it is dropped and imported afresh from this FMU's resources.
    """
    here = Path(resources) / name if resources else None
    cached = sys.modules.get(name)
    if cached is not None and here is not None:
        there = Path(next(iter(cached.__path__)))
        if not there.is_dir() or _build_id(there.parent) != _build_id(here.parent):
            for module in [n for n in sys.modules if n == name or n.startswith(name + ".")]:
                del sys.modules[module]
            cached = None
    if cached is None and here is not None and (here / "__init__.py").is_file():
        spec = importlib.util.spec_from_file_location(
            name, here / "__init__.py", submodule_search_locations=[str(here)])
        package = importlib.util.module_from_spec(spec)
        sys.modules[name] = package
        spec.loader.exec_module(package)
    importlib.import_module(name + ".core")  # the package then has `core`
    return sys.modules[name]


def build_counts(resources: str | None, defaults: dict[str, int], what: str) -> tuple[int, ...]:
    """The counts fixed when the FMU was built (resources/ocl_build.json), in the order of
    `defaults` (record key -> the value used when the script runs outside an FMU); `what` names
    them in the message of an FMU whose record cannot be read."""
    if resources is None:
        return tuple(defaults.values())
    path = Path(resources) / BUILD_RECORD
    try:
        record = json.loads(path.read_text())
        return tuple(int(record[key]) for key in defaults)
    except (OSError, ValueError, KeyError) as exc:
        raise RuntimeError(f"{path}: cannot read the {what} of this FMU ({exc}); rebuild it with "
                           "`ocl-cosim build-fmus`") from None


def _build_id(folder: Path) -> str | None:
    try:
        return json.loads((folder / BUILD_RECORD).read_text())["digest"]
    except (OSError, ValueError, KeyError):
        return None


# -- failures -----------------------------------------------------------------------------------
class ParameterError(ValueError):
    """A parameter value the model cannot use; already logged, naming the FMI parameter."""


def failure_value(method_name: str, args: tuple):
    """What an FMI call returns after a failure it has logged (every call but
    `exit_initialization_mode`, which ends initialisation with fmi2Fatal: `fatal_exit`).
    pythonfmu 0.7.0 can answer only fmi2OK, fmi2Discard (`do_step` false) or fmi2Fatal (any
    exception), so a failed call says so in the log (at error level, naming the parameter) and
    returns normally; `do_step` then returns False (fmi2Discard), outputs read NaN."""
    if method_name == "do_step":
        return False
    if method_name.startswith("get_"):
        n = len(args[0]) if args else 0
        return {"get_real": [math.nan] * n, "get_integer": [0] * n, "get_boolean": [False] * n,
                "get_string": [""] * n}.get(method_name)
    return None


def fmi_entry(method):
    """An FMI call into the slave: an exception is logged (unless it was already, naming the
    parameter), remembered, and answered with `failure_value`; every later `do_step` fails."""
    @functools.wraps(method)
    def call(self, *args):
        try:
            return method(self, *args)
        except Exception as exc:
            if not isinstance(exc, ParameterError):
                self.log(f"{type(self).__name__}: {method.__name__} failed: "
                         f"{type(exc).__name__}: {exc}", Fmi2Status.error)
            self._failure = str(exc)
            return failure_value(method.__name__, args)
    return call


class InitializationFailed(RuntimeError):
    """Raised out of `exit_initialization_mode` into pythonfmu (which answers fmi2Fatal and logs
    this exception's repr at status Fatal): the FMU cannot start, and why."""


def _py_incref():
    """CPython's Py_IncRef through ctypes, or None where the interpreter's C API cannot be
    reached (then `fatal_exit` does not raise)."""
    try:
        import ctypes
        incref = ctypes.pythonapi.Py_IncRef
    except (ImportError, AttributeError, OSError):
        return None
    incref.argtypes, incref.restype = [ctypes.py_object], None
    return incref


def fatal_exit(slave, message: str) -> None:
    """End a failed initialisation with fmi2Fatal, the only status above fmi2Discard pythonfmu
    0.7.0 lets a slave return: fmi2Discard from `do_step` makes fmpy and other masters stop
    quietly, as if the FMU had asked to terminate (pythonfmu then reports terminated = true).

    pythonfmu 0.7.0's exception path (PySlaveInstance::handle_py_exception) has two defects this
    works around, read in its source and probed:
    - it forwards the queued log messages while the Python exception is still set (calling
      Python with an exception pending): the queue is emptied first, and its messages go into
      the exception's text, which pythonfmu logs at status Fatal;
    - it releases the slave instance, its log queue and its class once more than it owns them
      (cleanPyObject, then again at reset or fmi2FreeInstance): one reference to each is taken
      here that nobody owns, for pythonfmu's extra release to consume, so the objects die when
      the wrapper lets go of them, not before (a use after free that crashed hosts).
    pythonfmu also forwards log messages only while debug logging is on, against FMI 2.0
    (2.1.3: an error's message is expected to reach the user): the message is therefore also
    written to the host's standard error. Without the C API (no ctypes) the extra reference
    cannot be taken: the call then returns normally and the first `do_step` fails
    (fmi2Discard), as every other failed call. A slave called directly, not through the C
    wrapper (an in-process driver), gets the exception alone.

    The text: the error messages still queued (they name the parameter), else `message`."""
    errors = [m.msg for m in slave.log_queue if m.status >= Fmi2Status.error]
    text = "; ".join(dict.fromkeys(errors or [message]))  # in order, each once
    if not slave.under_pythonfmu_wrapper:  # called directly (an in-process driver): raise
        raise InitializationFailed(text)
    incref = _py_incref()
    if incref is None:
        return
    del slave.log_queue[:]
    for obj in (slave, slave.log_queue, type(slave)):
        incref(obj)
    print(f"[{type(slave).__name__} FMU, fatal] {text}", file=sys.stderr, flush=True)
    raise InitializationFailed(text)


# -- the slave ----------------------------------------------------------------------------------
class Slave(Fmi2Slave):
    """What both slaves share. Log messages start with the subclass's name (its model
    identifier); `self._mode` is INSTANTIATED, INITIALIZING or STEPPING; `self._params` holds
    parameter values by FMI name (what a parameter's setter stores; its getter reads
    `_parameter_value(name)`); the numpy arrays named in STATE_ARRAYS hold the inputs and
    outputs (updated in place) and are saved with the state."""

    STATE_ARRAYS: tuple[str, ...] = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._mode = INSTANTIATED
        self._params: dict = {}
        # pythonfmu's C wrapper passes its logger (a pointer); a direct caller does not
        self.under_pythonfmu_wrapper = "logger" in kwargs
        # the array-backed Real variables by value reference, (array, index, refresh), and
        # the plans of get_real / set_real by value-reference tuple (`_plan`)
        self._inputs_by_vr: dict = {}
        self._outputs_by_vr: dict = {}
        self._get_plans: dict = {}
        self._set_plans: dict = {}

    # -- declarations ---------------------------------------------------------------------------
    def _parameter(self, kind, name, description, **extra):
        """A parameter (variability fixed: set before or during initialisation)."""
        def set_(value):
            self._params[name] = value

        self.register_variable(kind(name, causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed, description=description,
                                    getter=lambda: self._parameter_value(name), setter=set_,
                                    **extra))

    def _parameter_value(self, name):
        return self._params[name]

    def _input(self, name, array, index, unit, description):
        """A continuous Real input: element `index` of `array`."""
        def set_(value):
            array[index] = value

        var = Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                   unit=unit, description=description, getter=lambda: array[index], setter=set_)
        self.register_variable(var)
        self._inputs_by_vr[var.value_reference] = (array, index, None)

    def _output(self, name, array, index, description, kind=Real,
                variability=Fmi2Variability.continuous, refresh=None, **extra):
        """An output: element `index` of `array`. Read in initialisation mode, it first brings
        the static start up to date (`_static_start`); `refresh`, if given, runs before every
        read (for values made only when asked for). A refresh must be idempotent until the
        next step or state change: `get_real` runs each refresh of a read once, before the
        values are gathered."""
        def get():
            if self._mode == INITIALIZING:
                self._static_start()
            if refresh is not None:
                refresh()
            return array[index]

        var = kind(name, causality=Fmi2Causality.output, variability=variability,
                   description=description, getter=get, **extra)
        self.register_variable(var)
        if kind is Real:
            self._outputs_by_vr[var.value_reference] = (array, index, refresh)

    # -- failures -------------------------------------------------------------------------------
    def _fail(self, message: str):
        """Log a failure at error level, naming the parameter, and abandon the call."""
        self.log(f"{type(self).__name__}: {message}", Fmi2Status.error)
        raise ParameterError(message)

    def _step_failed(self, current_time: float, step_size: float, exc: Exception) -> bool:
        """A step the model could not take (e.g. non-finite inputs): Discard, and say why."""
        self.log(f"{type(self).__name__}: step at t = {current_time:.6f} s (h = {step_size:g} s) "
                 f"failed: {type(exc).__name__}: {exc}", Fmi2Status.error)
        return False

    # -- FMI calls ------------------------------------------------------------------------------
    @fmi_entry
    def enter_initialization_mode(self):
        self._mode = INITIALIZING

    def exit_initialization_mode(self):
        """The static start (when due), then stepping; a failure here or in any call before it
        ends initialisation with fmi2Fatal and the message (`fatal_exit`)."""
        self._exit_initialization_mode()
        failure = getattr(self, "_failure", None)
        if failure:
            fatal_exit(self, f"{type(self).__name__}: cannot start: {failure}")

    @fmi_entry
    def _exit_initialization_mode(self):
        self._static_start()
        self._mode = STEPPING

    @fmi_entry
    def do_step(self, current_time: float, step_size: float) -> bool:
        name = type(self).__name__
        if getattr(self, "_failure", None):
            self.log(f"{name}: cannot step after the error: {self._failure}", Fmi2Status.error)
            return False
        if self._mode != STEPPING:
            self.log(f"{name}: do_step before exit_initialization_mode", Fmi2Status.error)
            return False
        return self._advance(current_time, step_size)

    # pythonfmu's own FMI calls, guarded like the ones above
    setup_experiment = fmi_entry(Fmi2Slave.setup_experiment)
    terminate = fmi_entry(Fmi2Slave.terminate)
    get_integer = fmi_entry(Fmi2Slave.get_integer)
    get_boolean = fmi_entry(Fmi2Slave.get_boolean)
    get_string = fmi_entry(Fmi2Slave.get_string)
    set_integer = fmi_entry(Fmi2Slave.set_integer)
    set_boolean = fmi_entry(Fmi2Slave.set_boolean)
    set_string = fmi_entry(Fmi2Slave.set_string)

    # Real values by value reference: pythonfmu calls one getter or setter closure per variable
    # (with a type check each); these gather the array-backed inputs and outputs a slice at a
    # time, by a plan made once per value-reference list (a master's hot loop asks for the same
    # few lists every step). The values are the same: the same array elements as floats.
    # Anything else (parameters, calculated values, a wrong type, an unknown value reference)
    # and every read in initialisation mode (which brings the static start up to date) take
    # pythonfmu's own path.
    @fmi_entry
    def get_real(self, vrs):
        if self._mode != INITIALIZING:
            key = tuple(vrs)
            plan = self._get_plans.get(key)
            if plan is None:
                plan = self._get_plans[key] = _plan(key, self._outputs_by_vr, self._inputs_by_vr)
            if plan:
                refreshes, runs = plan
                for refresh in refreshes:
                    refresh()
                if len(runs) == 1:
                    array, where, _, _ = runs[0]
                    return array[where].tolist()
                out = []
                for array, where, _, _ in runs:
                    out += array[where].tolist()
                return out
        return Fmi2Slave.get_real(self, vrs)

    @fmi_entry
    def set_real(self, vrs, values):
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None:
            plan = self._set_plans[key] = _plan(key, self._inputs_by_vr)
        if plan and len(values) == len(key):
            for array, where, start, stop in plan[1]:
                array[where] = values[start:stop]
            return None
        return Fmi2Slave.set_real(self, vrs, values)

    # -- state (rollback and serialisation of the whole model, not only the variables) ----------
    @fmi_entry
    def _get_fmu_state(self) -> dict:
        state = {f"param.{k}": v for k, v in self._params.items()}
        state.update({f"var.{name}": getattr(self, name).copy() for name in self.STATE_ARRAYS})
        state.update(self._save_model_state())
        state["mode"] = self._mode
        return state

    @fmi_entry
    def _set_fmu_state(self, state: dict):
        if "invalid" in state or "mode" not in state:
            self._fail(f"set_fmu_state: {state.get('invalid', 'not a state of this FMU')}")
        self._params = {k[6:]: v for k, v in state.items() if k.startswith("param.")}
        self._restore_arrays(state)
        self._restore_model_state(state)
        self._restore_arrays(state)  # the outputs as they were (the model may recompute them)
        self._mode = state["mode"]

    def _restore_arrays(self, state: dict):
        for name in self.STATE_ARRAYS:
            getattr(self, name)[...] = state[f"var.{name}"]

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        buffer = io.BytesIO()
        np.savez(buffer, **{k: np.asarray(v) for k, v in state.items()})
        return buffer.getvalue()

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        # never raises (pythonfmu mishandles exceptions, see failure_value):
        # bytes that are not a state become a state that set_fmu_state reports
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
                return {k: (arrays[k].item() if arrays[k].ndim == 0 else arrays[k].copy())
                        for k in arrays.files}
        except Exception as exc:
            return {"invalid": f"not a serialized state of this FMU ({type(exc).__name__}: {exc})"}


def _plan(vrs: tuple, *tables: dict):
    """(refreshes, runs) that read or write the variables `vrs` in order, each run (array,
    slice or index list, start, stop) covering vrs[start:stop] in one array (a variable held
    in a row view of a 2-D array, such as a compliance row, counts as an element of that whole
    array, so that one run covers the matrix); False when some value reference is in none of
    `tables` (pythonfmu's own path then handles it)."""
    cells, flats = [], {}
    for vr in vrs:
        cell = next((table[vr] for table in tables if vr in table), None)
        if cell is None:
            return False
        array, index, refresh = cell
        base = array.base
        if (isinstance(base, np.ndarray) and base.base is None and base.flags.c_contiguous
                and array.ndim == 1 and base.dtype == array.dtype):
            flat = flats.setdefault(id(base), base.reshape(-1))
            offset = (array.ctypes.data - base.ctypes.data) // base.itemsize
            array, index = flat, offset + index * (array.strides[0] // base.itemsize)
        cells.append((array, index, refresh))
    refreshes = []
    for _, _, refresh in cells:
        if refresh is not None and refresh not in refreshes:
            refreshes.append(refresh)
    runs = []
    start = 0
    while start < len(cells):
        array = cells[start][0]
        stop = start + 1
        while stop < len(cells) and cells[stop][0] is array:
            stop += 1
        indices = [cell[1] for cell in cells[start:stop]]
        first = indices[0]
        where = (slice(first, first + len(indices)) if indices == list(range(
            first, first + len(indices))) else np.array(indices))
        runs.append((array, where, start, stop))
        start = stop
    return refreshes, runs

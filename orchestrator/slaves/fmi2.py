"""An FMI 2.0 co-simulation FMU as a slave of our masters, through fmpy (with `fmi3.py`,
the only modules that import fmpy's FMI layer). `opening.open_slave(path, name)` returns the
slave of either FMI version (FMI 3.0: `fmi3.Fmu3Slave`, the same interface).

Call order: `FmuSlave(path, instance_name)` (reads the model description, extracts, instantiates)
-> `set_parameters({...})` -> `initialize(start_time)` (setupExperiment, enter/exit
initialisation mode) -> `set_real` / `do_step` / `get_real` ... -> `terminate()`. Variables are
resolved by name, never by registration order. `get_state` / `set_state` exist when the FMU
declares canGetAndSetFMUstate. Every FMI error is raised as `SlaveError` with the FMU's last log
lines.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .base import SlaveBase, SlaveError, free_instance

log = logging.getLogger(__name__)
_WARNING = 1  # fmi2Warning: a worse status is an error (fmpy's rule)


class FmuSlave(SlaveBase):
    def __init__(self, path: str | Path, instance_name: str):
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        md = self._open_description(path, instance_name)
        self._dir = tempfile.mkdtemp(prefix=f"ocl-{instance_name}-")
        self._log: deque[str] = deque(maxlen=20)
        try:  # an FMU that fails to load leaves no extraction folder behind
            self._unzipped = extract(str(self.path), unzipdir=self._dir)
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipped,
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
        except Exception as exc:  # unsafe paths, no binary for this platform, ...
            shutil.rmtree(self._dir, ignore_errors=True)
            raise SlaveError(f"{instance_name}: {self.path} cannot be loaded "
                             f"({type(exc).__name__}: {exc})", instance_name) from None
        self._callbacks = self._make_callbacks()
        try:
            self._call("instantiate", lambda: self._fmu.instantiate(
                callbacks=self._callbacks, loggingOn=True))
        except SlaveError:
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self._vr_cache: dict[tuple, list[int]] = {}
        self._raw_do_step = None  # fmi2DoStep bound to this instance (`raw_step`)

    # -- logging --------------------------------------------------------------------------------
    def _make_callbacks(self):
        """FMI callbacks whose logger keeps the FMU's last messages (for error reports)."""
        from fmpy import fmi2

        def logger(env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(
                message)
            self._log.append(text)
            log.debug("%s: %s", self.name, text)

        cb = fmi2.fmi2CallbackFunctions()
        cb.logger = fmi2.fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        self._logger_ref = logger  # keep the Python callable alive as long as the instance
        return cb

    def _call(self, what: str, fn):
        from fmpy.fmi1 import FMICallException
        try:
            return fn()
        except FMICallException as exc:
            raise SlaveError(f"{self.name}: {what} failed ({exc})", self.name,
                             self.last_log_lines()) from None
        except Exception as exc:  # fmpy raises plain Exception when instantiation fails
            raise SlaveError(f"{self.name}: {what} failed ({exc})", self.name,
                             self.last_log_lines()) from None

    # -- variables ------------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        by_type: dict[str, tuple[list, list, list]] = {}
        for name, value in values.items():
            if name not in self.variables:
                raise SlaveError(f"{self.name}: no parameter named {name}", self.name)
            t = self.variables[name].type
            by_type.setdefault(t, ([], [], []))
            by_type[t][0].append(self.variables[name].value_reference)
            by_type[t][1].append(value)
            by_type[t][2].append(f"{name} = {value!r}")
        for t, (vr, vals, said) in by_type.items():
            what = ", ".join(said)
            if t == "Real":
                self._call(f"setReal of {what}",
                           lambda: self._fmu.setReal(vr, [float(v) for v in vals]))
            elif t in ("Integer", "Enumeration"):
                self._call(f"setInteger of {what}",
                           lambda: self._fmu.setInteger(vr, [int(v) for v in vals]))
            elif t == "Boolean":
                self._call(f"setBoolean of {what}",
                           lambda: self._fmu.setBoolean(vr, [bool(v) for v in vals]))
            elif t == "String":
                self._call(f"setString of {what}",
                           lambda: self._fmu.setString(vr, [str(v) for v in vals]))

    def fast(self, names: Sequence[str]):
        """(set, get) callables bound to these variables' value references, for hot loops:
        fmi2SetReal / fmi2GetReal called directly (fmpy's own functions, with the argument
        types fmpy declared) on value-reference and value arrays made once here, so a step
        allocates no ctypes array and goes through no wrapper; `get()` returns a list of
        floats, as fmpy's getReal does. Errors surface as fmpy's FMICallException (a status
        worse than Warning, as fmpy raises it), which the caller turns into a SlaveError with
        `error()`."""
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        vr = self.vrs(names)
        n = len(vr)
        refs, into, out = (fmi2ValueReference * n)(*vr), (fmi2Real * n)(), (fmi2Real * n)()
        component, dll = self._fmu.component, self._fmu.dll
        set_c, get_c = dll.fmi2SetReal, dll.fmi2GetReal

        def set_(values):
            into[:] = values
            status = set_c(component, refs, n, into)
            if status > _WARNING:
                raise FMICallException(function="fmi2SetReal", status=status)

        def get():
            status = get_c(component, refs, n, out)
            if status > _WARNING:
                raise FMICallException(function="fmi2GetReal", status=status)
            return out[:]

        return set_, get

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        vr = self.vrs(names)
        vals = [float(v) for v in values]
        try:
            self._call("setReal", lambda: self._fmu.setReal(vr, vals))
        except SlaveError as exc:  # name what was set (formatted only on failure)
            said = ", ".join(f"{n} = {v:g}" for n, v in zip(names, vals))
            raise SlaveError(f"{self.name}: setReal of {said} failed", self.name,
                             exc.log_lines) from None

    def get_real(self, names: Sequence[str]) -> list[float]:
        vr = self.vrs(names)
        return self._call("getReal", lambda: self._fmu.getReal(vr))

    def get_integer(self, names: Sequence[str]) -> list[int]:
        vr = self.vrs(names)
        return self._call("getInteger", lambda: self._fmu.getInteger(vr))

    # -- life cycle -----------------------------------------------------------------------------
    def enter_initialization(self, start_time: float = 0.0) -> None:
        """setupExperiment and enterInitializationMode: inputs may now be set and outputs read
        (an FMU computes its initial outputs from its inputs), as often as needed."""
        self._call("setupExperiment", lambda: self._fmu.setupExperiment(startTime=start_time))
        self._call("enterInitializationMode", self._fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)

    def do_step(self, t: float, dt: float) -> None:
        self._call(f"doStep at t = {t:.6f} s", lambda: self._fmu.doStep(
            currentCommunicationPoint=t, communicationStepSize=dt,
            noSetFMUStatePriorToCurrentPoint=not self.can_get_set_state))

    def reset(self) -> None:
        """Back to the instantiated state (fmi2Reset): parameters and initialisation again."""
        self._call("reset", self._fmu.reset)

    def raw_step(self, t: float, dt: float) -> None:
        """fmi2DoStep called directly, without the error wrapping (hot loops; see `fast`): a
        status worse than Warning raises fmpy's FMICallException."""
        step = self._raw_do_step
        if step is None:
            from fmpy.fmi1 import FMICallException

            do_step, component = self._fmu.dll.fmi2DoStep, self._fmu.component
            flag = not self.can_get_set_state

            def step(t, dt):
                status = do_step(component, t, dt, flag)
                if status > _WARNING:
                    raise FMICallException(function="fmi2DoStep", status=status)

            self._raw_do_step = step
        step(t, dt)

    def get_state(self):
        return self._call("getFMUstate", self._fmu.getFMUstate)

    def set_state(self, state) -> None:
        self._call("setFMUstate", lambda: self._fmu.setFMUstate(state))

    def free_state(self, state) -> None:
        self._call("freeFMUstate", lambda: self._fmu.freeFMUstate(state))

    def terminate(self) -> None:
        try:
            self._fmu.terminate()
            free_instance(self._fmu)
        except Exception:  # the instance may already be gone after an error
            pass
        shutil.rmtree(self._dir, ignore_errors=True)

"""An FMI 3.0 co-simulation FMU as a slave of our masters, through fmpy's `FMU3Slave`.

`Fmu3Slave(path, instance_name)` has exactly `fmi2.FmuSlave`'s interface (the slave protocol
of our masters), so the master and `MappedSlave` drive an FMI 3.0 vendor FMU as they drive an
FMI 2.0 one. `opening.open_slave(path, name)` picks the class from the model description's
fmiVersion.

What differs from FMI 2.0 and how it is mapped:
- Types: `variables[name].type` is normalised to FMI 2.0's names (Float64/Float32 -> "Real",
  Int8..UInt64 -> "Integer"), so the master's and the role checks' "Real" means any FMI 3 float;
  the FMI 3 type is kept per variable and decides which fmi3Get/Set function is called.
- Units: on the variable or on its declared type (`read_variables`, as for FMI 2.0).
- Initialisation: no setupExperiment; `enterInitializationMode(startTime=...)`.
- doStep returns (eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime):
  a status worse than Warning, or terminateSimulation, is an error. The instance is created
  without event mode and without early return, so the other flags are not acted on.
- States: getFMUState / setFMUState / freeFMUState (canGetAndSetFMUState).

Every FMI error is raised as `SlaveError` with the FMU's last log lines (the logger keeps the
last 20 messages).
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .base import SlaveBase, SlaveError, Variable, free_instance, read_variables

log = logging.getLogger(__name__)

FLOAT_TYPES = ("Float64", "Float32")
INTEGER_TYPES = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def normalised_type(fmi3_type: str) -> str:
    """FMI 2.0's name for an FMI 3.0 variable type (Real, Integer, Boolean, String, ...)."""
    if fmi3_type in FLOAT_TYPES:
        return "Real"
    if fmi3_type in INTEGER_TYPES:
        return "Integer"
    return fmi3_type  # Boolean, String, Enumeration, Binary, Clock


class TerminateRequested(RuntimeError):
    """doStep returned terminateSimulation = true."""


class Fmu3Slave(SlaveBase):
    def __init__(self, path: str | Path, instance_name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.path = Path(path)
        self.name = instance_name
        try:
            self.model_description = md = read_model_description(str(self.path))
        except Exception as exc:
            raise SlaveError(f"{self.path}: the model description cannot be read "
                             f"({type(exc).__name__}: {exc})", instance_name) from None
        if not str(md.fmiVersion).startswith("3"):
            raise SlaveError(f"{self.path} is an FMI {md.fmiVersion} FMU, not FMI 3.0 "
                             "(use slaves.opening.open_slave)", instance_name)
        if md.coSimulation is None:
            raise SlaveError(f"{self.path} is not a co-simulation FMU"
                             + (" (model exchange only)" if md.modelExchange is not None else ""),
                             instance_name)
        self.can_get_set_state = bool(md.coSimulation.canGetAndSetFMUstate)
        raw = read_variables(md)
        self._types = {name: v.type for name, v in raw.items()}  # FMI 3 types
        self.variables: dict[str, Variable] = {
            name: Variable(v.name, v.value_reference, normalised_type(v.type), v.causality,
                           v.variability, v.unit, v.description, v.start)
            for name, v in raw.items()}
        self._log: deque[str] = deque(maxlen=20)
        self._dir = tempfile.mkdtemp(prefix=f"ocl-{instance_name}-")
        self._fmu = None
        try:
            self._unzipped = extract(str(self.path), unzipdir=self._dir)
            self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzipped,
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
        except Exception as exc:  # no binary for this platform, missing FMI functions, ...
            shutil.rmtree(self._dir, ignore_errors=True)
            raise SlaveError(f"{instance_name}: {self.path} cannot be loaded "
                             f"({type(exc).__name__}: {exc})", instance_name) from None
        self._logger_ref = self._make_logger()
        try:
            self._call("instantiate", lambda: self._fmu.instantiate(
                loggingOn=True, logMessage=self._logger_ref))
        except SlaveError:
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self._vr_cache: dict[tuple, list[int]] = {}

    # -- logging --------------------------------------------------------------------------------
    def _make_logger(self):
        """The logMessage callback: keeps the FMU's last messages (for error reports). fmpy wraps
        it in a ctypes callback and keeps that alive with the instance; we keep the callable."""
        labels = ("OK", "Warning", "Discard", "Error", "Fatal")

        def logger(env, status, category, message):
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(
                message)
            if status and 0 < status < len(labels):
                text = f"[{labels[status]}] {text}"
            self._log.append(text)
            log.debug("%s: %s", self.name, text)

        return logger

    def _call(self, what: str, fn):
        try:
            return fn()
        except SlaveError:
            raise
        except Exception as exc:  # fmpy's FMICallException, or plain Exception (instantiate)
            raise self.error(what, exc) from None

    # -- variables ------------------------------------------------------------------------------
    def _by_type(self, names: Sequence[str]) -> dict[str, tuple[list[int], list[int]]]:
        """{FMI 3 type: (positions in names, value references)}."""
        self.vrs(names)
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for i, n in enumerate(names):
            pos, vr = groups.setdefault(self._types[n], ([], []))
            pos.append(i)
            vr.append(self.variables[n].value_reference)
        return groups

    def _check_kind(self, names: Sequence[str], kinds: tuple[str, ...], expected: str) -> None:
        self.vrs(names)  # unknown names first
        wrong = [f"{n} ({self._types[n]})" for n in names if self._types[n] not in kinds]
        if wrong:
            raise SlaveError(f"{self.name}: {', '.join(wrong)}: expected {expected} variables",
                             self.name)

    def _set(self, fmi3_type: str, vr: list[int], values: list, names=()) -> None:
        setter = getattr(self._fmu, f"set{fmi3_type}", None)
        if setter is None or fmi3_type in ("Binary", "Clock"):
            raise SlaveError(f"{self.name}: variables of type {fmi3_type} cannot be set "
                             "by this master", self.name)
        try:
            self._call(f"set{fmi3_type}", lambda: setter(vr, values))
        except SlaveError as exc:  # name what was set (formatted only on failure)
            said = ", ".join(f"{n} = {v!r}" for n, v in zip(names, values)) or "values"
            raise SlaveError(f"{self.name}: set{fmi3_type} of {said} failed", self.name,
                             exc.log_lines) from None

    def _get(self, names: Sequence[str]) -> list:
        out: list = [None] * len(names)
        for t, (pos, vr) in self._by_type(names).items():
            getter = getattr(self._fmu, f"get{t}")
            values = self._call(f"get{t}", lambda: getter(vr))
            for i, value in zip(pos, values):
                out[i] = value
        return out

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        missing = [n for n in values if n not in self.variables]
        if missing:
            raise SlaveError(f"{self.name}: no parameter named {', '.join(missing)}", self.name)
        names = list(values)
        for t, (pos, vr) in self._by_type(names).items():
            raw = [values[names[i]] for i in pos]
            if t in FLOAT_TYPES:
                vals = [float(v) for v in raw]
            elif t in INTEGER_TYPES or t == "Enumeration":
                vals = [int(v) for v in raw]
            elif t == "Boolean":
                vals = [bool(v) for v in raw]
            elif t == "String":
                vals = [str(v) for v in raw]
            else:
                vals = raw
            if t == "Enumeration":
                t = "Int64"  # FMI 3: enumerations are set as Int64
            self._set(t, vr, vals, [names[i] for i in pos])

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        self._check_kind(names, FLOAT_TYPES, "Real (Float64/Float32)")
        values = [float(v) for v in values]
        for t, (pos, vr) in self._by_type(names).items():
            self._set(t, vr, [values[i] for i in pos], [names[i] for i in pos])

    def get_real(self, names: Sequence[str]) -> list[float]:
        self._check_kind(names, FLOAT_TYPES, "Real (Float64/Float32)")
        return self._get(names)

    def get_integer(self, names: Sequence[str]) -> list[int]:
        self._check_kind(names, (*INTEGER_TYPES, "Enumeration"), "Integer")
        out: list = [None] * len(names)
        for t, (pos, vr) in self._by_type(names).items():
            getter = getattr(self._fmu, "getInt64" if t == "Enumeration" else f"get{t}")
            values = self._call(f"get{t}", lambda: getter(vr))
            for i, value in zip(pos, values):
                out[i] = int(value)
        return out

    def fast(self, names: Sequence[str]):
        """(set, get) callables bound to these variables' value references, for hot loops: no
        name lookup, no conversion; errors surface as fmpy's FMICallException, which the caller
        turns into a SlaveError with `error()`."""
        vr = self.vrs(names)
        self._check_kind(names, FLOAT_TYPES, "Real (Float64/Float32)")
        fmu = self._fmu
        if all(self._types[n] == "Float64" for n in names):
            return (lambda values: fmu.setFloat64(vr, values)), (lambda: fmu.getFloat64(vr))
        groups = list(self._by_type(names).items())

        def set_values(values):
            for t, (pos, refs) in groups:
                getattr(fmu, f"set{t}")(refs, [values[i] for i in pos])

        def get_values():
            out = [0.0] * len(names)
            for t, (pos, refs) in groups:
                for i, value in zip(pos, getattr(fmu, f"get{t}")(refs)):
                    out[i] = value
            return out
        return set_values, get_values

    # -- life cycle -----------------------------------------------------------------------------
    def enter_initialization(self, start_time: float = 0.0) -> None:
        """enterInitializationMode: inputs may now be set and outputs read, as often as
        needed."""
        self._call("enterInitializationMode",
                   lambda: self._fmu.enterInitializationMode(startTime=start_time))

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)

    def raw_step(self, t: float, dt: float) -> None:
        """doStep without the error wrapping (hot loops; see `fast`): a non-OK status raises
        fmpy's FMICallException, terminateSimulation raises TerminateRequested."""
        _, terminate, _, last = self._fmu.doStep(
            currentCommunicationPoint=t, communicationStepSize=dt,
            noSetFMUStatePriorToCurrentPoint=not self.can_get_set_state)
        if terminate:
            raise TerminateRequested(f"the FMU requested terminateSimulation (last successful "
                                     f"time {last:.6f} s)")

    def do_step(self, t: float, dt: float) -> None:
        self._call(f"doStep at t = {t:.6f} s", lambda: self.raw_step(t, dt))

    def reset(self) -> None:
        """Back to the instantiated state (fmi3Reset): parameters and initialisation again."""
        self._call("reset", self._fmu.reset)

    def get_state(self):
        return self._call("getFMUState", self._fmu.getFMUState)

    def set_state(self, state) -> None:
        self._call("setFMUState", lambda: self._fmu.setFMUState(state))

    def free_state(self, state) -> None:
        self._call("freeFMUState", lambda: self._fmu.freeFMUState(state))

    def terminate(self) -> None:
        if self._fmu is not None:
            fmu = self._fmu
            for step in (fmu.terminate, lambda: free_instance(fmu)):
                try:
                    step()
                except Exception:  # terminate is refused after an error; free it anyway
                    pass
        self._fmu = None
        shutil.rmtree(self._dir, ignore_errors=True)

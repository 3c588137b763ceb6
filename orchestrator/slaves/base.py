"""What every slave of the master shares: `SlaveError` (with the slave's last log lines),
`Variable` (one model variable by name), `SlaveBase` (variables by name, errors, initialise) and
fmpy's model-description reading (`read_variables`, `free_instance`).

The slave protocol (what the master calls, in this order): `set_parameters({...})` ->
`enter_initialization(t0)` -> `set_real` / `get_real` (initial equations) ->
`exit_initialization()` -> per step `set_real` / `do_step(t, h)` (or `raw_step`) / `get_real`,
with `fast(names)` setter/getter pairs for the hot loop -> `get_state` / `set_state` /
`free_state` where `can_get_set_state` -> `terminate()`. Implementations: `fmi2.FmuSlave`,
`fmi3.Fmu3Slave`, `in_process.PythonFmuSlave`; `mapped.MappedSlave` wraps any of them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

log = logging.getLogger(__name__)


class SlaveError(RuntimeError):
    def __init__(self, message: str, slave: str = "", log_lines: Sequence[str] = ()):
        self.slave = slave
        self.log_lines = list(log_lines)
        tail = ("\n  last log lines of " + slave + ":\n    " + "\n    ".join(self.log_lines)
                if self.log_lines else "")
        super().__init__(message + tail)


@dataclass(frozen=True)
class Variable:
    name: str
    value_reference: int
    type: str  # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    unit: str | None
    description: str | None
    start: Any


def read_variables(md) -> dict[str, Variable]:
    """The model variables of an fmpy model description by name, with units resolved through
    their declared types."""
    variables: dict[str, Variable] = {}
    for v in md.modelVariables:
        unit = getattr(v, "unit", None)
        if unit is None and getattr(v, "declaredType", None) is not None:
            unit = getattr(v.declaredType, "unit", None)
        variables[v.name] = Variable(v.name, v.valueReference, v.type, v.causality,
                                     v.variability, unit, v.description, v.start)
    return variables


def free_instance(fmu) -> None:
    """fmi2FreeInstance / fmi3FreeInstance of an fmpy FMU object, keeping its shared library
    loaded. fmpy's own `freeInstance()` also unloads the library (dlclose); for pythonfmu 0.7.0
    FMUs, whose wrapper leaves state in the host's Python interpreter, that corrupted the heap
    and aborted the process at exit in 2-9 % of processes that instantiated and freed an FMU a
    few times (400 probes each: 18 crashes with fmpy's freeInstance, 0 without the unload).
    Keeping the library costs a few hundred kB per FMU instance until the process ends."""
    free = getattr(fmu, "fmi2FreeInstance", None) or getattr(fmu, "fmi3FreeInstance")
    free(fmu.component)


class SlaveBase:
    """What every slave of the master shares: variables by name (`vrs`), error reports with the
    last log lines, `initialize`. Subclasses set `name`, `variables`, `_log` (a deque) and
    `_vr_cache` (a dict), and give `enter_initialization`, `exit_initialization`, `set_real`."""

    name: str
    variables: dict[str, Variable]

    def last_log_lines(self) -> list[str]:
        return list(self._log)

    def error(self, what: str, exc: Exception) -> "SlaveError":
        return SlaveError(f"{self.name}: {what} failed ({exc})", self.name,
                          self.last_log_lines())

    def vrs(self, names: Sequence[str]) -> list[int]:
        key = tuple(names)
        vr = self._vr_cache.get(key)
        if vr is None:
            missing = [n for n in names if n not in self.variables]
            if missing:
                raise SlaveError(f"{self.name}: no variable named {', '.join(missing)}", self.name)
            vr = [self.variables[n].value_reference for n in names]
            self._vr_cache[key] = vr
        return vr

    def _open_description(self, path, instance_name: str):
        """Sets path, name, model_description, can_get_set_state and variables from the FMU's
        model description; a model without co-simulation is a SlaveError. Returns it."""
        from fmpy import read_model_description

        self.path = Path(path)
        self.name = instance_name
        try:
            self.model_description = md = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises anything from a file that is not a usable FMU
            raise SlaveError(f"{instance_name}: {self.path}: the model description cannot be "
                             f"read ({type(exc).__name__}: {exc})", instance_name) from None
        if md.coSimulation is None:
            raise SlaveError(f"{self.path} is not a co-simulation FMU"
                             + (" (model exchange only)" if md.modelExchange is not None else ""),
                             instance_name)
        self.can_get_set_state = bool(md.coSimulation.canGetAndSetFMUstate)
        self.variables = read_variables(md)
        return md

    def initialize(self, start_time: float = 0.0, inputs: Mapping[str, float] | None = None):
        self.enter_initialization(start_time)
        if inputs:
            self.set_real(list(inputs), list(inputs.values()))
        self.exit_initialization()

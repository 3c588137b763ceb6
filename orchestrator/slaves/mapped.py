"""A vendor pantograph FMU behind the role names the master uses.

`MappedSlave(slave, mapping, conversions)` wraps an `FmuSlave` (or an FMI 3.0 `Fmu3Slave`,
both from `opening.open_slave`) whose variables have the vendor's
names and units: `mapping` is {role: vendor variable} and `conversions` {role: (scale, offset)}
with role value = scale * FMU value + offset (as `roles.check_role` returns them). The
master keeps calling `set_real(["wire_height", ...])` / `get_real(["contact_force"])` in role
names and SI units; inputs are converted to the FMU's unit on the way in ((role - offset) /
scale), outputs back on the way out.

`variables` holds the mapped roles only, so the master's capability checks (`"wire_height_free"
in p.variables`, `"working_height" in p.variables`) see what the vendor FMU actually has. The
inputs the master sets only when the pantograph can use them (`OPTIONAL_INPUTS`) are silently
skipped when the vendor has no variable for them; any other role that is not mapped is an error.

What this means for the coupling (`master/choice.py`): a vendor FMU without
`wire_height_free` / `wire_compliance` cannot solve the contact itself; with rollback and
`wire_height_rate` it takes trial steps against the catenary's prediction (predicted-implicit);
with rollback but no `wire_height_rate` trial steps from the step start would not see the trial
force, so the master runs the general implicit scheme, which hands it the catenary's end-of-step
wire height held over the step; without rollback, `extrapolation`, whose wire-height rate is
skipped: the vendor pantograph sees the wire height (and velocity) of the step start held over
the step, while the catenary gets the force with its extrapolated rate.

Everything else (do_step, raw_step, states, initialisation, parameters in the vendor's own names
and units, logs, error, name, terminate) is the wrapped slave's.

Call order: `check_pantograph(path, mapping, name)` -> RoleCheck (raises `MappingError` with
every problem) -> `MappedSlave(open_slave(path, name), check.mapping, check.conversions)`.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .base import SlaveError
from .interface import FmuReadError, read_interface
from .roles import check_role

log = logging.getLogger(__name__)

# set by the master only to pantographs that have them (or harmlessly ignored when absent)
OPTIONAL_INPUTS = ("wire_velocity", "speed", "wire_height_rate", "wire_height_free",
                   "wire_compliance", "working_height", "uplift_change")
# read by the master where the FMU has them, NaN where it has not
OPTIONAL_OUTPUTS = ("head_height", "head_velocity")


class MappingError(SlaveError):
    """A vendor pantograph FMU that cannot serve with its mapping; `problems` lists all."""

    def __init__(self, problems: Sequence[str], slave: str = "pantograph"):
        self.problems = list(problems)
        body = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"the vendor pantograph FMU(s) cannot serve as pantograph "
                         f"({len(self.problems)} problem{'s' if len(self.problems) != 1 else ''}):"
                         f"\n{body}", slave)


def check_pantograph(path: str | Path, mapping: Mapping[str, str], label: str = "pantograph"):
    """roles.check_role of the FMU at path as a pantograph with mapping; raises
    MappingError (every problem, each prefixed with label and the file) when it cannot serve."""
    try:
        check = check_role(read_interface(path), "pantograph", mapping, syntax="scenario")
    except FmuReadError as exc:
        raise MappingError([f"{label}: {exc}"], label) from None
    if not check.ok:
        raise MappingError([f"{label} ({path}): {p}" for p in check.problems], label)
    for w in check.warnings:
        log.warning("%s (%s): %s", label, path, w)
    return check


class MappedSlave:
    def __init__(self, slave, mapping: Mapping[str, str],
                 conversions: Mapping[str, tuple[float, float]]):
        self.slave = slave
        self.mapping = dict(mapping)
        self.conversions = {role: tuple(map(float, conversions.get(role, (1.0, 0.0))))
                            for role in self.mapping}
        missing = [name for name in self.mapping.values() if name not in slave.variables]
        if missing:
            raise SlaveError(f"{slave.name}: no variable named {', '.join(missing)}", slave.name)
        self.variables = {role: slave.variables[name] for role, name in self.mapping.items()}
        # roles served by an FMU parameter (the train speed, say): set in initialisation only
        self.parameter_roles = {role for role, v in self.variables.items()
                                if v.causality == "parameter"}
        self._initializing = False

    # -- delegated ------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.slave.name

    @property
    def can_get_set_state(self) -> bool:
        return bool(self.slave.can_get_set_state)

    def __getattr__(self, attr: str) -> Any:  # do_step, raw_step, states, life cycle, logs...
        if attr == "slave":
            raise AttributeError(attr)
        return getattr(self.slave, attr)

    def enter_initialization(self, start_time: float = 0.0) -> None:
        self.slave.enter_initialization(start_time)
        self._initializing = True

    def exit_initialization(self) -> None:
        self.slave.exit_initialization()
        self._initializing = False

    # -- role variables -------------------------------------------------------------------------
    def _split(self, names: Sequence[str]) -> list[tuple[int, str, float, float]]:
        """(index, vendor name, scale, offset) of the names to pass on; optional inputs without
        a vendor variable are dropped, other unmapped names are an error."""
        kept, unknown = [], []
        for i, role in enumerate(names):
            if role in self.parameter_roles and not self._initializing:
                continue  # a parameter is set once, in initialisation
            if role in self.mapping:
                kept.append((i, self.mapping[role], *self.conversions[role]))
            elif role not in OPTIONAL_INPUTS:
                unknown.append(role)
        if unknown:
            raise SlaveError(f"{self.name}: the vendor FMU maps no variable to "
                             f"{', '.join(unknown)}", self.name)
        return kept

    def _outputs(self, names: Sequence[str]) -> list[tuple[str | None, float, float]]:
        """(vendor name or None for a missing optional output, scale, offset) per name."""
        unknown = [n for n in names if n not in self.mapping and n not in OPTIONAL_OUTPUTS]
        if unknown:
            raise SlaveError(f"{self.name}: the vendor FMU maps no variable to "
                             f"{', '.join(unknown)}", self.name)
        return [(self.mapping[n], *self.conversions[n]) if n in self.mapping
                else (None, math.nan, 0.0) for n in names]

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        values = list(values)
        kept = self._split(names)
        if kept:
            self.slave.set_real([m for _, m, _, _ in kept],
                                [(float(values[i]) - off) / sc for i, _, sc, off in kept])

    def get_real(self, names: Sequence[str]) -> list[float]:
        outs = self._outputs(names)
        raw = iter(self.slave.get_real([m for m, _, _ in outs if m is not None]))
        return [sc * float(next(raw)) + off if m is not None else math.nan
                for m, sc, off in outs]

    def fast(self, names: Sequence[str]):
        """(set, get) callables in role units. The setter drops optional inputs the vendor does
        not have; the getter needs every name mapped (it raises SlaveError when called
        otherwise)."""
        kept = self._split(names)
        set_raw = self.slave.fast([m for _, m, _, _ in kept])[0] if kept else None
        idx = [i for i, _, _, _ in kept]
        inv = [(1.0 / sc, off) for _, _, sc, off in kept]

        def set_values(values):
            if set_raw is not None:
                set_raw([(values[i] - off) * r for i, (r, off) in zip(idx, inv)])

        try:
            outs = self._outputs(names)
        except SlaveError as exc:
            error = exc

            def get_values():
                raise error
            return set_values, get_values
        if any(m is None for m, _, _ in outs):  # a missing optional output: the slow path
            return set_values, lambda: self.get_real(names)
        get_raw = self.slave.fast([m for m, _, _ in outs])[1]
        conv = [(sc, off) for _, sc, off in outs]

        def get_values():
            return [sc * v + off for v, (sc, off) in zip(get_raw(), conv)]
        return set_values, get_values


def check_mappings(pantographs) -> list:
    """check_pantograph of every pantograph (FmuPantograph) with a mapping (None for the
    others); raises MappingError with the problems of all of them at once."""
    checks, problems = [], []
    for k, p in enumerate(pantographs):
        if getattr(p, "mapping", None) is None:
            checks.append(None)
            continue
        try:
            checks.append(check_pantograph(p.fmu, p.mapping, f"pantograph_{k + 1}"))
        except MappingError as exc:
            problems += exc.problems
            checks.append(None)
    if problems:
        raise MappingError(problems)
    return checks

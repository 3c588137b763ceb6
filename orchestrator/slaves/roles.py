"""The roles an FMU can serve (pantograph, catenary) and the check of an interface against one.

A role is a list of role variables (name, causality, unit, required); `check_role(interface,
role, mapping)` -> `RoleCheck(ok, problems, mapping, conversions, warnings, slots)` with every
problem at once. `RoleCheck.mapping` is {role variable: FMU variable}; `RoleCheck.conversions` is
{role variable: (scale, offset)} from the FMU's unit to the role's: value_role = scale *
value_fmu + offset (an input is set as (value_role - offset) / scale). An FMU variable without a
unit is accepted with a warning ("no unit declared; assumed m"); a declared unit that is unknown,
or of another kind than the role's, is a problem. Units are converted by `units.py`.

Roles: pantograph (inputs `wire_height` [m], `wire_velocity` [m/s], `speed` [m/s]; outputs
`contact_force` [N], `head_height` [m]; optional output `head_velocity` [m/s], optional inputs
`wire_height_rate` [m/s], `wire_height_free` [m], `wire_compliance` [m/N], `uplift_change` [N]
for scenario events that change the uplift); catenary, per slot k (slots counted from the names
`pantograph_k.*` and from the mapping): inputs `pantograph_k.x` [m], `pantograph_k.force` [N];
outputs `pantograph_k.wire_height` [m], `pantograph_k.wire_velocity` [m/s].

FMI 2.0 and FMI 3.0 co-simulation FMUs can serve (FMI 3.0: Float64 or Float32 is the role's Real
type, units on the variable or its declared type, UnitDefinitions with factor and offset as in
2.0); an FMU without a CoSimulation element (model exchange only) serves no role.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping

from . import units
from .base import Variable

if TYPE_CHECKING:
    from .interface import Interface

ROLE_NAMES = ("pantograph", "catenary")
REAL_TYPES = ("Real", "Float64", "Float32")


@dataclass(frozen=True)
class RoleVariable:
    name: str
    causality: str  # input | output
    unit: str
    required: bool = True
    parameter_ok: bool = False  # an FMU parameter may serve (set once, before the run)
    without: str = ""  # what it costs when an optional role is missing


# A pantograph needs no more than the wire height in and the contact force out; the rest is
# used when the FMU has it (PRODUCT.md, "FMU interface contract").
PANTOGRAPH = (
    RoleVariable("wire_height", "input", "m"),
    RoleVariable("contact_force", "output", "N"),
    RoleVariable("wire_velocity", "input", "m/s", required=False,
                 without="the FMU does not see the wire's velocity (it has the height only)"),
    RoleVariable("speed", "input", "m/s", required=False, parameter_ok=True,
                 without="the train speed does not reach the FMU (aerodynamic uplift as its "
                         "own parameters say); map a speed input or parameter to pass it"),
    RoleVariable("head_height", "output", "m", required=False,
                 without="the head height is not recorded (NaN in the time series)"),
    RoleVariable("head_velocity", "output", "m/s", required=False, without="not recorded"),
    RoleVariable("wire_height_rate", "input", "m/s", required=False,
                 without="the wire is held over each step; with rollback but no rate the "
                         "master uses the implicit scheme instead of trial steps against the "
                         "catenary's prediction"),
    RoleVariable("wire_height_free", "input", "m", required=False,
                 without="the FMU cannot solve the contact against the catenary's prediction "
                         "itself (no one-pass predicted-implicit step)"),
    RoleVariable("wire_compliance", "input", "m/N", required=False,
                 without="as wire_height_free"),
    RoleVariable("uplift_change", "input", "N", required=False,
                 without="scenario uplift events cannot reach it (such a scenario is refused)"),
)
CATENARY_SLOT = (("x", "input", "m"), ("force", "input", "N"),
                 ("wire_height", "output", "m"), ("wire_velocity", "output", "m/s"))
_SLOT_RE = re.compile(r"^pantograph_(\d+)\.(x|force|wire_height|wire_velocity)$")


def catenary_slot(k: int) -> tuple[RoleVariable, ...]:
    return tuple(RoleVariable(f"pantograph_{k}.{f}", c, u) for f, c, u in CATENARY_SLOT)


@dataclass
class RoleCheck:
    ok: bool
    problems: list[str]
    mapping: dict[str, str]
    conversions: dict[str, tuple[float, float]]
    warnings: list[str] = field(default_factory=list)
    slots: int | None = None  # catenary: the pantograph slots found
    costs: list[str] = field(default_factory=list)  # optional roles missing, and what follows


# -- checking -----------------------------------------------------------------------------------
def role_variables(interface: Interface, role: str,
                   mapping: Mapping[str, str] | None = None) -> tuple[RoleVariable, ...]:
    """The role's variables; for the catenary, every slot found in the FMU or the mapping."""
    if role == "pantograph":
        return PANTOGRAPH
    if role == "catenary":
        return tuple(rv for k in _slots(interface, mapping or {}) for rv in catenary_slot(k))
    raise ValueError(f"unknown role {role!r} (roles: {', '.join(ROLE_NAMES)})")


def _slots(interface: Interface, mapping: Mapping[str, str]) -> list[int]:
    found = {int(m.group(1)) for name in (*(v.name for v in interface.variables), *mapping)
             if (m := _SLOT_RE.match(name))}
    found.discard(0)
    return sorted(found) or [1]


def map_hint(role_name: str, syntax: str = "cli") -> str:
    """How to map a role variable, as the user writes it: `--map ROLE=NAME` (inspect) or the
    scenario's `map = { ROLE = "NAME" }` (run)."""
    if syntax == "scenario":
        return f'map = {{ {role_name} = "NAME" }} in the scenario\'s [[pantograph]] table'
    return f"--map {role_name}=NAME"


def check_role(interface: Interface, role: str,
               mapping: Mapping[str, str] | None = None, syntax: str = "cli") -> RoleCheck:
    """Whether `interface` can serve as `role`, with every problem; `mapping` overrides the
    default FMU variable name (= the role variable's name) of some role variables; `syntax`
    ("cli" or "scenario") is how the messages say to map a variable."""
    mapping = dict(mapping or {})
    problems: list[str] = []
    warnings: list[str] = []
    version = interface.fmi_version
    fmi3 = version.startswith("3")
    real = "Float64" if fmi3 else "Real"  # the role's type in the FMU's own terms
    if not (fmi3 or version.startswith("2")):
        problems.append(f"FMI {version}: not supported (FMI 2.0 or 3.0 only)")
    if not interface.co_simulation:
        problems.append("no co-simulation interface"
                        + (" (model exchange only)" if interface.model_exchange else ""))
    else:
        if interface.capabilities.get("needsExecutionTool"):
            warnings.append("needsExecutionTool is true: the FMU needs an external tool")
        if not interface.capabilities.get("canGetAndSetFMUstate"):
            warnings.append("canGetAndSetFMUstate is false: a master cannot roll back a step")

    spec = role_variables(interface, role, mapping)
    known = {rv.name for rv in spec}
    for key in mapping:
        if key not in known:
            said = (f"map.{key} = {mapping[key]!r}" if syntax == "scenario"
                    else f"--map {key}={mapping[key]}")
            problems.append(f"{said}: {key} is no variable of the {role} "
                            f"role (role variables: {', '.join(sorted(known))})")
    served: dict[str, list[str]] = {}
    for rv in spec:
        name = mapping.get(rv.name, rv.name)
        if interface.variable(name) is not None:
            served.setdefault(name, []).append(rv.name)
    for name, roles in served.items():
        if len(roles) > 1:
            problems.append(f"{' and '.join(roles)} are mapped to one variable, {name!r}: each "
                            "role needs a variable of its own")
    result_map: dict[str, str] = {}
    conversions: dict[str, tuple[float, float]] = {}
    for rv in spec:
        explicit = rv.name in mapping
        name = mapping.get(rv.name, rv.name)
        var = interface.variable(name)
        label = f"{rv.name}" if name == rv.name else f"{rv.name} (mapped to {name})"
        if var is None:
            if explicit:
                problems.append(f"{label}: the FMU has no variable named {name!r}")
            elif rv.required:
                problems.append(f"{rv.name}: missing (a {real} {rv.causality} [{rv.unit}]; "
                                f"map another variable with {map_hint(rv.name, syntax)})")
            continue
        own: list[str] = []
        causalities = (rv.causality, "parameter") if rv.parameter_ok else (rv.causality,)
        if var.causality not in causalities:
            own.append(f"{label}: causality {var.causality}, expected "
                       f"{' or '.join(causalities)}")
        if var.type not in REAL_TYPES:
            own.append(f"{label}: type {var.type}, expected {real}")
        conv, unit_problem, unit_warning = (_unit_conversion(interface, var, rv)
                                            if var.type in REAL_TYPES else (None, None, None))
        if unit_problem:
            own.append(f"{label}: {unit_problem}")
        if not rv.required and not explicit and own:
            warnings.extend(f"optional {p}; not used" for p in own)
            continue
        problems.extend(own)
        if unit_warning:
            warnings.append(f"{label}: {unit_warning}")
        result_map[rv.name] = name
        if conv is not None:
            conversions[rv.name] = conv
    slots = len(_slots(interface, mapping)) if role == "catenary" else None
    return RoleCheck(not problems, problems, result_map, conversions, warnings, slots,
                     _costs(interface, role, spec, result_map))


def _costs(interface: Interface, role: str, spec, mapped: Mapping[str, str]) -> list[str]:
    """What the optional role variables the FMU lacks cost, and the master algorithm our
    Catenary.fmu (which predicts its step and rolls back) would use with it."""
    if role != "pantograph":
        return []
    notes = [f"no {rv.name}: {rv.without}" for rv in spec
             if not rv.required and rv.name not in mapped and rv.without]
    rollback = bool(interface.capabilities.get("canGetAndSetFMUstate"))
    if {"wire_height_free", "wire_compliance"} <= set(mapped):
        how = "predicted-implicit, the FMU solving the contact against the prediction"
    elif rollback and "wire_height_rate" in mapped:
        how = "predicted-implicit, by trial steps with rollback"
    elif rollback:
        how = ("implicit with rollback (about 4x the cost of predicted-implicit, as accurate "
               "at 1 ms; docs/coupling.md)")
    else:
        how = ("predicted-explicit, since it cannot roll back: it steps once on the wire the "
               "catenary predicts at the step's end (EN 50318 300 km/h, the C test FMU of "
               "tests/test_vendor_min.py: std within 0.6 % of our pantograph's; docs/coupling.md)")
    return notes + [f"master algorithm with Catenary.fmu: {how}"]


def _unit_conversion(interface: Interface, var: Variable, rv: RoleVariable):
    """(conversion or None, problem or None, warning or None) from var's unit to rv's."""
    unit = var.unit
    if unit is None or unit == "":
        return (1.0, 0.0), None, f"no unit declared; assumed {rv.unit}"
    if unit in units.UNITS:
        try:
            return units.conversion(unit, rv.unit), None, None
        except units.UnitError as exc:
            return None, f"unit {exc}", None
    definition = interface.unit_definitions.get(unit)
    if definition is not None and definition.has_base:
        try:
            conv = units.conversion_from_base(definition.exponents, definition.factor,
                                              definition.offset, rv.unit, unit)
            return conv, None, f"unit {unit!r} converted from its BaseUnit definition"
        except units.UnitError as exc:
            return None, f"unit {exc}", None
    return None, (f"unit {unit!r} is unknown and has no BaseUnit definition to convert it "
                  f"to {rv.unit!r}"), None


def role_unit(role_name: str) -> str:
    """The unit of a role variable ('pantograph_2.force' -> 'N'), '?' if unknown."""
    m = _SLOT_RE.match(role_name)
    if m:
        return next(u for f, _, u in CATENARY_SLOT if f == m.group(2))
    return next((rv.unit for rv in PANTOGRAPH if rv.name == role_name), "?")

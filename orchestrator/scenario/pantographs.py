"""The `[[pantograph]]` tables of a scenario: what a run can use (keys and shapes; the model
checks the values' ranges). A built-in pantograph names a preset and overrides its parameters;
a vendor FMU pantograph gives `fmu`, `map` {role: the FMU's variable} and `parameters` {the
FMU's own parameter: value}."""

from __future__ import annotations

import math
from typing import Any, Mapping

from ..slaves.roles import PANTOGRAPH

# Scenario pantograph keys (PantographParams names) -> Pantograph.fmu parameters (docs/fmus.md)
CHAIN_KEYS = {"masses_kg": "mass", "stiffness_N_per_m": "stiffness",
              "damping_Ns_per_m": "damping"}
SCALAR_KEYS = {"static_force_N": "static_force", "contact_stiffness_N_per_m": "contact_stiffness",
               "max_substep_s": "max_substep"}
PANTOGRAPH_KEYS = ("preset", *CHAIN_KEYS, *SCALAR_KEYS, "aero_coefficients", "aero_mass_index")
VENDOR_KEYS = ("fmu", "map", "parameters", "offset_m")  # a vendor FMU pantograph


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def pantograph_problems(table: Mapping[str, Any], where: str) -> list[str]:
    """What the run cannot use in a scenario pantograph table (keys and shapes; the model
    checks the values' ranges)."""
    if "fmu" in table:
        return vendor_pantograph_problems(table, where)
    p = []
    for key in table:
        if key != "offset_m" and key not in PANTOGRAPH_KEYS:
            p.append(f"{where}.{key}: unknown key (expected one of "
                     f"{', '.join(sorted(PANTOGRAPH_KEYS))}, offset_m)")
    if not isinstance(table.get("preset"), str):
        p.append(f"{where}.preset: expected a pantograph preset name (a string), got "
                 f"{table.get('preset', 'nothing')!r}")
    lengths = set()
    for key in CHAIN_KEYS:
        if key in table:
            v = table[key]
            if not (isinstance(v, list) and len(v) in (2, 3) and all(map(_is_number, v))):
                p.append(f"{where}.{key}: expected a list of 2 or 3 numbers (head first), got "
                         f"{v!r}")
            else:
                lengths.add(len(v))
    if len(lengths) > 1:
        p.append(f"{where}: masses_kg, stiffness_N_per_m and damping_Ns_per_m: expected lists of "
                 "one length (one value per mass)")
    for key in SCALAR_KEYS:
        if key in table and not _is_number(table[key]):
            p.append(f"{where}.{key}: expected a number, got {table[key]!r}")
    aero = table.get("aero_coefficients", [0, 0, 0])
    if not (isinstance(aero, list) and len(aero) == 3 and all(map(_is_number, aero))):
        p.append(f"{where}.aero_coefficients: expected [c2, c1, c0] (N per (km/h)^2, per km/h, "
                 f"N), got {aero!r}")
    index = table.get("aero_mass_index", 0)
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        p.append(f"{where}.aero_mass_index: expected a 0-based mass number (0 = head), got "
                 f"{index!r}")
    return p


def vendor_pantograph_problems(table: Mapping[str, Any], where: str) -> list[str]:
    """A vendor pantograph table: fmu (checked to exist by the scenario), map {role: FMU
    variable name}, parameters {FMU parameter: value, passed as they are}, offset_m."""
    roles = [rv.name for rv in PANTOGRAPH]
    p = []
    for key in table:
        if key not in VENDOR_KEYS:
            p.append(f"{where}.{key}: unknown key for a vendor FMU pantograph (expected one of "
                     f"{', '.join(VENDOR_KEYS)}; preset and the built-in pantograph's "
                     "parameters do not apply)")
    mapping = table.get("map", {})
    if not isinstance(mapping, Mapping):
        p.append(f"{where}.map: expected a table {{role = \"vendor variable\"}}, got {mapping!r}")
        mapping = {}
    for role, name in mapping.items():
        if role not in roles:
            p.append(f"{where}.map.{role}: not a pantograph role (roles: {', '.join(roles)})")
        if not isinstance(name, str) or not name:
            p.append(f"{where}.map.{role}: expected the FMU's variable name (a string), got "
                     f"{name!r}")
    params = table.get("parameters", {})
    if not isinstance(params, Mapping):
        p.append(f"{where}.parameters: expected a table {{FMU parameter = value}}, got "
                 f"{params!r}")
    else:
        for name, value in params.items():
            if not isinstance(value, (bool, int, float, str)):
                p.append(f"{where}.parameters.{name}: expected a number, boolean or string, got "
                         f"{value!r}")
    return p

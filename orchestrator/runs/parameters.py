"""The scenario as the FMUs' parameters and as the model cores' configuration.

Scenario pantograph keys (PantographParams names) map to Pantograph.fmu parameters
(docs/fmus.md): lists to mass_1.. (with n_masses), aero_coefficients to aero_c2/c1/c0,
aero_mass_index (0-based) to aero_mass (1-based); the line and run settings to Catenary.fmu's.
"""

from __future__ import annotations

from typing import Any, Mapping

from ..scenario import Scenario
from ..scenario.pantographs import CHAIN_KEYS, SCALAR_KEYS


def fmu_pantograph_parameters(table: Mapping[str, Any]) -> dict[str, Any]:
    """A checked scenario pantograph table (`pantograph_problems` empty) as Pantograph.fmu
    parameters: lists to mass_1.. (with n_masses), aero_coefficients to aero_c2/c1/c0,
    aero_mass_index (0-based) to aero_mass (1-based)."""
    params: dict[str, Any] = {"preset": table["preset"]}
    for key, prefix in CHAIN_KEYS.items():
        if key in table:
            params["n_masses"] = len(table[key])
            params.update({f"{prefix}_{i + 1}": float(v) for i, v in enumerate(table[key])})
    for key, name in SCALAR_KEYS.items():
        if key in table:
            params[name] = float(table[key])
    if "aero_coefficients" in table:
        params.update(zip(("aero_c2", "aero_c1", "aero_c0"),
                          (float(c) for c in table["aero_coefficients"])))
    if "aero_mass_index" in table:
        params["aero_mass"] = int(table["aero_mass_index"]) + 1
    return params


def fmu_catenary_parameters(scenario: Scenario) -> dict[str, Any]:
    """The scenario's line and run settings as Catenary.fmu parameters."""
    cat = scenario.catenary
    params: dict[str, Any] = {"line": cat["line"], "time_step": scenario.time_step_s}
    if "presag_per_mille" in cat:
        params.update(presag_from_line=False, presag_per_mille=cat["presag_per_mille"])
    for key, name in (("contact_wire_tension_N", "contact_wire_tension"),
                      ("messenger_wire_tension_N", "messenger_wire_tension"),
                      ("element_length_m", "element_length"), ("rho_inf", "rho_inf"),
                      ("model", "model"), ("contact_wire_shape", "contact_wire_shape")):
        if key in cat:
            params[name] = cat[key]
    return params




def core_catenary_config(scenario: Scenario) -> dict[str, Any]:
    """The catenary core's configuration (`slaves.cores` factory "catenary")."""
    config = dict(scenario.catenary)
    config.setdefault("time_step_s", scenario.time_step_s)
    return config


def core_pantograph_configs(scenario: Scenario) -> list[dict[str, Any]]:
    """Each built-in pantograph's core configuration (its scenario table without offset_m)."""
    return [{k: v for k, v in p.items() if k != "offset_m"} for p in scenario.pantographs]

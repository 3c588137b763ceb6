"""The catenary model core as a factory from plain configuration (what a scenario, the FMU slave
or the in-process driver hands over): line, pre-sag, tensions, mesh and time-step options.

`create_catenary(config)` -> `CatenaryDynamics` (form-found, ready for `initialize`), with an
`info` dict describing the line (supports, spans, wave-speed data). Registered as the
`ocl_cosim.cores` entry point `catenary`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from .catenary import MeshOptions
from .dynamics import CatenaryDynamics, DynamicsOptions
from .line import LineDefinitionError, load_line
from .statics import form_find


class CatenaryConfigError(ValueError):
    """A configuration value the catenary cannot use; names the key and what was expected."""


@dataclass(frozen=True)
class CatenaryConfig:
    line: str = "en50318-2002"  # a preset name or the path of a line definition file
    presag_per_mille: float | None = None  # None: as the line definition says
    contact_wire_tension_N: float = 0.0  # 0: as the line definition says
    messenger_wire_tension_N: float = 0.0
    element_length_m: float = 0.5
    time_step_s: float = 1e-3
    rho_inf: float = 1.0

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any]) -> "CatenaryConfig":
        known = {f.name: f for f in fields(cls)}
        problems = []
        values = {}
        for key, value in config.items():
            if key not in known:
                problems.append(f"{key}: unknown catenary setting (expected one of "
                                f"{', '.join(known)})")
                continue
            if key == "line":
                if not isinstance(value, str) or not value:
                    problems.append(f"line: expected a preset name or a file path, got {value!r}")
                values[key] = value
                continue
            if value is None and key == "presag_per_mille":
                values[key] = None
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                    value):
                problems.append(f"{key}: expected a finite number, got {value!r}")
                continue
            values[key] = float(value)
        for key in ("contact_wire_tension_N", "messenger_wire_tension_N"):
            if values.get(key, 0.0) < 0:
                problems.append(f"{key}: expected a tension >= 0 N (0 keeps the line's), got "
                                f"{values[key]!r}")
        for key in ("element_length_m", "time_step_s"):
            if key in values and not values[key] > 0:
                problems.append(f"{key}: expected a positive value, got {values[key]!r}")
        if "rho_inf" in values and not 0 <= values["rho_inf"] <= 1:
            problems.append(f"rho_inf: expected a value in [0, 1], got {values['rho_inf']!r}")
        if problems:
            raise CatenaryConfigError("; ".join(problems))
        return cls(**values)


def create_catenary(config: Mapping[str, Any] | CatenaryConfig) -> CatenaryDynamics:
    cfg = config if isinstance(config, CatenaryConfig) else CatenaryConfig.from_mapping(config)
    try:
        line = load_line(cfg.line)
        if cfg.presag_per_mille is not None:
            line = line.with_presag(cfg.presag_per_mille)
        line = line.with_tensions(cfg.contact_wire_tension_N, cfg.messenger_wire_tension_N)
    except LineDefinitionError as exc:
        raise CatenaryConfigError(str(exc)) from None
    statics = form_find(line, MeshOptions(element_length_m=cfg.element_length_m, dim=2))
    dyn = CatenaryDynamics.from_statics(
        statics, DynamicsOptions(time_step_s=cfg.time_step_s, rho_inf=cfg.rho_inf))
    dyn.info = {
        "line": line.name,
        "origin": line.origin,
        "support_x_m": list(line.support_x_m),
        "span_lengths_m": list(line.span_lengths_m),
        "length_m": line.length_m,
        "contact_wire_tension_N": line.contact_wire.tension_N,
        "contact_wire_mass_kg_per_m": line.contact_wire.mass_kg_per_m,
        "messenger_wire_tension_N": line.messenger_wire.tension_N,
        "presag": line.presag.per_mille,
        "contact_wire_height_m": line.contact_wire_height_m,
        "config": {f.name: getattr(cfg, f.name) for f in fields(cfg)},
    }
    return dyn

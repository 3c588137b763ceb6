"""Lumped pantograph model core (numpy/scipy only; the FMU slave wraps it).

`params` owns the parameter sets (`PantographParams`, presets, TOML loading); `model` owns the
time stepping (`LumpedPantograph`). Typical use::

    params = load_preset("dsa380")
    pantograph = LumpedPantograph(params)
    pantograph.initialize(wire_height=5.3, speed=300 / 3.6)
    pantograph.step(1e-3, wire_height=..., wire_velocity=..., speed=300 / 3.6)
    force = pantograph.contact_force
"""

from .model import DEFAULT_MAX_SUBSTEP_S, LumpedPantograph, PantographState, system_matrices
from .params import (
    PantographParameterError,
    PantographParams,
    list_presets,
    load_params,
    load_preset,
)

__all__ = [
    "DEFAULT_MAX_SUBSTEP_S",
    "LumpedPantograph",
    "PantographParameterError",
    "PantographParams",
    "PantographState",
    "list_presets",
    "load_params",
    "load_preset",
    "system_matrices",
]

"""Pantograph parameters: a validated, frozen parameter set and the loaders that build one.

What this module owns: `PantographParams` (immutable; validated on construction and on every
`replace`), the built-in presets in ``presets.toml`` and the TOML/mapping loaders. It knows nothing
of time integration (see `model.py`) or of FMI.

Call order: build a set with `load_preset(name)`, `load_params(path_or_mapping)` or the
`PantographParams(...)` constructor (keywords only); derive variants with `params.replace(...)`;
hand the set to `LumpedPantograph`.

Conventions (reference/pantographs.toml): masses are numbered from the head down, upward is
positive. With three masses the third spring/damper ties the lowest mass to the roof; with two
masses the second (frame) spring/damper goes to the roof. The static uplift force acts on the
lowest mass; the aerodynamic force F_aero = c2 v^2 + c1 v + c0 [N] with v in km/h (as the
reference gives it) acts on mass `aero_mass_index` (0-based: 0 is the head).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

__all__ = [
    "PantographParameterError",
    "PantographParams",
    "list_presets",
    "load_params",
    "load_preset",
]

PRESETS_RESOURCE = "presets.toml"
KM_H_PER_M_S = 3.6


class PantographParameterError(ValueError):
    """A pantograph parameter set a user supplied is invalid or unavailable.

    `key` names the offending parameter (or None), `path` the file it came from (or None).
    """

    def __init__(self, message: str, key: str | None = None, path: str | None = None):
        super().__init__(message)
        self.key = key
        self.path = path


def _fail(key: str, expected: str, got: Any) -> PantographParameterError:
    return PantographParameterError(f"{key}: expected {expected}, got {got!r}", key=key)


def _real(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(key, "a number", value)
    value = float(value)
    if not math.isfinite(value):
        raise _fail(key, "a finite number", value)
    return value


def _real_tuple(key: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise _fail(key, "a list of numbers", value)
    return tuple(_real(f"{key}[{i}]", item) for i, item in enumerate(value))


@dataclass(frozen=True, kw_only=True)
class PantographParams:
    """A lumped pantograph: two or three masses in a chain from the head down to the roof.

    Fields (tuples are head first, all of one length, 2 or 3):
      masses_kg, stiffness_N_per_m, damping_Ns_per_m: the chain of reference/pantographs.toml.
      static_force_N: constant uplift on the lowest mass (>= 0).
      aero_coefficients: (c2, c1, c0) of F_aero = c2 v^2 + c1 v + c0 [N], v in km/h.
      aero_mass_index: 0-based mass the aerodynamic force acts on; required when any
        coefficient is non-zero, None otherwise.
      contact_stiffness_N_per_m: penalty stiffness k_s of seed Eq. (11), > 0.
      source, status: where the values come from and their status word
        (reference/README.md: verified, reproduced, recalled, derived, chosen).

    Lists are accepted and stored as tuples of float. Every construction validates; so does
    `replace`, which is the way to derive a variant.
    """

    masses_kg: tuple[float, ...]
    stiffness_N_per_m: tuple[float, ...]
    damping_Ns_per_m: tuple[float, ...]
    static_force_N: float
    contact_stiffness_N_per_m: float
    aero_coefficients: tuple[float, float, float] = (0.0, 0.0, 0.0)
    aero_mass_index: int | None = None
    source: str = "user-supplied"
    status: str = "user-supplied"

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        masses = _real_tuple("masses_kg", self.masses_kg)
        if len(masses) not in (2, 3):
            raise _fail("masses_kg", "2 or 3 masses (head first)", list(masses))
        for name in ("stiffness_N_per_m", "damping_Ns_per_m"):
            values = _real_tuple(name, getattr(self, name))
            if len(values) != len(masses):
                raise _fail(name, f"{len(masses)} values, one per mass as in masses_kg",
                            list(values))
            for i, v in enumerate(values):
                if v < 0.0:
                    raise _fail(f"{name}[{i}]", "a value >= 0", v)
            put(name, values)
        for i, m in enumerate(masses):
            if m <= 0.0:
                raise _fail(f"masses_kg[{i}]", "a mass > 0 kg", m)
        put("masses_kg", masses)

        static = _real("static_force_N", self.static_force_N)
        if static < 0.0:
            raise _fail("static_force_N", "an uplift force >= 0 N", static)
        put("static_force_N", static)
        ks = _real("contact_stiffness_N_per_m", self.contact_stiffness_N_per_m)
        if ks <= 0.0:
            raise _fail("contact_stiffness_N_per_m", "a penalty stiffness > 0 N/m", ks)
        put("contact_stiffness_N_per_m", ks)

        aero = _real_tuple("aero_coefficients", self.aero_coefficients)
        if len(aero) != 3:
            raise _fail("aero_coefficients", "three numbers [c2, c1, c0] (v in km/h)", list(aero))
        put("aero_coefficients", aero)
        index = self.aero_mass_index
        if index is None:
            if any(c != 0.0 for c in aero):
                raise _fail("aero_mass_index", "the 0-based mass the aerodynamic force acts on "
                            "(required when aero_coefficients are non-zero)", None)
        elif isinstance(index, bool) or not isinstance(index, numbers.Integral) \
                or not 0 <= index < len(masses):
            raise _fail("aero_mass_index", f"an integer 0..{len(masses) - 1} (0 = head)", index)
        else:
            put("aero_mass_index", int(index))

        for name in ("source", "status"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise _fail(name, "a non-empty string", value)

    @property
    def n_masses(self) -> int:
        return len(self.masses_kg)

    def aerodynamic_force(self, speed_m_per_s: float) -> float:
        """F_aero [N] at a train speed in m/s (the law's v is in km/h: pantographs.toml)."""
        c2, c1, c0 = self.aero_coefficients
        v = KM_H_PER_M_S * speed_m_per_s
        return c2 * v * v + c1 * v + c0

    def replace(self, **changes: Any) -> PantographParams:
        """A copy with `changes` applied, validated like a new set."""
        unknown = sorted(set(changes) - _FIELDS)
        if unknown:
            raise PantographParameterError(
                f"{unknown[0]}: not a pantograph parameter; expected one of {sorted(_FIELDS)}",
                key=unknown[0])
        return dataclasses.replace(self, **changes)


_FIELDS = frozenset(f.name for f in dataclasses.fields(PantographParams))


def _read_toml(path: str | os.PathLike) -> dict[str, Any]:
    try:
        with open(path, "rb") as stream:
            return tomllib.load(stream)
    except OSError as err:
        raise PantographParameterError(f"{path}: cannot read the file ({err.strerror})",
                                       path=str(path)) from None
    except tomllib.TOMLDecodeError as err:
        raise PantographParameterError(f"{path}: not valid TOML ({err})", path=str(path)) from None


def _preset_tables() -> dict[str, Any]:
    with resources.as_file(resources.files(__package__) / PRESETS_RESOURCE) as path:
        return _read_toml(path)


def list_presets(include_unavailable: bool = False) -> tuple[str, ...]:
    """Names of the built-in presets that `load_preset` can build (sorted).

    With `include_unavailable`, also the documented structures whose numbers are not available
    (e.g. ``wbl85``), for which `load_preset` raises with an explanation.
    """
    tables = _preset_tables()
    return tuple(sorted(name for name, table in tables.items()
                        if include_unavailable or "unavailable" not in table))


def load_preset(name: str) -> PantographParams:
    """The built-in parameter set `name` (see ``presets.toml`` for each value's source)."""
    tables = _preset_tables()
    if name not in tables:
        raise PantographParameterError(
            f"preset: unknown pantograph preset {name!r}; expected one of "
            f"{list(list_presets())}", key="preset")
    table = dict(tables[name])
    if "unavailable" in table:
        raise PantographParameterError(f"preset {name!r}: {table['unavailable']}", key="preset")
    return _from_mapping(table, where=f"presets.toml [{name}]")


def load_params(path_or_mapping: str | os.PathLike | Mapping[str, Any]) -> PantographParams:
    """A parameter set from a TOML file or an already parsed mapping.

    Keys are the `PantographParams` fields; an optional ``preset = "name"`` starts from that
    built-in set and the other keys override it (the source then records the overrides unless
    ``source`` is given). Unknown keys, missing keys and bad values raise
    `PantographParameterError` naming the key (and the file).
    """
    if isinstance(path_or_mapping, Mapping):
        return _from_mapping(path_or_mapping, where=None)
    path = os.fspath(path_or_mapping)
    return _from_mapping(_read_toml(path), where=path)


def _from_mapping(mapping: Mapping[str, Any], where: str | None) -> PantographParams:
    try:
        values = dict(mapping)
        unknown = sorted(set(values) - _FIELDS - {"preset"})
        if unknown:
            raise PantographParameterError(
                f"{unknown[0]}: not a pantograph parameter; expected one of "
                f"{sorted(_FIELDS | {'preset'})}", key=unknown[0])
        preset = values.pop("preset", None)
        if preset is None:
            required = [f.name for f in dataclasses.fields(PantographParams)
                        if f.default is dataclasses.MISSING]
            missing = [key for key in required if key not in values]
            if missing:
                raise PantographParameterError(
                    f"{missing[0]}: missing (required: {required}, or give preset = \"name\")",
                    key=missing[0])
            return PantographParams(**values)
        if not isinstance(preset, str):
            raise _fail("preset", "a preset name (string)", preset)
        base = load_preset(preset)
        if values and "source" not in values:
            values["source"] = f"{base.source}; overridden: {', '.join(sorted(values))}"
        return base.replace(**values)
    except PantographParameterError as err:
        if where is None:
            raise
        raise PantographParameterError(f"{where}: {err}", key=err.key, path=where) from None

"""Unit conversion for the variables of vendor FMUs: a small table of the units a pantograph or
catenary interface uses, and FMI 2.0 BaseUnit definitions for the others.

Every unit is an SI base-exponent signature plus factor and offset, as FMI 2.0 BaseUnit says:
value_SI = factor * value + offset. Two units convert when their signatures are equal.

`conversion(from_unit, to_unit) -> (scale, offset)`: value_to = scale * value_from + offset.
`conversion_from_base(exponents, factor, offset, to_unit)` does the same for a unit given by
its BaseUnit definition (a name this table does not know). Both raise `UnitError` (a
ValueError) naming the unit that is unknown or the two that do not convert.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class UnitError(ValueError):
    """A unit that is unknown, or two units of different kinds."""


@dataclass(frozen=True)
class Unit:
    kind: str
    exponents: tuple[int, ...]  # over BASE
    factor: float = 1.0
    offset: float = 0.0


def _sig(**exp: int) -> tuple[int, ...]:
    return tuple(int(exp.get(b, 0)) for b in BASE)


_LENGTH, _FORCE, _VEL = _sig(m=1), _sig(kg=1, m=1, s=-2), _sig(m=1, s=-1)
_STIFF, _COMPL, _TIME, _MASS = _sig(kg=1, s=-2), _sig(kg=-1, s=2), _sig(s=1), _sig(kg=1)
_ONE, _FORCE_RATE, _DAMPING, _AERO2 = _sig(), _sig(kg=1, m=1, s=-3), _sig(kg=1, s=-1), _sig(kg=1,
                                                                                         m=-1)

UNITS: dict[str, Unit] = {
    "m": Unit("length", _LENGTH), "mm": Unit("length", _LENGTH, 1e-3),
    "cm": Unit("length", _LENGTH, 1e-2), "km": Unit("length", _LENGTH, 1e3),
    "N": Unit("force", _FORCE), "kN": Unit("force", _FORCE, 1e3),
    "daN": Unit("force", _FORCE, 10.0),
    "m/s": Unit("velocity", _VEL), "mm/s": Unit("velocity", _VEL, 1e-3),
    "km/h": Unit("velocity", _VEL, 1 / 3.6),
    "N/m": Unit("stiffness", _STIFF), "N/mm": Unit("stiffness", _STIFF, 1e3),
    "kN/m": Unit("stiffness", _STIFF, 1e3),
    "m/N": Unit("compliance", _COMPL), "mm/N": Unit("compliance", _COMPL, 1e-3),
    "s": Unit("time", _TIME), "ms": Unit("time", _TIME, 1e-3),
    "kg": Unit("mass", _MASS), "g": Unit("mass", _MASS, 1e-3),
    # further units of our own FMUs' parameters (build/fmus.py writes them as BaseUnits);
    # km/h = 1/3.6 m/s, so N/(km/h) = 3.6 kg/s and N/(km/h)^2 = 12.96 kg/m
    "1": Unit("dimensionless", _ONE), "permille": Unit("dimensionless", _ONE, 1e-3),
    "N/s": Unit("force rate", _FORCE_RATE), "N.s/m": Unit("damping", _DAMPING),
    "N/(km/h)": Unit("damping", _DAMPING, 3.6), "N/(km/h)^2": Unit("aerodynamic", _AERO2, 12.96),
}

_KINDS = {u.exponents: u.kind for u in UNITS.values()}


def lookup(name: str) -> Unit:
    try:
        return UNITS[name]
    except KeyError:
        raise UnitError(f"unknown unit {name!r} (known: {', '.join(UNITS)})") from None


def base_unit(name: str) -> dict[str, float]:
    """The FMI BaseUnit attributes of a unit of the table: its non-zero SI exponents and, when
    it is not 1, its factor ({"kg": 1, "m": 1, "s": -2} for N)."""
    unit = lookup(name)
    attrs: dict[str, float] = {b: e for b, e in zip(BASE, unit.exponents) if e}
    if unit.factor != 1.0:
        attrs["factor"] = unit.factor
    return attrs


def kind_of(exponents: tuple[int, ...]) -> str:
    """'length', 'force', ... or the exponents written out (kg^1 m^-1 ...)."""
    if exponents in _KINDS:
        return _KINDS[exponents]
    text = " ".join(f"{b}^{e}" for b, e in zip(BASE, exponents) if e)
    return text or "dimensionless"


def _convert(src: Unit, src_name: str, to_unit: str) -> tuple[float, float]:
    dst = lookup(to_unit)
    if src.exponents != dst.exponents:
        raise UnitError(f"{src_name!r} ({kind_of(src.exponents)}) cannot be converted to "
                        f"{to_unit!r} ({dst.kind})")
    scale = src.factor / dst.factor
    offset = (src.offset - dst.offset) / dst.factor
    return scale, offset


def conversion(from_unit: str, to_unit: str) -> tuple[float, float]:
    """(scale, offset) with value_in_to_unit = scale * value_in_from_unit + offset."""
    return _convert(lookup(from_unit), from_unit, to_unit)


def conversion_from_base(exponents: Mapping[str, int], factor: float, offset: float,
                         to_unit: str, name: str = "") -> tuple[float, float]:
    """(scale, offset) to `to_unit` from a unit given by FMI BaseUnit exponents, factor and
    offset (value_SI = factor * value + offset); `name` is used in the error message."""
    unknown = [k for k in exponents if k not in BASE]
    if unknown:
        raise UnitError(f"unit {name!r}: unknown base unit(s) {', '.join(unknown)}")
    src = Unit("", _sig(**exponents), float(factor), float(offset))
    label = name or " ".join(f"{k}^{v}" for k, v in exponents.items() if v)
    return _convert(src, label, to_unit)

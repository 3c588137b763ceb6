"""Scenario events as data: what a `[[event]]` table says (the master's manipulators carry them
out through `master/schedule.py`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SpeedEvent:
    time_s: float
    speed_m_s: float
    ramp_s: float = 0.0


@dataclass(frozen=True)
class UpliftEvent:
    time_s: float
    change_N: float
    pantographs: tuple[int, ...] | None = None  # 0-based; None: every pantograph
    ramp_s: float = 0.0

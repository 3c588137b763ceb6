"""Contact-force statistics as EN 50317 / EN 50318 / EN 50367 report them.

Definitions follow shared/reference/en50367_metrics.md (status of each there). What this module
owns: the 0-20 Hz zero-phase low-pass filter, the section statistics of a contact-force record,
the maximum uplift at the steady arms, and the wave-speed quantities. numpy/scipy only; it knows
nothing of FMUs or of how the record was produced.

Call order for one run: record the whole time series (time, pantograph position, raw force) ->
`contact_force_statistics` (filters the whole record first, then restricts to the evaluation
section by position) and `max_uplift_at_supports` -> `as_dict()` for reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .filters import butter_lowpass_sos, sosfiltfilt
from .filters import padlen as filter_padlen

__all__ = [
    "ContactForceStatistics",
    "MetricsInputError",
    "SupportUplift",
    "contact_force_statistics",
    "dimensionless_speed",
    "en50367_target_mean_force",
    "lowpass_zero_phase",
    "max_uplift_at_supports",
    "wave_speed",
]

# Relative spread of the sample intervals accepted as uniform sampling.
UNIFORM_SAMPLING_RTOL = 1e-6


class MetricsInputError(ValueError):
    """A record or setting given to the statistics is unusable; the message says why."""


def _vector(name: str, values) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise MetricsInputError(f"{name}: expected a 1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise MetricsInputError(f"{name}: contains non-finite values (NaN or inf)")
    return array


def _section(section_m) -> tuple[float, float]:
    try:
        x0, x1 = (float(x) for x in section_m)
    except (TypeError, ValueError):
        raise MetricsInputError(f"section_m: expected (x_start, x_end) in m, got {section_m!r}") \
            from None
    if not (math.isfinite(x0) and math.isfinite(x1) and x0 < x1):
        raise MetricsInputError(f"section_m: expected finite x_start < x_end, got {section_m!r}")
    return x0, x1


def lowpass_zero_phase(signal, sample_rate_hz: float, cutoff_hz: float = 20.0,
                       order: int = 4) -> np.ndarray:
    """Butterworth low-pass applied forward and backward (scipy's `sosfiltfilt`, written out in
    filters.py): zero phase.

    en50367_metrics.md: 0-20 Hz band (verified), Butterworth forward-backward (recalled). The
    forward-backward pass squares the magnitude: -6 dB (half amplitude) at `cutoff_hz`.
    """
    x = _vector("signal", signal)
    fs, fc = float(sample_rate_hz), float(cutoff_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise MetricsInputError(f"sample_rate_hz: expected a rate > 0 Hz, got {sample_rate_hz!r}")
    if not (math.isfinite(fc) and 0.0 < fc < fs / 2.0):
        raise MetricsInputError(f"cutoff_hz: expected 0 < cut-off < Nyquist = {fs / 2.0:g} Hz "
                                f"(sample rate {fs:g} Hz), got {cutoff_hz!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise MetricsInputError(f"order: expected an integer >= 1, got {order!r}")
    sos = butter_lowpass_sos(int(order), fc, fs)
    padlen = filter_padlen(sos)
    if x.size <= padlen:
        raise MetricsInputError(f"signal: the record has {x.size} samples; the order-{order} "
                                f"zero-phase filter needs more than {padlen}")
    return sosfiltfilt(sos, x)


@dataclass(frozen=True)
class ContactForceStatistics:
    """Statistics of the contact force over the evaluation section (N, percent).

    `mean`, `std` (population, ddof = 0), `actual_max` / `actual_min` are of the filtered force;
    `statistical_max` / `statistical_min` = mean +/- 3 std; `contact_loss_percent` is the share of
    section samples whose unfiltered force is <= 0.
    """

    mean: float
    std: float
    statistical_max: float
    statistical_min: float
    actual_max: float
    actual_min: float
    contact_loss_percent: float
    n_section_samples: int
    n_record_samples: int
    section_m: tuple[float, float]
    cutoff_hz: float

    def as_dict(self) -> dict[str, float]:
        """The quantities under the names of en50318_2002.toml's ranges."""
        return {name: getattr(self, name) for name in (
            "mean", "std", "statistical_max", "statistical_min", "actual_max", "actual_min",
            "contact_loss_percent")}


def _sample_rate(time_s: np.ndarray) -> float:
    if time_s.size < 2:
        raise MetricsInputError("time_s: expected at least 2 samples")
    steps = np.diff(time_s)
    dt = float(steps.mean())
    if dt <= 0.0 or np.max(np.abs(steps - dt)) > UNIFORM_SAMPLING_RTOL * dt:
        raise MetricsInputError("time_s: expected increasing, uniformly spaced samples "
                                f"(spacing {steps.min():g} .. {steps.max():g} s)")
    return 1.0 / dt


def contact_force_statistics(time_s, position_m, force_N, section_m,
                             cutoff_hz: float = 20.0) -> ContactForceStatistics:
    """EN 50367-style statistics of one pantograph's contact-force record.

    `time_s` uniformly spaced, `position_m` the pantograph's x along the line at each sample,
    `force_N` the raw contact force. The whole record is low-pass filtered in time first (so the
    filter's end effects stay outside the section), then the samples with x in the half-open
    section [x_start, x_end) are kept. The section must lie within the recorded positions (to one
    sample spacing).
    """
    t = _vector("time_s", time_s)
    x = _vector("position_m", position_m)
    f = _vector("force_N", force_N)
    if not (t.size == x.size == f.size):
        raise MetricsInputError(f"time_s, position_m, force_N: expected equal lengths, got "
                                f"{t.size}, {x.size}, {f.size}")
    x0, x1 = _section(section_m)
    fs = _sample_rate(t)
    spacing = float(np.max(np.abs(np.diff(x)))) if x.size > 1 else 0.0
    if x0 < x.min() - spacing or x1 > x.max() + spacing:
        raise MetricsInputError(f"section_m: [{x0:g}, {x1:g}) m is not covered by the record "
                                f"(positions {x.min():g} .. {x.max():g} m)")
    in_section = (x >= x0) & (x < x1)
    n = int(in_section.sum())
    if n < 2:
        raise MetricsInputError(f"section_m: [{x0:g}, {x1:g}) m holds {n} samples; expected >= 2")
    filtered = lowpass_zero_phase(f, fs, cutoff_hz)[in_section]
    mean, std = float(filtered.mean()), float(filtered.std())
    return ContactForceStatistics(
        mean=mean, std=std, statistical_max=mean + 3.0 * std, statistical_min=mean - 3.0 * std,
        actual_max=float(filtered.max()), actual_min=float(filtered.min()),
        contact_loss_percent=100.0 * float(np.count_nonzero(f[in_section] <= 0.0)) / n,
        n_section_samples=n, n_record_samples=int(f.size), section_m=(x0, x1),
        cutoff_hz=float(cutoff_hz))


def span_stds(time_s, position_m, force_N, edges_m, cutoff_hz: float = 20.0) -> list[float]:
    """The filtered contact force's standard deviation in each span [edges[j], edges[j+1]) (the
    same filter as `contact_force_statistics`, applied once to the whole record): the
    span-to-span scatter of the std, which a comparison of two runs on the same spans pairs."""
    t, x, f = (_vector(n, a) for n, a in (("time_s", time_s), ("position_m", position_m),
                                          ("force_N", force_N)))
    filtered = lowpass_zero_phase(f, _sample_rate(t), cutoff_hz)
    out = []
    for a, b in zip(edges_m[:-1], edges_m[1:]):
        inside = (x >= a) & (x < b)
        if np.count_nonzero(inside) < 2:
            raise MetricsInputError(f"span [{a:g}, {b:g}) m holds fewer than 2 samples")
        out.append(float(filtered[inside].std()))
    return out


@dataclass(frozen=True)
class SupportUplift:
    """Largest upward displacement of the contact wire at a steady arm in the section."""

    max_uplift_mm: float
    support_index: int          # column of the support in the input
    support_x_m: float
    sample_index: int           # row (time sample) at which it occurs
    n_supports: int             # supports inside the section


def max_uplift_at_supports(support_heights_m, static_heights_m, support_x_m,
                           section_m) -> SupportUplift:
    """Max uplift [mm] at the steady arms inside the section (en50367_metrics.md, recalled).

    `support_heights_m`: 2-D array, time samples x supports, contact-wire height at each steady
    arm [m]; `static_heights_m`, `support_x_m`: per support, its static height and x position.
    A support counts when x_start <= x <= x_end (closed: the supports bounding the section's spans
    are in it). Uplift is upward displacement from the static height; every given time sample is
    used, so pass only the rows the pantograph spends on the line you want to assess.
    """
    heights = np.asarray(support_heights_m, dtype=float)
    if heights.ndim != 2:
        raise MetricsInputError(f"support_heights_m: expected a 2-D array (time x supports), got "
                                f"shape {heights.shape}")
    if heights.shape[0] == 0 or not np.all(np.isfinite(heights)):
        raise MetricsInputError("support_heights_m: expected at least one row of finite values")
    static = _vector("static_heights_m", static_heights_m)
    xs = _vector("support_x_m", support_x_m)
    if not (static.size == xs.size == heights.shape[1]):
        raise MetricsInputError(f"support_heights_m, static_heights_m, support_x_m: expected one "
                                f"column/value per support, got {heights.shape[1]}, "
                                f"{static.size}, {xs.size}")
    x0, x1 = _section(section_m)
    columns = np.flatnonzero((xs >= x0) & (xs <= x1))
    if columns.size == 0:
        raise MetricsInputError(f"section_m: no support lies in [{x0:g}, {x1:g}] m")
    uplift = heights[:, columns] - static[columns]
    row, col = np.unravel_index(int(np.argmax(uplift)), uplift.shape)
    return SupportUplift(max_uplift_mm=1000.0 * float(uplift[row, col]),
                         support_index=int(columns[col]), support_x_m=float(xs[columns[col]]),
                         sample_index=int(row), n_supports=int(columns.size))


def wave_speed(tension_N, mass_per_m):
    """Transverse wave speed c = sqrt(T / m') [m/s] of a wire (en50367_metrics.md, derived)."""
    tension, mass = np.asarray(tension_N, dtype=float), np.asarray(mass_per_m, dtype=float)
    if not np.all(np.isfinite(tension) & (tension > 0.0)):
        raise MetricsInputError(f"tension_N: expected a tension > 0 N, got {tension_N!r}")
    if not np.all(np.isfinite(mass) & (mass > 0.0)):
        raise MetricsInputError(f"mass_per_m: expected a mass > 0 kg/m, got {mass_per_m!r}")
    c = np.sqrt(tension / mass)
    return float(c) if c.ndim == 0 else c


def dimensionless_speed(speed_m_per_s, tension_N, mass_per_m):
    """The ratio v / c of train speed [m/s] to the wire's wave speed (Doppler / dimensionless)."""
    speed = np.asarray(speed_m_per_s, dtype=float)
    if not np.all(np.isfinite(speed)):
        raise MetricsInputError(f"speed_m_per_s: expected a finite speed, got {speed_m_per_s!r}")
    ratio = speed / wave_speed(tension_N, mass_per_m)
    return float(ratio) if np.ndim(ratio) == 0 else ratio


def en50367_target_mean_force(speed_km_h):
    """EN 50367 target mean contact force for AC lines, 0.00097 v^2 + 70 [N], v in km/h.

    Status recalled (en50367_metrics.md: "confirm before gating"); the same source recalls the
    criterion sigma <= 0.3 Fm.
    """
    v = np.asarray(speed_km_h, dtype=float)
    if not np.all(np.isfinite(v)):
        raise MetricsInputError(f"speed_km_h: expected a finite speed, got {speed_km_h!r}")
    force = 0.00097 * v**2 + 70.0
    return float(force) if force.ndim == 0 else force

"""EN 50367 statistics: filter response, known-answer statistics, section, contact loss, errors."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator.analysis.metrics import (
    MetricsInputError,
    contact_force_statistics,
    dimensionless_speed,
    en50367_target_mean_force,
    lowpass_zero_phase,
    max_uplift_at_supports,
    wave_speed,
)

# Tolerances, each with its reason.
# Order-4 Butterworth run forward and backward: gain 1 / (1 + (f / fc)^8); at 5 Hz that is
# 1 - 1.5e-5, at 60 Hz 1.5e-4; amplitudes fitted away from the record ends.
PASSBAND_ATOL = 1e-4
STOPBAND_MAX = 1e-3
# At the cut-off the squared magnitude is exactly 1/2 (-6 dB); fitting adds ~1e-6.
CUTOFF_ATOL = 1e-4
# 2 Hz sits where the gain is 1 - 1e-8; an integer number of periods makes mean and std exact.
STATS_RTOL = 1e-6
# filters.py against scipy.signal's butter + sosfiltfilt: another order of the same arithmetic,
# measured up to 2e-11 of the signal's size (order 8 at fc / fs = 1e-3, poles nearest the unit
# circle), 3e-14 at 20 Hz / 1 kHz
SCIPY_FILTER_RTOL = 1e-10
# their gains: the numerator's coefficients are ~1e-20 at fc / fs = 1e-3 (order 8), whose
# round-off the poles' 1 / (1 - p)^n amplifies to 6e-12 at 0 Hz; 1e-15 at 20 Hz / 1 kHz
SCIPY_GAIN_ATOL = 1e-10

FS_HZ = 1000.0
SPEED_M_S = 80.0
REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "en50318_2002.toml"


def record(duration_s: float = 10.0):
    t = np.arange(int(round(duration_s * FS_HZ))) / FS_HZ
    return t, 100.0 + SPEED_M_S * t        # pantograph starts at x = 100 m


def fitted_amplitude(t, y, freq_hz) -> float:
    basis = np.column_stack([np.sin(2 * np.pi * freq_hz * t), np.cos(2 * np.pi * freq_hz * t),
                             np.ones_like(t)])
    (s, c, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(s, c)


@pytest.mark.parametrize("freq_hz, expected, tol", [
    (5.0, 1.0, PASSBAND_ATOL),
    (20.0, 0.5, CUTOFF_ATOL),
])
def test_lowpass_keeps_low_and_halves_cutoff(freq_hz, expected, tol):
    t, _ = record()
    y = lowpass_zero_phase(np.sin(2 * np.pi * freq_hz * t), FS_HZ)
    inner = slice(1000, -1000)      # the ends carry the filter's start-up transient
    assert fitted_amplitude(t[inner], y[inner], freq_hz) == pytest.approx(expected, abs=tol)


def test_lowpass_removes_above_cutoff_without_phase_shift():
    t, _ = record()
    low, high = np.sin(2 * np.pi * 5.0 * t), np.sin(2 * np.pi * 60.0 * t)
    y = lowpass_zero_phase(low + high, FS_HZ)
    inner = slice(1000, -1000)
    assert fitted_amplitude(t[inner], y[inner], 60.0) < STOPBAND_MAX
    # Zero phase: what passes lines up with the input sample by sample (up to the 60 Hz residue).
    np.testing.assert_allclose(y[inner], low[inner], rtol=0.0, atol=STOPBAND_MAX)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 8])
@pytest.mark.parametrize("fs_hz, fc_hz", [(1000.0, 20.0), (500.0, 20.0), (2000.0, 20.0),
                                          (1000.0, 1.0), (100.0, 45.0)])
def test_the_filter_is_scipy_signals(order, fs_hz, fc_hz):
    """The filter written out in filters.py (scipy.signal's import costs 0.8 s a command) gives
    scipy.signal's butter(order, fc, fs=fs, output="sos") + sosfiltfilt: the same transfer
    function, padding and initial conditions, on records of the shortest length the padding
    allows, a short and a long one (noise on a ramp: the ends' extension matters)."""
    sps = pytest.importorskip("scipy.signal")
    from orchestrator.analysis import filters

    ref = sps.butter(order, fc_hz, fs=fs_hz, output="sos")
    ours = filters.butter_lowpass_sos(order, fc_hz, fs_hz)
    assert filters.padlen(ours) == 3 * (2 * len(ref) + 1 - min((ref[:, 2] == 0).sum(),
                                                               (ref[:, 5] == 0).sum()))
    w = np.linspace(0.0, np.pi, 64)
    np.testing.assert_allclose(np.abs(sps.sosfreqz(ours, w)[1]), np.abs(sps.sosfreqz(ref, w)[1]),
                               rtol=0.0, atol=SCIPY_GAIN_ATOL)
    rng = np.random.default_rng(order)
    for n in (filters.padlen(ours) + 1, 100, 6480):
        x = rng.normal(size=n) + np.linspace(0.0, 50.0, n)
        np.testing.assert_allclose(filters.sosfiltfilt(ours, x), sps.sosfiltfilt(ref, x),
                                   rtol=0.0, atol=SCIPY_FILTER_RTOL * np.abs(x).max())


def test_statistics_of_mean_plus_sinusoid():
    t, x = record()
    mean, amplitude, freq = 120.0, 30.0, 2.0
    force = mean + amplitude * np.sin(2 * np.pi * freq * t)
    # Section from t = 2 s to t = 7 s: ten whole periods, well inside the record.
    section = (100.0 + SPEED_M_S * 2.0, 100.0 + SPEED_M_S * 7.0)
    stats = contact_force_statistics(t, x, force, section)
    std = amplitude / math.sqrt(2.0)
    assert stats.mean == pytest.approx(mean, rel=STATS_RTOL)
    assert stats.std == pytest.approx(std, rel=STATS_RTOL)
    assert stats.statistical_max == pytest.approx(mean + 3 * std, rel=STATS_RTOL)
    assert stats.statistical_min == pytest.approx(mean - 3 * std, rel=STATS_RTOL)
    assert stats.actual_max == pytest.approx(mean + amplitude, rel=STATS_RTOL)
    assert stats.actual_min == pytest.approx(mean - amplitude, rel=STATS_RTOL)
    assert stats.contact_loss_percent == 0.0
    assert stats.n_section_samples == 5000 and stats.n_record_samples == t.size


def test_whole_record_is_filtered_before_the_section_is_cut():
    t, x = record()
    rng = np.random.default_rng(1)
    force = 110.0 + 25.0 * rng.standard_normal(t.size)
    section = (300.0, 500.0)
    stats = contact_force_statistics(t, x, force, section)
    kept = lowpass_zero_phase(force, FS_HZ)[(x >= 300.0) & (x < 500.0)]
    assert stats.mean == pytest.approx(kept.mean(), rel=1e-12)
    assert stats.std == pytest.approx(kept.std(), rel=1e-12)


def test_section_is_chosen_by_position():
    t, x = record()
    force = np.where(x < 500.0, 100.0, 200.0)     # a step at x = 500 m
    # The filtered step settles within ~0.1 s = 8 m; these sections stay 100 m away from it.
    before = contact_force_statistics(t, x, force, (200.0, 400.0))
    after = contact_force_statistics(t, x, force, (600.0, 800.0))
    assert before.mean == pytest.approx(100.0, rel=STATS_RTOL)
    assert after.mean == pytest.approx(200.0, rel=STATS_RTOL)
    # Half-open [x0, x1): 200 m at 80 m/s and 1 kHz is 2500 samples.
    assert before.n_section_samples == after.n_section_samples == 2500
    assert before.section_m == (200.0, 400.0)


def test_contact_loss_is_counted_on_the_raw_force():
    t, x = record()
    force = np.full(t.size, 100.0)
    section = (260.0, 420.0)                        # t = 2 .. 4 s: 2000 samples
    start = 2000
    for k in range(4):                              # 4 x 25 samples of loss in the section
        force[start + 300 * k: start + 300 * k + 25] = 0.0
    force[start + 1500: start + 1500 + 10] = -3.0    # a negative force is no contact either
    force[500:700] = 0.0                            # outside the section: not counted
    stats = contact_force_statistics(t, x, force, section)
    assert stats.n_section_samples == 2000
    assert stats.contact_loss_percent == pytest.approx(100.0 * 110 / 2000, rel=1e-12)


@pytest.mark.skipif(not REFERENCE.is_file(), reason="shared/reference not present")
def test_statistic_names_match_the_en50318_ranges():
    with open(REFERENCE, "rb") as f:
        ranges = tomllib.load(f)["ranges"]["v250"]
    t, x = record()
    names = set(contact_force_statistics(t, x, np.full(t.size, 100.0), (200.0, 400.0)).as_dict())
    assert names == set(ranges) - {"speed_km_h", "max_uplift_at_support_mm"}


def test_max_uplift_at_supports_in_section():
    xs = np.array([0.0, 60.0, 120.0, 180.0, 240.0])
    static = np.array([5.3, 5.31, 5.29, 5.3, 5.3])
    heights = np.tile(static, (20, 1))
    heights[7, 2] += 0.050                           # 50 mm at x = 120 m
    heights[9, 1] += 0.030
    heights[3, 4] += 0.090                           # outside the section: ignored
    heights[5, 3] -= 0.070                           # downward: not an uplift
    result = max_uplift_at_supports(heights, static, xs, (60.0, 180.0))
    assert result.max_uplift_mm == pytest.approx(50.0, rel=1e-9)
    assert (result.support_index, result.support_x_m, result.sample_index) == (2, 120.0, 7)
    assert result.n_supports == 3                    # 60, 120, 180: the closed interval
    with pytest.raises(MetricsInputError, match="no support"):
        max_uplift_at_supports(heights, static, xs, (61.0, 119.0))
    with pytest.raises(MetricsInputError, match="one"):
        max_uplift_at_supports(heights, static[:4], xs, (60.0, 180.0))


def test_wave_speed_and_targets():
    # EN 50318:2002 contact wire: 20 kN, 1.35 kg/m (en50318_2002.toml).
    c = wave_speed(20000.0, 1.35)
    assert c == pytest.approx(math.sqrt(20000.0 / 1.35), rel=1e-15)
    assert dimensionless_speed(300 / 3.6, 20000.0, 1.35) == pytest.approx(300 / 3.6 / c)
    np.testing.assert_allclose(wave_speed(np.array([20000.0, 27000.0]), 1.35),
                               np.sqrt(np.array([20000.0, 27000.0]) / 1.35))
    assert en50367_target_mean_force(300.0) == pytest.approx(157.3)
    assert en50367_target_mean_force(0.0) == 70.0
    with pytest.raises(MetricsInputError, match="tension_N"):
        wave_speed(0.0, 1.35)
    with pytest.raises(MetricsInputError, match="mass_per_m"):
        dimensionless_speed(80.0, 20000.0, -1.0)


def test_bad_inputs_give_clear_errors():
    t, x = record(1.0)
    f = np.full(t.size, 100.0)
    with pytest.raises(MetricsInputError, match="samples"):
        lowpass_zero_phase(np.ones(15), FS_HZ)      # order 4 pads 15 samples each side
    with pytest.raises(MetricsInputError, match="Nyquist"):
        lowpass_zero_phase(f, 40.0)
    with pytest.raises(MetricsInputError, match="sample_rate_hz"):
        lowpass_zero_phase(f, 0.0)
    with pytest.raises(MetricsInputError, match="equal lengths"):
        contact_force_statistics(t, x, f[:-1], (110.0, 150.0))
    jittered = t.copy()
    jittered[10] += 1e-4
    with pytest.raises(MetricsInputError, match="uniformly"):
        contact_force_statistics(jittered, x, f, (110.0, 150.0))
    with pytest.raises(MetricsInputError, match="not covered"):
        contact_force_statistics(t, x, f, (150.0, 400.0))
    with pytest.raises(MetricsInputError, match="x_start < x_end"):
        contact_force_statistics(t, x, f, (150.0, 110.0))
    with pytest.raises(MetricsInputError, match="section_m"):
        contact_force_statistics(t, x, f, 150.0)
    bad = f.copy()
    bad[3] = np.nan
    with pytest.raises(MetricsInputError, match="force_N"):
        contact_force_statistics(t, x, bad, (110.0, 150.0))

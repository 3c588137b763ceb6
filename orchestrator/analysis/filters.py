"""The zero-phase Butterworth low-pass of the statistics (EN 50367's 0-20 Hz band), written out
here instead of taken from scipy.signal: importing scipy.signal costs 0.8 s (scipy 1.17: it
parses the docstrings of its functions at import), 13 % of a whole `ocl-cosim run` of EN 50318,
for two functions. The same filter as scipy's `butter(order, fc, fs=fs, output="sos")` and
`sosfiltfilt(sos, x)` with their defaults (odd extension of 3 * (2 * sections + 1 - first-order
sections) samples at each end, the steady-state initial conditions of `sosfilt_zi`):
tests/test_metrics.py holds the two to 1e-10 of the signal's size (measured 3e-14 at 20 Hz /
1 kHz, 2e-11 at the extreme of order 8 at fc / fs = 1e-3) where scipy.signal is installed (it
always is: scipy is a base dependency).

Each second-order section is applied as the difference equation it is, y[n] + a1 y[n-1] +
a2 y[n-2] = b0 x[n] + b1 x[n-1] + b2 x[n-2] with the initial state in the first two rows, one
banded triangular solve (LAPACK dtbtrs) per section and direction: forward substitution,
vectorised; scipy's direct form II transposed does the same arithmetic in another order.
"""

from __future__ import annotations

import numpy as np


def butter_lowpass_sos(order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """(sections, 6) [b0, b1, b2, 1, a1, a2]: the digital Butterworth low-pass of `order`
    (bilinear transform, pre-warped at the cut-off), poles nearest the unit circle last, the
    gain in the first section (scipy.signal.butter's choices; for an odd order scipy gives the
    first-order pole's section two of the zeros and the last section one: the same filter)."""
    n = int(order)
    wn = 2.0 * cutoff_hz / sample_rate_hz  # of the Nyquist frequency
    warped = 4.0 * np.tan(np.pi * wn / 2.0)  # analog cut-off for the bilinear transform at fs 2
    p = warped * -np.exp(1j * np.pi * np.arange(-n + 1, n, 2) / (2 * n))  # analog poles
    k = warped ** n
    pz = (4.0 + p) / (4.0 - p)  # digital poles; the n zeros are at z = -1
    k = k * np.real(1.0 / np.prod(4.0 - p))
    # pole pairs (and the real pole of an odd order), the farthest from the unit circle first
    upper = pz[pz.imag > 1e-12 * np.abs(pz)]
    real = pz[np.abs(pz.imag) <= 1e-12 * np.abs(pz)].real
    upper = upper[np.argsort(-np.abs(np.abs(upper) - 1.0))]  # decreasing distance
    sections = []
    if real.size:
        sections.append([1.0, 1.0, 0.0, 1.0, -real[0], 0.0])  # (z + 1) / (z - p)
    for q in upper:
        sections.append([1.0, 2.0, 1.0, 1.0, -2.0 * q.real, abs(q) ** 2])
    sos = np.array(sections)
    sos[0, :3] *= k
    return sos


def padlen(sos: np.ndarray) -> int:
    """The samples of odd extension at each end (scipy's sosfiltfilt default)."""
    first_order = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * (2 * len(sos) + 1 - first_order)


def _initial_state(sos: np.ndarray) -> np.ndarray:
    """(sections, 2): each section's direct-form-II-transposed state in the steady state of a
    unit step (scipy's sosfilt_zi)."""
    zi = np.empty((len(sos), 2))
    scale = 1.0
    for s, (b0, b1, b2, a0, a1, a2) in enumerate(sos):
        # (I - A^T) z = b[1:] - a[1:] b0 with A the companion matrix of [1, a1, a2]
        zi[s] = scale * np.linalg.solve(np.array([[1.0 + a1, -1.0], [a2, 1.0]]),
                                        np.array([b1 - a1 * b0, b2 - a2 * b0]))
        scale *= (b0 + b1 + b2) / (a0 + a1 + a2)
    return zi


def _section(coef: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """One second-order section over x from the state z (its first two outputs carry it)."""
    from scipy.linalg.lapack import dtbtrs

    b0, b1, b2, _, a1, a2 = coef
    r = b0 * x
    r[1:] += b1 * x[:-1]
    r[2:] += b2 * x[:-2]
    r[0] += z[0]
    r[1] += z[1]
    ab = np.empty((3, x.size))
    ab[0], ab[1], ab[2] = 1.0, a1, a2
    y, info = dtbtrs(ab, r, uplo="L")
    if info != 0:  # a unit diagonal is never singular
        raise ArithmeticError(f"dtbtrs info {info}")
    return y


def sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The sections one after the other, each from its state zi[s]."""
    y = np.asarray(x, float)
    for s in range(len(sos)):
        y = _section(sos[s], y, zi[s])
    return y


def sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Forward and backward, zero phase, on the odd extension of x (len(x) > padlen(sos))."""
    x = np.asarray(x, float)
    edge = padlen(sos)
    if x.size <= edge:
        raise ValueError(f"the signal has {x.size} samples; the filter needs more than {edge}")
    ext = np.concatenate([2.0 * x[0] - x[edge:0:-1], x, 2.0 * x[-1] - x[-2:-edge - 2:-1]])
    zi = _initial_state(sos)
    y = sosfilt(sos, ext, zi * ext[0])
    y = sosfilt(sos, y[::-1].copy(), zi * y[-1])
    return y[::-1][edge:-edge].copy()

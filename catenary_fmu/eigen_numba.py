"""Compiled kernels of the eigen-analysis's inverse iteration (eigen.py, banded solver): the
LDL^T factorisation of K - shift M in symmetric band storage, without pivoting, and its solve.

Loaded through modal_kernels.load("eigen") (a copy in the machine's cache, as the step's
kernels). Without pivoting the factorisation of an indefinite matrix can break down (a zero
pivot) or grow (large entries of L D L^T, which bound its backward error): `ldlt_factor`
returns both, and eigen.py takes LAPACK's pivoted banded LU (dgbtrf) for that shift instead
(the numpy path, and the path without numba, of the same modes to round-off).

Storage: lower symmetric band, (kd + 1, n), Fortran order: AB[r, j] = A[j + r, j]; L the same
with a unit diagonal (its row 0 holds nothing), D in d.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)  # nogil: the modes' threads run side by side


@_jit
def ldlt_factor(KL, ML, shift, L, d):
    """L D L^T = K - shift M (KL, ML: the lower bands of K and M; L, d overwritten). Returns
    (info, growth): info 0, or j + 1 where pivot j is exactly zero (L, d then unusable);
    growth = max_j |d_j| max(1, max_r L[r, j]^2) / max |K - shift M|, which bounds the
    entries of |L| |D| |L^T| relative to the matrix's up to a factor kd + 1."""
    kd1, n = KL.shape
    kd = kd1 - 1
    amax = 0.0
    for j in range(n):
        for r in range(kd1):
            a = KL[r, j] - shift * ML[r, j]
            L[r, j] = a
            if abs(a) > amax:
                amax = a if a > 0.0 else -a
    gmax = 0.0
    for j in range(n):
        dj = L[0, j]
        if dj == 0.0:
            return j + 1, np.inf
        d[j] = dj
        inv = 1.0 / dj
        m = min(kd, n - 1 - j)
        lmax = 1.0
        for r in range(1, m + 1):
            lr = L[r, j] * inv
            L[r, j] = lr
            if lr * lr > lmax:
                lmax = lr * lr
        g = abs(dj) * lmax
        if g > gmax:
            gmax = g
        for c in range(1, m + 1):  # the trailing block's column j + c, rows j + c .. j + m
            lc = L[c, j] * dj
            for r in range(c, m + 1):
                L[r - c, j + c] -= L[r, j] * lc
    return 0, gmax / amax if amax > 0.0 else np.inf


@_jit
def ldlt_solve(L, d, b):
    """b overwritten by (L D L^T)^-1 b; returns b."""
    kd1, n = L.shape
    kd = kd1 - 1
    for j in range(n):  # L y = b
        bj = b[j]
        m = min(kd, n - 1 - j)
        for r in range(1, m + 1):
            b[j + r] -= L[r, j] * bj
    for j in range(n):
        b[j] /= d[j]
    for j in range(n - 1, -1, -1):  # L^T x = y
        m = min(kd, n - 1 - j)
        c = b[j]
        for r in range(1, m + 1):
            c -= L[r, j] * b[j + r]
        b[j] = c
    return b


def warm() -> None:
    """Every kernel's compiled code loaded (from numba's cache, or compiled): a small pencil."""
    n, kd = 6, 2
    KL = np.zeros((kd + 1, n), order="F")
    KL[0], KL[1, :-1], KL[2, :-2] = 4.0, -1.0, 0.5
    ML = np.zeros((kd + 1, n), order="F")
    ML[0] = 1.0
    L = np.empty_like(KL, order="F")
    d = np.empty(n)
    info, _ = ldlt_factor(KL, ML, 0.5, L, d)
    if info:
        raise RuntimeError("eigen_numba.warm: the test pencil did not factor")
    ldlt_solve(L, d, np.ones(n))

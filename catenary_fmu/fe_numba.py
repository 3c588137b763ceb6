"""The finite-element step's compiled kernels (numba), loaded by modal_kernels.py on first use
(`load("fe")`): the full model's and the moving window's step (dynamics.py; docs/dynamics.md,
"The compiled step"). Each replaces a run of numpy and LAPACK calls with the same arithmetic to
round-off (the sums reassociated, the banded solve by columns with the reciprocal diagonal)."""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=True, nogil=True)

@_jit
def fe_free(X, pred, Kr, ab, rd, l_idx, l_val, P, y):
    """The full (or windowed) model's slack-independent free response (dynamics.py
    `_base_solve`) in one call: P = pred @ X (rows u_hat, v_hat, the sparse product's argument,
    x_m / c_m, u_c of the state's rows u, v, a), y = S^-1 (K P[2] + loads) - P[3]. K in row
    band storage Kr (n, 2 kd + 1), Kr[j, kd + i - j] = K[j, i]; S = U^T U with U in LAPACK's
    upper band storage ab (kd + 1, n) (dpbtrf's), rd = 1 / diag(U); the loads l_val added at
    the rows l_idx (-1: a fixed DOF, none) in their order. The rows away from the ends run
    loops of a fixed length (kd, 2 kd + 1), which the compiler unrolls and vectorises."""
    n = X.shape[1]
    kd = ab.shape[0] - 1
    w = 2 * kd + 1
    for r in range(5):
        c0, c1, c2 = pred[r, 0], pred[r, 1], pred[r, 2]
        for j in range(n):
            P[r, j] = c0 * X[0, j] + c1 * X[1, j] + c2 * X[2, j]
    arg = P[2]
    for j in range(n):  # y = K P[2]
        s = 0.0
        if kd <= j < n - kd:
            for k in range(w):
                s += Kr[j, k] * arg[j - kd + k]
        else:
            for k in range(max(0, kd - j), min(w, kd + n - j)):
                s += Kr[j, k] * arg[j - kd + k]
        y[j] = s
    for i in range(l_idx.size):
        if l_idx[i] >= 0:
            y[l_idx[i]] += l_val[i]
    for j in range(min(kd, n)):  # U^T z = y (row j of U^T: column j of U, contiguous in ab)
        t = 0.0
        for i in range(j):
            t += ab[kd + i - j, j] * y[i]
        y[j] = (y[j] - t) * rd[j]
    for j in range(kd, n):  # the last term (the row just solved) apart: the others overlap
        t = 0.0
        for k in range(kd - 1):
            t += ab[k, j] * y[j - kd + k]
        y[j] = ((y[j] - t) - ab[kd - 1, j] * y[j - 1]) * rd[j]
    for j in range(n - 1, kd - 1, -1):  # U x = z, by columns
        xj = y[j] * rd[j]
        y[j] = xj
        for k in range(kd):
            y[j - kd + k] -= ab[k, j] * xj
    for j in range(min(kd, n) - 1, -1, -1):
        xj = y[j] * rd[j]
        y[j] = xj
        for i in range(j):
            y[i] -= ab[kd + i - j, j] * xj
    for j in range(n):
        y[j] -= P[3, j]

@_jit
def fe_end(P, a0, Za, f1, bdt2, gdt, X):
    """The finite-element step's end (dynamics.py `_end_motion`): a1 = a0 + Za f1, u1 = u_hat +
    bdt2 a1, v1 = v_hat + gdt a1 as the rows of X (3, n)."""
    n = a0.size
    for j in range(n):
        a = a0[j]
        for k in range(f1.size):
            a += Za[j, k] * f1[k]
        X[2, j] = a
        X[0, j] = P[0, j] + bdt2 * a
        X[1, j] = P[1, j] + gdt * a

@_jit
def _fe_bt(bidx, bval, V, c, d):
    """b_d . V[:, c] (the gathered dropper vector d of dynamics.FineSystem.b_idx / b_val)."""
    t = 0.0
    for k in range(bidx.shape[1]):
        t += bval[d, k] * V[bidx[d, k], c]
    return t

@_jit
def fe_predict_one(P, y0, Wc, wmask, c1af, sidx, Zs, Wsm, BtZs, N0, k_d, bidx, bval, idx,
                   coef, qv, bdt2, gdt, Y, out, bt_free, bt_Za):
    """One load's prediction of the finite-element step (dynamics.py `_fe_predict_one`) from
    the step's free solve (P and y0 = a0 of `_base_solve`): Y (n, 2) = [a0, the load's unit
    response Wc @ ((1 - a_f) coef, 0 where not wmask)] and, with slack droppers sidx, their
    Woodbury correction Y += Zs [C + Wsm (B_s^T Y + BtZs C)], C = [N0_s + k_s b_s.u_c, 0]; the
    wire's free height and velocity and the compliances at the load (out = [w_free, v_free, G,
    H]; element rows idx, -1 fixed, Hermite weights coef, static heights qv); every dropper's
    free elongation and its rate per newton (bt_free, bt_Za[:, 0])."""
    n, s = y0.size, sidx.size
    w0 = c1af * coef[0] if wmask[0] else 0.0
    w1 = c1af * coef[1] if wmask[1] else 0.0
    w2 = c1af * coef[2] if wmask[2] else 0.0
    w3 = c1af * coef[3] if wmask[3] else 0.0
    for j in range(n):
        Y[j, 0] = y0[j]
        Y[j, 1] = Wc[j, 0] * w0 + Wc[j, 1] * w1 + Wc[j, 2] * w2 + Wc[j, 3] * w3
    if s:
        C0 = np.empty(s)
        r0 = np.empty(s)
        r1 = np.empty(s)
        for i in range(s):
            d = sidx[i]
            t = 0.0
            for k in range(bidx.shape[1]):
                t += bval[d, k] * P[4, bidx[d, k]]
            C0[i] = N0[d] + k_d[d] * t
        for i in range(s):
            t = 0.0
            for l in range(s):
                t += BtZs[i, l] * C0[l]
            r0[i] = _fe_bt(bidx, bval, Y, 0, sidx[i]) + t
            r1[i] = _fe_bt(bidx, bval, Y, 1, sidx[i])
        c0 = np.empty(s)
        c1 = np.empty(s)
        for i in range(s):
            t0 = C0[i]
            t1 = 0.0
            for l in range(s):
                t0 += Wsm[i, l] * r0[l]
                t1 += Wsm[i, l] * r1[l]
            c0[i] = t0
            c1[i] = t1
        for j in range(n):
            a, b = Y[j, 0], Y[j, 1]
            for i in range(s):
                a += Zs[j, i] * c0[i]
                b += Zs[j, i] * c1[i]
            Y[j, 0] = a
            Y[j, 1] = b
    a0 = za = u = v = 0.0
    for a in range(4):
        i = idx[a]
        if i >= 0:
            a0 += coef[a] * Y[i, 0]
            za += coef[a] * Y[i, 1]
            u += coef[a] * P[0, i]
            v += coef[a] * P[1, i]
    static = 0.0
    for a in range(4):
        static += coef[a] * qv[a]
    out[0] = static + u + bdt2 * a0
    out[1] = v + gdt * a0
    out[2] = bdt2 * za
    out[3] = gdt * za
    for d in range(bidx.shape[0]):
        t = 0.0
        for k in range(bidx.shape[1]):
            t += bval[d, k] * P[0, bidx[d, k]]
        bt_free[d] = t + bdt2 * _fe_bt(bidx, bval, Y, 0, d)
        bt_Za[d, 0] = bdt2 * _fe_bt(bidx, bval, Y, 1, d)

@_jit
def fe_commit_one(bt_free, bt_Za, f1, k_d, N0, slack0, force, P, a0, Za, bdt2, gdt, slack, X):
    """One load's commit of the finite-element step (dynamics.py `_commit_one`): the droppers
    a step with end force f1 leaves slack (into slack); unless that set differs from slack0
    (then False and no step, unless force), the step's end u, v, a into X (3, n) (`fe_end`)."""
    same = True
    for d in range(bt_free.size):
        sl = N0[d] + k_d[d] * (bt_free[d] + bt_Za[d, 0] * f1[0]) < 0.0
        slack[d] = sl
        if sl != slack0[d]:
            same = False
    if not (same or force):
        return False
    fe_end(P, a0, Za, f1, bdt2, gdt, X)
    return True


def warm() -> None:
    """Each kernel once on small arrays of the layouts dynamics.py passes (C-contiguous state
    and predictor rows, the Fortran-order band and columns, int64 indices), so that numba loads
    (or compiles) their code during the model's set-up rather than at a step."""
    f64 = np.zeros
    n, kd = 30, 2
    fe_free(f64((3, n)), f64((5, 3)), f64((n, 2 * kd + 1)), np.zeros((kd + 1, n), order="F"),
            f64(n), np.zeros(4, np.int64), f64(4), f64((5, n)), f64(n))
    for P in (1, 2):  # the loads' columns of a step's (n, 1 + P) Fortran-order solve
        fe_end(f64((5, n)), f64(n), np.zeros((n, 1 + P), order="F")[:, 1:], f64(P), 0.0, 0.0,
               f64((3, n)))
    D, W = 3, 4
    b_idx, b_val = np.zeros((D, W), np.int64), f64((D, W))
    for s in (0, 1, 2):  # Zs (n, s): of no, one (C layout) and more (F) slack droppers
        fe_predict_one(f64((5, n)), f64(n), np.zeros((n, 4), order="F"), np.ones(4, np.bool_),
                       0.0, np.zeros(s, np.int64), np.zeros((n, s), order="F"), f64((s, s)),
                       f64((s, s)), f64(D), f64(D), b_idx, b_val, np.zeros(4, np.int64), f64(4),
                       f64(4), 0.0, 0.0, np.zeros((n, 2), order="F"), f64(4), f64(D),
                       f64((D, 1)))
    fe_commit_one(f64(D), f64((D, 1)), f64(1), f64(D), f64(D), np.zeros(D, np.bool_), False,
                  f64((5, n)), f64(n), np.zeros((n, 1), order="F"), 0.0, 0.0,
                  np.zeros(D, np.bool_), f64((3, n)))

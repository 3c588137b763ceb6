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
def fe_predict(P, y0, WA, jj, c1af, sidx, Zs, Wsm, BtZs, N0, k_d, bidx, bval, idx, coef, qv,
               bdt2, gdt, Y, w_free, v_free, G, H, bt_free, bt_Za):
    """The prediction of the finite-element step for loads that all may carry force
    (dynamics.py `_fe_predict`) from the step's free solve (P and y0 = a0 of `_base_solve`):
    Y (n, 1 + L) = [a0, each load's unit response (the columns jj of the precomputed S^-1 e_j,
    WA, weighted (1 - a_f) coef; jj -1: a fixed DOF, none)] and, with slack droppers sidx, their
    Woodbury correction Y += Zs [C + Wsm (B_s^T Y + BtZs C)], C = [N0_s + k_s b_s.u_c, 0...];
    the wire's free height and velocity at the loads and their compliances (element rows idx,
    -1 fixed, Hermite weights coef, static heights qv); every dropper's free elongation and its
    rate per newton of each load (bt_free, bt_Za)."""
    n, s, L = y0.size, sidx.size, jj.shape[0]
    for j in range(n):
        Y[j, 0] = y0[j]
    for p in range(L):
        w0 = c1af * coef[p, 0] if jj[p, 0] >= 0 else 0.0
        w1 = c1af * coef[p, 1] if jj[p, 1] >= 0 else 0.0
        w2 = c1af * coef[p, 2] if jj[p, 2] >= 0 else 0.0
        w3 = c1af * coef[p, 3] if jj[p, 3] >= 0 else 0.0
        j0, j1 = max(jj[p, 0], 0), max(jj[p, 1], 0)
        j2, j3 = max(jj[p, 2], 0), max(jj[p, 3], 0)
        for j in range(n):
            Y[j, 1 + p] = WA[j, j0] * w0 + WA[j, j1] * w1 + WA[j, j2] * w2 + WA[j, j3] * w3
    K = 1 + L
    PT = P.T  # P's rows as the columns _fe_bt reads
    if s:
        C0 = np.empty(s)
        for i in range(s):
            d = sidx[i]
            C0[i] = N0[d] + k_d[d] * _fe_bt(bidx, bval, PT, 4, d)
        r = np.empty((s, K))
        for i in range(s):
            t = 0.0
            for l in range(s):
                t += BtZs[i, l] * C0[l]
            for c in range(K):
                r[i, c] = _fe_bt(bidx, bval, Y, c, sidx[i])
            r[i, 0] += t
        Cf = np.empty((s, K))
        for i in range(s):
            for c in range(K):
                t = C0[i] if c == 0 else 0.0
                for l in range(s):
                    t += Wsm[i, l] * r[l, c]
                Cf[i, c] = t
        for c in range(K):
            for j in range(n):
                t = Y[j, c]
                for i in range(s):
                    t += Zs[j, i] * Cf[i, c]
                Y[j, c] = t
    for p in range(L):
        u = v = static = 0.0
        at = np.zeros(K)
        for a in range(4):
            i = idx[p, a]
            static += coef[p, a] * qv[p, a]
            if i >= 0:
                for c in range(K):
                    at[c] += coef[p, a] * Y[i, c]
                u += coef[p, a] * P[0, i]
                v += coef[p, a] * P[1, i]
        w_free[p] = static + u + bdt2 * at[0]
        v_free[p] = v + gdt * at[0]
        for q in range(L):
            G[p, q] = bdt2 * at[1 + q]
            H[p, q] = gdt * at[1 + q]
    for d in range(bidx.shape[0]):
        bt_free[d] = _fe_bt(bidx, bval, PT, 0, d) + bdt2 * _fe_bt(bidx, bval, Y, 0, d)
        for q in range(L):
            bt_Za[d, q] = bdt2 * _fe_bt(bidx, bval, Y, 1 + q, d)

@_jit
def fe_commit(bt_free, bt_Za, f1, k_d, N0, slack0, force, P, a0, Za, bdt2, gdt, slack, X):
    """The commit of the finite-element step (dynamics.py `_fe_commit`): the droppers a step
    with end forces f1 leaves slack (into slack); unless that set differs from slack0 (then
    False and no step, unless force), the step's end u, v, a into X (3, n) (`fe_end`)."""
    same = True
    for d in range(bt_free.size):
        t = bt_free[d]
        for q in range(f1.size):
            t += bt_Za[d, q] * f1[q]
        sl = N0[d] + k_d[d] * t < 0.0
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
    D, W = 3, 4
    b_idx, b_val = np.zeros((D, W), np.int64), f64((D, W))
    for s in (0, 1, 2):  # Zs (n, s): of no, one (C layout) and more (F) slack droppers
        for L in (1, 2):  # one load, two (bt_Za, G, H and Y's columns)
            fe_predict(f64((5, n)), f64(n), np.zeros((n, 8), order="F"),
                       np.zeros((L, 4), np.int64), 0.0, np.zeros(s, np.int64),
                       np.zeros((n, s), order="F"), f64((s, s)), f64((s, s)), f64(D), f64(D),
                       b_idx, b_val, np.zeros((L, 4), np.int64), f64((L, 4)), f64((L, 4)), 0.0,
                       0.0, np.zeros((n, 1 + L), order="F"), f64(L), f64(L), f64((L, L)),
                       f64((L, L)), f64(D), f64((D, L)))
    for L in (1, 2):
        fe_commit(f64(D), f64((D, L)), f64(L), f64(D), f64(D), np.zeros(D, np.bool_), False,
                  f64((5, n)), f64(n), np.zeros((n, 1 + L), order="F")[:, 1:], 0.0, 0.0,
                  np.zeros(D, np.bool_), f64((3, n)))

"""The modal step's compiled kernels (numba), loaded by modal_kernels.py on first use: see
there and docs/fast_catenary.md ("Cost")."""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=True, nogil=True)

@_jit
def free_step(X4, PX, A4, f0, phi0, saf, n_start, phi, Xf, wv):
    """The all-taut free end state Xf = [u_free; v_free; a0] of a step from the state
    X4[:3] = [u; v; a]: a0 = PX . [u; v; a] + a_f S^-1 phi0^T f0 (the first n_start loads'
    start forces); puts phi @ [u_free, v_free] in wv (P, 2). (The droppers' B^T u_free is
    modal.py's, from the float32 copy of B^T.)"""
    m = X4.shape[1]
    P = phi.shape[0]
    a01, a02, a03 = A4[0, 1], A4[0, 2], A4[0, 3]
    a12, a13 = A4[1, 2], A4[1, 3]
    for p in range(P):
        wv[p, 0] = 0.0
        wv[p, 1] = 0.0
    for i in range(m):
        u, v, a = X4[0, i], X4[1, i], X4[2, i]
        a0 = PX[0, i] * u + PX[1, i] * v + PX[2, i] * a
        if n_start:
            g = 0.0
            for p in range(n_start):
                g += f0[p] * phi0[p, i]
            a0 += saf[i] * g
        uf = u + a01 * v + a02 * a + a03 * a0
        vf = v + a12 * a + a13 * a0
        Xf[0, i] = uf
        Xf[1, i] = vf
        Xf[2, i] = a0
        for p in range(P):
            wv[p, 0] += phi[p, i] * uf
            wv[p, 1] += phi[p, i] * vf

@_jit
def slack_step(h0, K1, W, BmT, idx, cu, X4, Xf, W1, pz, pzl, bBtZs, bt_taut, btZa0,
               phiZa0, near, Rl, static, wv, bdt2, gdt):
    """The slack droppers' Woodbury correction of a prediction (modal.py, predict, _slack_set):
    returns (w_free, v_free, G, H, bt_corr, btZa, Cm) with Cm = [zc0, corr1] and bt_corr the
    correction of the droppers' free elongations bt_taut (their sum is the prediction's)."""
    s = idx.size
    m = X4.shape[1]
    P = pz.shape[0]
    D = bt_taut.size
    ec = np.zeros(s)  # b_s^T u_c
    ga = np.zeros(s)  # b_s^T a0
    c0, c1, c2 = cu[0], cu[1], cu[2]
    for j in range(s):
        d = idx[j]
        e = 0.0
        g = 0.0
        for i in range(m):
            b = BmT[d, i]
            e += b * (c0 * X4[0, i] + c1 * X4[1, i] + c2 * X4[2, i])
            g += b * Xf[2, i]
        ec[j] = e
        ga[j] = g
    Cm = np.empty((s, 1 + P))
    for j in range(s):
        acc = h0[j]
        for l in range(s):
            acc += K1[j, l] * ec[l] + W[j, l] * ga[l]
        Cm[j, 0] = acc
        for q in range(P):
            c = 0.0
            for l in range(s):
                c += W1[j, l] * pzl[q, idx[l]]
            Cm[j, 1 + q] = c
    PC = np.zeros((P, 1 + P))
    for p in range(P):
        for k in range(1 + P):
            c = 0.0
            for j in range(s):
                c += pz[p, idx[j]] * Cm[j, k]
            PC[p, k] = c
    w_free = np.empty(P)
    v_free = np.empty(P)
    G = np.empty((P, P))
    H = np.empty((P, P))
    for p in range(P):
        w_free[p] = static[p] + wv[p, 0] + bdt2 * PC[p, 0]
        v_free[p] = wv[p, 1] + gdt * PC[p, 0]
        for q in range(P):
            z = phiZa0[p, q] + (PC[p, 1 + q] if near[p, q] else 0.0)
            G[p, q] = bdt2 * z + Rl[p, q]
            H[p, q] = gdt * z
    bt_corr = np.empty(D)
    btZa = np.empty((D, P))
    for d in range(D):
        c = 0.0
        for j in range(s):
            c += bBtZs[d, j] * Cm[j, 0]
        bt_corr[d] = c
        for q in range(P):
            c = btZa0[d, q]
            for j in range(s):
                c += bBtZs[d, j] * Cm[j, 1 + q]
            btZa[d, q] = c
    return w_free, v_free, G, H, bt_corr, btZa, Cm

@_jit
def commit_step(X4, Xf, phi, s1, f1, Z, idx, Cm, A4, X1):
    """The end state X1[:3] = A4 @ [u; v; a; a1] with a1 = a0 + (1 - a_f) S^-1 phi^T f1
    + Z[:, idx] (zc0 + corr1 f1) (the slack droppers idx, Cm = [zc0, corr1])."""
    m = X4.shape[1]
    P = f1.size
    s = idx.size
    zz = np.empty(s)
    for j in range(s):
        c = Cm[j, 0]
        for q in range(P):
            c += Cm[j, 1 + q] * f1[q]
        zz[j] = c
    a01, a02, a03 = A4[0, 1], A4[0, 2], A4[0, 3]
    a12, a13 = A4[1, 2], A4[1, 3]
    for i in range(m):
        g = 0.0
        for p in range(P):
            g += f1[p] * phi[p, i]
        a1 = Xf[2, i] + s1[i] * g
        for j in range(s):
            a1 += Z[i, idx[j]] * zz[j]
        u, v, a = X4[0, i], X4[1, i], X4[2, i]
        X1[0, i] = u + a01 * v + a02 * a + a03 * a1
        X1[1, i] = v + a12 * a + a13 * a1
        X1[2, i] = a1

@_jit
def uplift(sup_Phi, u, rs, f):
    """The steady arms' uplift sup_Phi @ u + rs @ f."""
    S, m = sup_Phi.shape
    out = np.empty(S)
    for j in range(S):
        c = 0.0
        for i in range(m):
            c += sup_Phi[j, i] * u[i]
        for p in range(f.size):
            c += rs[j, p] * f[p]
        out[j] = c
    return out

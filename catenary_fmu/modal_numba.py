"""The modal step's compiled kernels (numba), loaded by modal_kernels.py on first use: see
there and docs/fast_catenary.md ("Cost")."""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=True, nogil=True)

@_jit
def _plus_loads(base, s, f, phi, n, out):
    """out = base + s * (f[:n] @ phi[:n]) elementwise (out may be base): the loads' term of
    an acceleration. The loops have no inner loop over loads (which keeps the compiler from
    vectorising them)."""
    m = base.size
    if n == 1:
        c = f[0]
        for i in range(m):
            out[i] = base[i] + s[i] * (c * phi[0, i])
        return
    g = np.zeros(m)
    for p in range(n):
        c = f[p]
        for i in range(m):
            g[i] += c * phi[p, i]
    for i in range(m):
        out[i] = base[i] + s[i] * g[i]

@_jit
def _newmark_end(X4, A4, X):
    """X[0], X[1] = u, v at the step's end from X4[:3] = [u; v; a] and the end acceleration
    X[2] (Newmark: rows 0 and 1 of A4 @ [u; v; a; X[2]])."""
    a01, a02, a03 = A4[0, 1], A4[0, 2], A4[0, 3]
    a12, a13 = A4[1, 2], A4[1, 3]
    for i in range(X4.shape[1]):
        u, v, a, a1 = X4[0, i], X4[1, i], X4[2, i], X[2, i]
        X[0, i] = u + a01 * v + a02 * a + a03 * a1
        X[1, i] = v + a12 * a + a13 * a1

@_jit
def free_step(X4, PX, A4, f0, phi0, saf, n_start, phi, Xf, wv):
    """The all-taut free end state Xf = [u_free; v_free; a0] of a step from the state
    X4[:3] = [u; v; a]: a0 = PX . [u; v; a] + a_f S^-1 phi0^T f0 (the first n_start loads'
    start forces); puts phi @ [u_free, v_free] in wv (P, 2). (The droppers' B^T u_free is
    modal.py's, from the float32 copy of B^T.)"""
    _free_into(X4, PX, A4, f0, phi0, saf, n_start, phi, Xf, wv)

@_jit
def _free_into(X4, PX, A4, f0, phi0, saf, n_start, phi, Xf, wv):
    """free_step's work."""
    m = X4.shape[1]
    P = phi.shape[0]
    for i in range(m):
        Xf[2, i] = PX[0, i] * X4[0, i] + PX[1, i] * X4[1, i] + PX[2, i] * X4[2, i]
    if n_start:
        _plus_loads(Xf[2], saf, f0, phi0, n_start, Xf[2])
    _newmark_end(X4, A4, Xf)
    for p in range(P):
        w = 0.0
        c = 0.0
        for i in range(m):
            w += phi[p, i] * Xf[0, i]
            c += phi[p, i] * Xf[1, i]
        wv[p, 0] = w
        wv[p, 1] = c

@_jit
def position(P_cw, el_cols, small, Rs, e, coef):
    """(phi, sm, rs) at loads in contact-wire elements e with cubic Hermite coefficients coef
    (P, 4): the mode shapes phi (P, m) = coef_p @ P_cw[el_cols[e_p]], the per-element table's
    row sm (P, W) = coef_p @ small[e_p] and the steady arms' residual uplift per unit load
    rs (S, P) = coef_p @ Rs[el_cols[e_p]] (modal.py, _position)."""
    P = e.size
    phi = np.empty((P, P_cw.shape[1]))
    sm = np.empty((P, small.shape[2]))
    rs = np.empty((Rs.shape[1], P))
    for p in range(P):
        _position_into(P_cw, el_cols, small, Rs, e[p], coef[p], phi, sm, rs, p)
    return phi, sm, rs

@_jit
def _position_into(P_cw, el_cols, small, Rs, k, coef, phi, sm, rs, p):
    """position's work for load p in element k with coefficients coef (4,)."""
    m = P_cw.shape[1]
    W = small.shape[2]
    S = Rs.shape[1]
    r0, r1, r2, r3 = el_cols[k, 0], el_cols[k, 1], el_cols[k, 2], el_cols[k, 3]
    c0, c1, c2, c3 = coef[0], coef[1], coef[2], coef[3]
    for i in range(m):
        phi[p, i] = (c0 * P_cw[r0, i] + c1 * P_cw[r1, i] + c2 * P_cw[r2, i]
                     + c3 * P_cw[r3, i])
    for j in range(W):
        sm[p, j] = (c0 * small[k, 0, j] + c1 * small[k, 1, j] + c2 * small[k, 2, j]
                    + c3 * small[k, 3, j])
    for j in range(S):
        rs[j, p] = c0 * Rs[r0, j] + c1 * Rs[r1, j] + c2 * Rs[r2, j] + c3 * Rs[r3, j]

@_jit
def predict_one(X4, PX, A4, f0, phi0, saf, n_start, P_cw, el_cols, small, Rs, k, coef, B32,
                starts, bnd, free, h0, K1, W, BmT, idx, cu, W1, bBtZs, bdt2, gdt, near, phi, sm,
                rs, Xf, wv, bt, bound, res, btZa, Cm, corr, bt_corr):
    """One load's prediction in one call (modal.py, _predict_one), the operations of the
    kernels position, free_step, elongations and slack_step in turn: with `free`, the load's
    tables at element k with Hermite coefficients coef (phi (1, m), sm (1, W), rs (S, 1)), the
    free step (Xf, wv) and the droppers' free elongations with their rounding bound (bt, bound);
    without, those of the last call (the same free step, another slack set). res (4, 1):
    w_free, v_free, G, H; btZa (D, 1): the droppers' elongations per unit end load; with slack
    droppers (idx) slack_step's Cm (s, 2), its correction corr (D,) of the free elongations and
    their sum bt_corr = bt + corr (untouched without). near: the read-only (1, 1) mask of
    modal.py's one-load positions (slack_step's compiled code for their types, not another)."""
    if free:
        _position_into(P_cw, el_cols, small, Rs, k, coef, phi, sm, rs, 0)
        _free_into(X4, PX, A4, f0, phi0, saf, n_start, phi, Xf, wv)
        _elongations_into(B32, Xf[0], starts, bnd, bt, bound)
    D = bt.size
    q, R, t = _one_load(sm, coef)
    for d in range(D):
        btZa[d, 0] = sm[0, 9 + d]
    if idx.size == 0:
        res[0], res[1] = q + wv[0, 0], wv[0, 1]
        res[2], res[3] = _one_compliance(R, t, bdt2, gdt)
        return
    pz = np.empty((1, D))
    for d in range(D):
        pz[0, d] = sm[0, 9 + D + d]
    w_free, v_free, G, H, c, Z, C = slack_step(
        h0, K1, W, BmT, idx, cu, X4, Xf, W1, pz, pz, bBtZs, bt, btZa.copy(),
        np.full((1, 1), t), near, np.full((1, 1), R), np.full(1, q), wv, bdt2, gdt)
    res[0], res[1], res[2], res[3] = w_free[0], v_free[0], G[0, 0], H[0, 0]
    for d in range(D):
        corr[d] = c[d]
        btZa[d, 0] = Z[d, 0]
        bt_corr[d] = bt[d] + c[d]
    for j in range(idx.size):
        Cm[j, 0], Cm[j, 1] = C[j, 0], C[j, 1]

_exact = numba.njit(cache=True, nogil=True)  # no reassociation (LLVM still fuses a * b + c)


@_exact
def _one_load(sm, coef):
    """(q, R, t) of one load from its table row sm (1, W): its static height, c R_e c and
    phi (1 - a_f) S^-1 phi^T, the products and sums of modal.py's _one_position in its order
    (to round-off: the compiled code fuses multiply-adds)."""
    c0, c1, c2, c3 = coef[0], coef[1], coef[2], coef[3]
    R = c0 * sm[0, 1] + c1 * sm[0, 2] + c2 * sm[0, 3] + c3 * sm[0, 4]
    t = c0 * sm[0, 5] + c1 * sm[0, 6] + c2 * sm[0, 7] + c3 * sm[0, 8]
    return sm[0, 0], R, t


@_exact
def _one_compliance(R, t, bdt2, gdt):
    """(G, H) = (beta dt^2 t + R, gamma dt t), as modal.py's _one_position."""
    return bdt2 * t + R, gdt * t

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
def elongations(B32, uf, starts, bnd):
    """(bt, bound): the droppers' b^T u_free from the float32 copy of B^T (float32 products
    and sums, in any order: the rounding bound holds for every order) and the bound of that
    rounding per dropper, bnd @ (||u_k|| per block of modes starting at `starts`)."""
    bt = np.empty(B32.shape[0])
    bound = np.empty(B32.shape[0])
    _elongations_into(B32, uf, starts, bnd, bt, bound)
    return bt, bound

@_jit
def _elongations_into(B32, uf, starts, bnd, bt, bound):
    """elongations' work, into bt and bound."""
    D, m = B32.shape
    u32 = np.empty(m, np.float32)
    for i in range(m):
        u32[i] = uf[i]
    b32 = np.dot(B32, u32)  # BLAS sgemv, as the numpy step's product
    for d in range(D):
        bt[d] = b32[d]
    nb = starts.size
    norms = np.empty(nb)
    for k in range(nb):
        stop = starts[k + 1] if k + 1 < nb else m
        c = 0.0
        for i in range(starts[k], stop):
            c += uf[i] * uf[i]
        norms[k] = math.sqrt(c)
    for d in range(D):
        c = 0.0
        for k in range(nb):
            c += bnd[d, k] * norms[k]
        bound[d] = c

@_jit
def slack_test(bt_free, btZa, f1, k_d, N0, bound, BmT, uf, bt_el, exact, corr):
    """Which droppers a step with end forces f1 leaves slack: N0 + k (bt_free + btZa f1) < 0;
    a dropper within `bound` of zero is decided with its float64 row b_d^T u_free (made once
    into bt_el, marked in `exact`; bt_free[d] = bt_el[d] + corr[d] where the prediction has a
    slack correction corr, of size 0 where bt_free is bt_el itself)."""
    slack = np.empty(bt_free.size, np.bool_)
    _slack_test_into(bt_free, btZa, f1, k_d, N0, bound, BmT, uf, bt_el, exact, corr, slack)
    return slack

@_jit
def _slack_test_into(bt_free, btZa, f1, k_d, N0, bound, BmT, uf, bt_el, exact, corr, slack):
    """slack_test's work, into slack."""
    D = bt_free.size
    P = f1.size
    m = uf.size
    for d in range(D):
        e = 0.0
        for q in range(P):
            e += btZa[d, q] * f1[q]
        e = (e + bt_free[d]) * k_d[d] + N0[d]
        if abs(e) <= bound[d]:
            if not exact[d]:
                c = 0.0
                for i in range(m):
                    c += BmT[d, i] * uf[i]
                bt_el[d] = c
                exact[d] = True
            if corr.size:
                bt_free[d] = bt_el[d] + corr[d]
            e = 0.0
            for q in range(P):
                e += btZa[d, q] * f1[q]
            e = (e + bt_free[d]) * k_d[d] + N0[d]
        slack[d] = e < 0.0

@_jit
def commit_step(X4, Xf, phi, s1, f1, Zs, Cm, A4, X1, sup_Phi, rs, fl, up):
    """The end state X1[:3] = A4 @ [u; v; a; a1] with a1 = a0 + (1 - a_f) S^-1 phi^T f1
    + Zs (zc0 + corr1 f1) (f1: the end loads' forces, Zs = S^-1 b_s of the slack droppers,
    (m, s) contiguous, Cm = [zc0, corr1]), and the steady arms' uplift there,
    up = sup_Phi @ u1 + rs @ fl (fl: the loads' forces, as the state keeps them)."""
    m = X4.shape[1]
    P = f1.size
    s = Zs.shape[1]
    zz = np.empty(s)
    for j in range(s):
        c = Cm[j, 0]
        for q in range(P):
            c += Cm[j, 1 + q] * f1[q]
        zz[j] = c
    _plus_loads(Xf[2], s1, f1, phi, P, X1[2])
    for j in range(s):  # loops without inner loops over droppers (see _plus_loads)
        z = zz[j]
        for i in range(m):
            X1[2, i] += Zs[i, j] * z
    _newmark_end(X4, A4, X1)
    _uplift_into(sup_Phi, X1[0], rs, fl, up)

@_jit
def commit_one(bt_free, btZa, f1, k_d, N0, bound, BmT, uf, bt_el, exact, corr, slack0, force,
               X4, Xf, phi, s1, Zs, Cm, A4, X1, sup_Phi, rs, up, slack):
    """A commit in one call (modal.py, commit of a `_predict_one` prediction): the slack test
    of end forces f1 into slack (slack_test's), and unless that changes the slack set slack0
    (or with `force`) the end state and the steady arms' uplift (commit_step's, every load
    carrying its end force). Returns whether it committed."""
    _slack_test_into(bt_free, btZa, f1, k_d, N0, bound, BmT, uf, bt_el, exact, corr, slack)
    if not force:
        for d in range(slack.size):
            if slack[d] != slack0[d]:
                return False
    commit_step(X4, Xf, phi, s1, f1, Zs, Cm, A4, X1, sup_Phi, rs, f1, up)
    return True

@_jit
def _uplift_into(sup_Phi, u, rs, f, out):
    """out = sup_Phi @ u + rs @ f: the steady arms' uplift."""
    S, m = sup_Phi.shape
    for j in range(S):
        c = 0.0
        for i in range(m):
            c += sup_Phi[j, i] * u[i]
        for p in range(f.size):
            c += rs[j, p] * f[p]
        out[j] = c

@_jit
def uplift(sup_Phi, u, rs, f):
    """The steady arms' uplift sup_Phi @ u + rs @ f."""
    out = np.empty(sup_Phi.shape[0])
    _uplift_into(sup_Phi, u, rs, f, out)
    return out


def warm() -> None:
    """Each kernel once on small arrays of the types modal.py passes (C-contiguous float64
    arrays, int64 indices, a float32 B^T, a read-only bool mask of near loads): numba loads
    the compiled code from its cache (or compiles it) now, while the model is set up, instead
    of at the step where a kernel is first met (a first slack dropper, a first commit)."""
    m, D, S, P, E, W = 8, 3, 2, 1, 3, 9 + 2 * 3
    f64 = np.zeros
    X4, PX, A4 = f64((4, m)), f64((3, m)), f64((3, 4))
    Xf, wv, X1, phi = f64((3, m)), f64((P, 2)), f64((4, m)), f64((P, m))
    f, s1 = f64(P), f64(m)
    free_step(X4, PX, A4, f, phi, s1, 1, phi, Xf, wv)
    elongations(np.zeros((D, m), np.float32), s1, np.zeros(2, np.int64), f64((D, 2)))
    position(f64((m, m)), np.zeros((E, 4), np.int64), f64((E, 4, W)), f64((m, S)),
             np.zeros(P, np.int64), f64((P, 4)))
    idx = np.zeros(1, np.int64)
    near = np.ones((P, P), np.bool_)
    near.setflags(write=False)  # modal.py's near-load masks are read-only (one signature)
    slack_step(f64(1), f64((1, 1)), f64((1, 1)), f64((D, m)), idx, f64(3), X4, Xf,
               f64((1, 1)), f64((P, D)), f64((P, D)), f64((D, 1)), f64(D), f64((D, P)),
               f64((P, P)), near, f64((P, P)), f64(P), wv, 0.0, 0.0)
    slack_test(f64(D), f64((D, P)), f, f64(D), f64(D), f64(D), f64((D, m)), s1, f64(D),
               np.zeros(D, np.bool_), f64(0))
    for sl in (np.zeros(0, np.int64), idx):
        s = sl.size
        predict_one(X4, PX, A4, f, phi, s1, 1, f64((m, m)), np.zeros((E, 4), np.int64),
                    f64((E, 4, W)), f64((m, S)), 0, f64(4), np.zeros((D, m), np.float32),
                    np.zeros(2, np.int64), f64((D, 2)), True, f64(s), f64((s, s)),
                    f64((s, s)), f64((D, m)), sl, f64(3), f64((s, s)), f64((D, s)), 0.0, 0.0,
                    near, phi, f64((1, W)), f64((S, 1)), Xf, wv, f64(D), f64(D), f64(4),
                    f64((D, 1)), f64((s, 2)), f64(D), f64(D))
    commit_step(X4, Xf, phi, s1, f, f64((m, 0)), f64((0, 1 + P)), A4, X1, f64((S, m)),
                f64((S, P)), f, f64(S))
    uplift(f64((S, m)), s1, f64((S, P)), f)
    commit_one(f64(D), f64((D, P)), f, f64(D), f64(D), f64(D), f64((D, m)), s1, f64(D),
               np.zeros(D, np.bool_), f64(0), np.zeros(D, np.bool_), False, X4, Xf, phi, s1,
               f64((m, 0)), f64((0, 1 + P)), A4, X1, f64((S, m)), f64((S, P)), f64(S),
               np.zeros(D, np.bool_))

"""The contact forces of one coupled step: f = P(w_free + G f).

P maps the wire heights at the pantographs' step end to their end-of-step contact forces (trial
steps of the pantographs); w_free + G f is the catenary's predicted end-of-step wire height.
Each P_k falls as its wire rises, so h_k(f) = P_k(w(f)) - f_k is decreasing in f_k: Newton's
method with secant slopes, with each force kept in a bracket [lo_k, hi_k] and bisected when a
step leaves it (the contact switch makes P piecewise linear, where plain Newton can cycle).
Shared by the direct driver and the FMU master.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np


class ContactSolveError(RuntimeError):
    pass


def _converged(r: np.ndarray, answer: np.ndarray, rtol: float) -> bool:
    return np.max(np.abs(r)) <= rtol * max(1.0, float(np.max(np.abs(answer))))


def _bracketed(f, r, step, lo, hi):
    """(f_next, lo, hi): Newton's step f + step with each force kept in its bracket. The
    residual r = P(f) - f falls as f rises, so r > 0 puts f below the root, r <= 0 above; a step
    that leaves the narrowed bracket bisects it instead (or doubles f while there is no upper
    bound)."""
    lo = np.where(r > 0, np.maximum(lo, f), lo)
    hi = np.where(r <= 0, np.minimum(hi, f), hi)
    f_new = f + step
    outside = ~((f_new > lo) & (f_new < hi))
    bisect = np.where(np.isfinite(hi), 0.5 * (lo + hi), np.maximum(2.0 * f, f + np.abs(r)))
    return np.where(outside, bisect, f_new), lo, hi


def solve_contact_forces(trial: Callable[[np.ndarray], np.ndarray], f0: np.ndarray,
                         G: np.ndarray, slope: np.ndarray, rtol: float = 1e-7,
                         max_iterations: int = 40):
    """(f, P(w(f)), slope): the end forces, the pantographs' answer at them (equal to f within
    rtol) and the updated slopes dP/dw. `trial(f)` runs the pantographs' trial steps against
    w_free + G f and returns their end forces; its last call is at the returned f."""
    if f0.size == 1:
        return _solve_one(trial, float(f0[0]), float(G[0, 0]), float(slope[0]), rtol,
                          max_iterations)
    return _solve_many(trial, f0, G, slope, rtol, max_iterations)


def _solve_many(trial, f0, G, slope, rtol, max_iterations):
    P = f0.size
    f = np.maximum(f0, 0.0)
    lo, hi = np.zeros(P), np.full(P, np.inf)
    w_prev = p_prev = None
    slope = slope.copy()
    for _ in range(max_iterations):
        p = trial(f)
        r = p - f
        if _converged(r, p, rtol):
            return f, p, slope
        w = G @ f
        if w_prev is not None:
            dw = w - w_prev
            ok = np.abs(dw) > 1e-15
            slope = np.where(ok, (p - p_prev) / np.where(ok, dw, 1.0), slope)
        w_prev, p_prev = w, p
        step = np.linalg.solve(np.eye(P) - slope[:, None] * G, r)
        f, lo, hi = _bracketed(f, r, step, lo, hi)
    raise ContactSolveError(f"contact forces did not converge in {max_iterations} trial steps "
                            f"(residual {np.max(np.abs(r)):.3e} N)")


def _solve_one(trial, f0: float, G: float, slope: float, rtol: float, max_iterations: int):
    """`solve_contact_forces` for one pantograph in plain floats: the same operations in the
    same order (the same numbers), without the small-array overhead (a few microseconds per
    operation, tens per step)."""
    f = max(f0, 0.0)
    lo, hi = 0.0, math.inf
    w_prev = p_prev = None
    for _ in range(max_iterations):
        p = float(trial(np.array([f]))[0])
        r = p - f
        if abs(r) <= rtol * max(1.0, abs(p)):
            return np.array([f]), np.array([p]), np.array([slope])
        w = G * f
        if w_prev is not None:
            dw = w - w_prev
            if abs(dw) > 1e-15:
                slope = (p - p_prev) / dw
        w_prev, p_prev = w, p
        step = r / (1.0 - slope * G)
        if r > 0:
            lo = max(lo, f)
        else:
            hi = min(hi, f)
        f_new = f + step
        if lo < f_new < hi:
            f = f_new
        else:
            f = 0.5 * (lo + hi) if math.isfinite(hi) else max(2.0 * f, f + abs(r))
    raise ContactSolveError(f"contact forces did not converge in {max_iterations} trial steps "
                            f"(residual {abs(r):.3e} N)")


def solve_interface_forces(evaluate: Callable[[np.ndarray], np.ndarray], f_start: np.ndarray,
                           A: np.ndarray | None, fd_step: float = 1e-2, rtol: float = 1e-7,
                           max_iterations: int = 30):
    """(f, A, evaluations): the end-of-step forces f = F(f) of a general implicit step.

    `evaluate(f)` rolls every FMU back to the step start, steps the catenary with the contact
    forces interpolated from the start force to f and the pantographs with the wire heights it
    answers, and returns the pantographs' end forces F(f); its last call is at the returned f.
    A = dF/df is the interface Jacobian: by finite differences (one evaluation per pantograph,
    `fd_step` N) when None or when the iteration stalls, otherwise carried from the last step and
    updated by Broyden's rule. Newton's step solves (I - A) df = F(f) - f; each force is kept in
    a bracket as in `solve_contact_forces` (F_k falls as f_k rises; the contact switch and slack
    droppers make F piecewise linear)."""
    P = f_start.size
    f = np.maximum(f_start, 0.0)
    lo, hi = np.zeros(P), np.full(P, np.inf)
    calls = 0

    def jacobian(f, F):
        nonlocal calls
        J = np.empty((P, P))
        for k in range(P):
            df = np.zeros(P)
            df[k] = fd_step
            J[:, k] = (evaluate(f + df) - F) / fd_step
            calls += 1
        return J

    F = evaluate(f)
    calls += 1
    fresh = False
    for it in range(max_iterations):
        r = F - f
        if _converged(r, F, rtol):
            return f, A, calls  # the last evaluation was at f (Jacobian columns come before)
        if A is None or (it >= 4 and not fresh):
            A, fresh = jacobian(f, F), True
        step = np.linalg.solve(np.eye(P) - A, r)
        f_next, lo, hi = _bracketed(f, r, step, lo, hi)
        F_next = evaluate(f_next)
        calls += 1
        ds = f_next - f
        if float(ds @ ds) > 0:  # Broyden: A ds = dF
            A = A + np.outer((F_next - F) - A @ ds, ds) / float(ds @ ds)
        f, F = f_next, F_next
    raise ContactSolveError(f"the implicit step did not converge in {max_iterations} "
                            f"iterations (residual {np.max(np.abs(F - f)):.3e} N)")

"""The catenary dynamics in modal coordinates: the fast path of `CatenaryDynamics` (issue 12).

The full model (dynamics.py) integrates M u'' + C u' + K u = F_ext + (slack-dropper terms) with
the generalised-alpha method on every finite-element DOF. Its all-taut part is linear with
Rayleigh damping C = alpha M + beta K, so the mass-normalised eigenmodes Phi of (K, M),
Phi^T M Phi = I, Phi^T K Phi = diag(omega^2), decouple it exactly:

    eta_i'' + (alpha + beta omega_i^2) eta_i' + omega_i^2 eta_i = phi_i^T F_ext + (slack terms)

with u = Phi eta (Facchinetti, Gasparetto & Bruni, Veh. Syst. Dyn. 51(4), 2013, for a
hardware-in-the-loop catenary). The same generalised-alpha step applied mode by mode is the full
model's step written in another basis: with every mode kept the two give the same numbers to
round-off (tests/test_fast_catenary.py checks this). The fast path keeps only the modes below a
cut-off frequency `cutoff_hz` (its one parameter, chosen by convergence: docs/fast_catenary.md),
so a step costs O(modes) vector operations instead of a banded solve of every DOF; the
droppers' elongation test costs O(droppers x modes), which grows with the square of the line
length (docs/fast_catenary.md: not the length-independent cost issue 12 asks for).

Two additions make the truncated basis give the full model's answers (measured, ibid.): the
droppers' static release shapes K^-1 b_d appended to the modes (Rayleigh-Ritz; without them a
slack dropper cannot let the contact wire part from the messenger), and the quasi-static
residual flexibility of the left-out modes for the moving loads (at the load, the droppers and
the steady arms), which makes the static deflection under a pantograph exact.

Dropper slackening stays exact in form: a slack dropper removes N0_d + k_d b_d.u along b_d, in
modal coordinates along bm_d = Phi^T b_d, applied as a low-rank (Woodbury) correction of the
diagonal step matrix, as the full model does with its banded factor. The contact wire's height
and velocity at x are the mode shapes interpolated at x with the elements' cubic Hermite
functions (the full model's own interpolation).

Modes: eigen.py (the line's pencil is banded: every eigenvalue from LAPACK's banded reduction,
each mode below the cut-off by inverse iteration at its eigenvalue; dense LAPACK for small
models, shift-invert Lanczos over slices of the spectrum where the pencil is not banded).
Cached on disk keyed by a hash of K, M, the rows kept and the cut-off (only the mode-shape rows
the model reads: contact-wire DOFs, steady arms, dropper ends); see `cache_dir`.

Same protocol as `CatenaryDynamics` (initialize, predict, commit, refine, step, wire_height,
wire_velocity, support_uplift, get_state / set_state); the state's u, v, a are modal coordinates.
"""

from __future__ import annotations

import bisect
import hashlib
import logging
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from . import modal_kernels
from .eigen import EigenError, eigenmodes
from .cache import PROGRESS_LOGGER, cache_root
from .dynamics import (BandedCholesky, CatenaryDynamics, CatenaryState, DynamicsError,
                       DynamicsOptions, DynamicSetup, Prediction)

log = logging.getLogger(__name__)
# notes for the user on a new line's eigen-analysis (8 s for a seed line, 140 s for a 2.4 km
# one; cache.py)
progress = logging.getLogger(PROGRESS_LOGGER)
PROGRESS_EVERY_S = 5.0  # at most one note per this many seconds

CACHE_VERSION = 3  # bump when what is cached or how it is computed changes (3: eigen.py's
#                   banded solver)
STEP_REACH = 50.0  # decay lengths of S^-1 beyond which one step's compliance is zero (e^-50)
# The droppers' free elongations B^T u_free (their slack test, every step) from a float32 copy
# of B^T: half the bytes of the step's largest pass (1.5 MB at EN 50318), which is what the step
# costs on a machine whose 2 MB L2 it overflows (docs/fast_catenary.md). Its rounding is
# bounded per dropper by BT32_SAFETY (m + 2) 2^-24 sum_j |b_dj u_j| (Higham's bound of a float32
# dot product of length m plus the rounding of both factors to float32, doubled), the sum
# itself bounded by sum_k ||b_d,k|| ||u_k|| over BT32_BLOCKS blocks of modes (Cauchy-Schwarz per
# block: 2-3 times the sum at EN 50318, over the whole vector 400 times); the bound is about
# 0.1-0.9 N, and a dropper whose force lies within it of zero is tested with its float64 row
# instead (_FreeElongations), so every slack decision is the float64 product's.
BT32_SAFETY = 2.0
BT32_BLOCKS = 32


def cache_dir() -> Path | None:
    """Where computed modes are kept: $OCL_COSIM_CACHE/modes, else ~/.cache/ocl-cosim/modes;
    OCL_COSIM_CACHE=off disables the cache."""
    root = cache_root()
    return None if root is None else root / "modes"


def _matrix_digest(h, A: sp.spmatrix) -> None:
    A = sp.csr_matrix(A)
    A.sort_indices()
    for arr in (np.asarray(A.shape), A.indptr, A.indices, A.data):
        h.update(np.ascontiguousarray(arr).tobytes())


@dataclass
class _ModalOperator:
    """What depends on the step length dt, per mode: the diagonal step matrix and the
    coefficients of the predictors and the right-hand side."""

    dt: float
    s_inv: np.ndarray  # 1 / (c_m + c_k omega^2)
    Z: np.ndarray  # S^-1 Bm, (m, D)
    BtZ: np.ndarray  # Bm^T S^-1 Bm, (D, D)
    d_slack: np.ndarray  # (1 - a_f) beta dt^2 k_d: the Woodbury weights
    # S^-1 [- a_m a - C v_c - K u_c] = pu * u + pv * v + pa * a
    pu: np.ndarray
    pv: np.ndarray
    pa: np.ndarray
    s_inv_af: np.ndarray  # a_f S^-1: the start loads
    s_inv_1af: np.ndarray  # (1 - a_f) S^-1: the end loads
    # predictors u_hat = u + uh_v v + uh_a a, v_hat = v + vh_a a
    uh_v: float
    uh_a: float
    vh_a: float
    bt_unit: np.ndarray  # beta dt^2 Bm^T (1 - a_f) S^-1 phi_j for each contact-wire DOF j (C+1, D)
    slack_sets: dict
    A3: np.ndarray  # [u_hat; v_hat; 0] = A3 @ [u; v; a]
    PX: np.ndarray  # (3, m): a0 = sum_k PX[k] X[k] (+ start loads)
    cvec: np.ndarray  # (3, 1): [u; v; a]_end = [u_hat; v_hat; 0] + cvec a_end
    bdt2: float
    gdt: float
    reach_per_c: float  # sqrt(c_k / c_m): the decay length of S^-1 per unit wave speed


@dataclass
class _At:
    """The loads' positions: element, Hermite coefficients, mode shapes there (P, m), static
    heights, residual flexibilities (among the loads, to the droppers, to the steady arms), and
    per step length the unit-load responses of the all-taut step."""

    x: np.ndarray
    e: np.ndarray
    coef: np.ndarray
    phi: np.ndarray
    static: np.ndarray
    R: np.ndarray
    Rb: np.ndarray
    Rs: np.ndarray
    per_dt: dict


class ModalCatenaryDynamics(CatenaryDynamics):
    """`CatenaryDynamics` with the modes of (K, M) below `cutoff_hz` as its coordinates."""
    _KERNELS = "modal"

    def __init__(self, setup: DynamicSetup, options: DynamicsOptions = DynamicsOptions(),
                 cutoff_hz: float = 120.0, use_cache: bool = True):
        super().__init__(setup, options)
        if not (cutoff_hz > 0 and math.isfinite(cutoff_hz)):
            raise DynamicsError(f"cutoff_hz: expected a positive frequency, got {cutoff_hz!r}")
        self.cutoff_hz = float(cutoff_hz)
        n = self.free.size
        # the rows of Phi the model reads: contact-wire element DOFs, steady arms, dropper ends
        rows = [self._cw_red.ravel(), self._support_red, self._b_idx.ravel()]
        rows = np.unique(np.concatenate([r[r >= 0] for r in rows]))
        t0 = time.perf_counter()
        omega2, Phi_rows, source = self._modes(rows, use_cache)
        self.mode_time_s = time.perf_counter() - t0
        self.mode_source = source
        if source == "computed":
            progress.info("catenary: %s modal coordinates (the modes and the droppers' release "
                          "shapes) in %.1f s", f"{omega2.size:,}", self.mode_time_s)
        self.omega2 = omega2
        m = omega2.size
        self.n_modes = m
        # Phi rows addressed by reduced DOF: row n (the extra zero row) stands for a fixed DOF
        where = np.full(n + 1, -1)
        where[rows] = np.arange(rows.size)
        ext = np.vstack([Phi_rows, np.zeros((1, m))])
        where[where < 0] = rows.size
        self._where = where  # reduced DOF (or -1 -> n) -> row of ext
        self._Phi = ext
        self._cw_rows = where[np.where(self._cw_red >= 0, self._cw_red, n)]  # (E, 4)
        self._sup_Phi = ext[where[np.where(self._support_red >= 0, self._support_red, n)]]
        # droppers in modal coordinates: bm_d = Phi^T b_d, kept as (D, m) rows and (m, D)
        b_rows = where[np.where(self._b_idx >= 0, self._b_idx, n)]
        self.BmT = np.ascontiguousarray(np.einsum("dj,djm->dm", self._b_val, ext[b_rows]))
        self.Bm = np.ascontiguousarray(self.BmT.T)
        self.BmT32 = self.BmT.astype(np.float32)  # the slack test's pass (BT32_SAFETY)
        self._bt32_starts = np.unique(np.linspace(0, m, BT32_BLOCKS + 1).astype(int)[:-1])
        self._bt32_bound = ((BT32_SAFETY * (m + 2) * 2.0 ** -24) * self.k_d[:, None]
                            * np.sqrt(np.add.reduceat(self.BmT * self.BmT, self._bt32_starts,
                                                      axis=1)))  # (D, blocks): N per ||u_k||
        self._mops: dict[float, _ModalOperator] = {}
        self._at_cache: dict[bytes, _At] = {}
        self._el_cache: dict[int, tuple] = {}
        self._reset_step_caches()
        # the load wire's wave speed, for the reach of one step's compliance (_unit)
        w = self._s.wires[setup.load_wire]
        tension = float(np.median(np.abs(self._axial[w.name].N)))
        self._wave_speed = math.sqrt(tension / w.mass_per_m)
        t1 = time.perf_counter()
        self._cached_residual_flexibility()
        self.residual_time_s = time.perf_counter() - t1
        self.setup_time_s = time.perf_counter() - t0

    @classmethod
    def from_statics(cls, statics, options: DynamicsOptions = DynamicsOptions(),
                     cutoff_hz: float = 120.0, use_cache: bool = True):
        m = statics.model
        from .catenary import CW
        setup = DynamicSetup(structure=statics.structure, q=statics.q, L0=statics.L0,
                             alpha_per_s=statics.line.damping.alpha_per_s,
                             beta_s=statics.line.damping.beta_s, load_wire=CW, node_x=m.x,
                             support_dofs=m.dof(CW, m.support_index, m.z))
        return cls(setup, options, cutoff_hz=cutoff_hz, use_cache=use_cache)

    # --- modes ---------------------------------------------------------------------------------
    def _modes(self, rows: np.ndarray, use_cache: bool):
        omega2_max = (2 * math.pi * self.cutoff_hz) ** 2
        h = hashlib.sha256()
        h.update(f"ocl-cosim modes v{CACHE_VERSION} cutoff {self.cutoff_hz!r}".encode())
        _matrix_digest(h, self.K)
        _matrix_digest(h, self.M)
        h.update(rows.tobytes())
        key = h.hexdigest()[:32]
        folder = cache_dir() if use_cache else None
        path = folder / f"{key}.npz" if folder is not None else None
        self._cache_path = path
        if path is not None and path.is_file():
            try:
                with np.load(path, allow_pickle=False) as z:
                    if np.array_equal(z["rows"], rows):
                        # each read is an array of its own (no copy: 1.5 s for the 40-span
                        # line's 420 MB)
                        return z["omega2"], z["phi_rows"], f"cache {path}"
            except (OSError, ValueError, KeyError) as exc:
                log.warning("ignoring unreadable mode cache %s (%s)", path, exc)
        t_start = time.perf_counter()
        try:
            omega2, Phi = eigenmodes(self.K, self.M, omega2_max,
                                     report=self._progress_notes(path))
        except EigenError as exc:
            raise DynamicsError(str(exc)) from None
        if time.perf_counter() - t_start >= PROGRESS_EVERY_S:  # a long job: say what is next
            progress.info("catenary: %s modes in %.0f s; now the droppers' %d release shapes",
                          f"{omega2.size:,}", time.perf_counter() - t_start, self.k_d.size)
        omega2, phi_rows = self._augment(omega2, Phi, rows)
        if path is not None:
            try:
                folder.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez(tmp, omega2=omega2, phi_rows=phi_rows, rows=rows)
                os.replace(tmp, path)
            except OSError as exc:  # a read-only or full disk: compute again next time
                log.warning("could not write the mode cache %s (%s)", path, exc)
        return omega2, phi_rows, "computed"

    def _progress_notes(self, path):
        """The eigen-analysis' notes for the user (`progress`): what and why first, then where it
        is at most every PROGRESS_EVERY_S seconds; the eigensolver's callback (`shapes_next`: the
        banded solver has every eigenvalue and goes on to the shapes, always said)."""
        kept = (f"kept in {path.parent} for the next runs" if path is not None else
                "not kept: the mode cache is off")
        progress.info("catenary: computing the line's modes up to %g Hz (%s DOFs), once per "
                      "line and machine, %s", self.cutoff_hz, f"{self.K.shape[0]:,}", kept)
        t0 = time.perf_counter()
        last = [t0]

        def report(omega2: float, count: int, shapes_next: bool = False) -> None:
            now = time.perf_counter()
            if shapes_next:  # the end of a first phase that has no progress of its own
                last[0] = now
                progress.info("catenary: %s modes below %g Hz (their frequencies in %.0f s); "
                              "now their shapes", f"{count:,}", self.cutoff_hz, now - t0)
                return
            if now - last[0] >= PROGRESS_EVERY_S:
                last[0] = now
                hz = math.sqrt(max(omega2, 0.0)) / (2 * math.pi)
                progress.info("catenary: modes up to %.1f of %g Hz: %d, %.0f s", hz,
                              self.cutoff_hz, count, now - t0)
        return report

    def _cached_residual_flexibility(self) -> None:
        """The residual flexibility, read from beside the cached modes when there (it follows
        from K and the modes, so the modes' key is its key), else computed and stored."""
        path = self._cache_path
        rpath = path.with_name(path.stem + ".residual.npz") if path is not None else None
        if rpath is not None and rpath.is_file():
            try:
                with np.load(rpath, allow_pickle=False) as z:
                    R_el, Rb, Rs = z["R_el"], z["Rb"], z["Rs"]
                if R_el.shape == (self._cw_red.shape[0], 4, 4) and Rb.shape[1] == self.k_d.size:
                    self._residual_flexibility(compute=False)
                    self._R_el, self._Rb, self._Rs = R_el, Rb, Rs
                    return
            except (OSError, ValueError, KeyError) as exc:
                log.warning("ignoring unreadable residual cache %s (%s)", rpath, exc)
        self._residual_flexibility()
        if rpath is not None:
            try:
                tmp = rpath.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez(tmp, R_el=self._R_el, Rb=self._Rb, Rs=self._Rs)
                os.replace(tmp, rpath)
            except OSError as exc:
                log.warning("could not write the residual cache %s (%s)", rpath, exc)

    def _residual_flexibility(self, compute: bool = True) -> None:
        """The static correction of the truncated modes for the moving loads (Dickens & al.'s
        modal truncation augmentation in its quasi-static form): the modes left out respond to a
        load far below their frequencies, i.e. statically, with the residual flexibility
        R = K^-1 - Phi diag(omega^-2) Phi^T. Kept for loads on the contact wire, read at the
        same element (the wire under a load), at the dropper elongations and at the steady
        arms; R is local (it is made of short waves), so loads in different elements do not see
        each other's residual (docs/fast_catenary.md measures how small that is)."""
        n = self.free.size
        cw = np.unique(self._cw_red[self._cw_red >= 0])  # contact-wire DOFs loads act on
        cpos = np.full(n + 1, cw.size)  # reduced DOF -> position in cw (fixed -> the zero row)
        cpos[cw] = np.arange(cw.size)
        E = self._cw_red.shape[0]
        el_cols = cpos[np.where(self._cw_red >= 0, self._cw_red, n)]  # (E, 4) column positions
        self._el_cols = el_cols
        self._P_cw = self._Phi[self._where[np.concatenate([cw, [n]])]]  # (C + 1, m), row C: 0
        if not compute:  # only the index tables (the flexibilities come from the cache)
            return
        R_el = np.zeros((E, 4, 4))
        Rb = np.zeros((cw.size + 1, self.k_d.size))
        Rs = np.zeros((cw.size + 1, self._support_red.size))
        lu = BandedCholesky(self.K)
        cw_red = self._cw_red
        el_cols = cpos[np.where(cw_red >= 0, cw_red, n)]  # (E, 4) column positions
        sup = np.where(self._support_red >= 0, self._support_red, 0)
        sup_ok = self._support_red >= 0
        chunk = 512
        for c0 in range(0, cw.size, chunk):
            cols = cw[c0:c0 + chunk]
            rhs = np.zeros((n, cols.size), order="F")
            rhs[cols, np.arange(cols.size)] = 1.0
            X = lu.solve(rhs)  # K^-1 columns at these contact-wire DOFs
            X = np.vstack([X, np.zeros((1, cols.size))])  # row n: a fixed DOF
            Rb[c0:c0 + cols.size] = np.einsum("dk,dkj->jd", self._b_val,
                                              X[np.where(self._b_idx >= 0, self._b_idx, n)])
            Rs[c0:c0 + cols.size] = (X[sup] * sup_ok[:, None]).T
            for b in range(4):  # element blocks whose column b falls in this chunk
                j = el_cols[:, b]
                hit = (j >= c0) & (j < c0 + cols.size)
                rows = np.where(cw_red[hit] >= 0, cw_red[hit], n)  # (h, 4)
                R_el[hit, :, b] = X[rows, (j[hit] - c0)[:, None]]
        # minus what the kept modes already give statically
        inv = 1.0 / self.omega2
        P_cw = self._Phi[self._where[np.concatenate([cw, [n]])]]  # (C + 1, m)
        P_el = self._Phi[self._cw_rows]  # (E, 4, m)
        R_el -= np.einsum("eam,ebm->eab", P_el * inv, P_el)
        Rb -= (P_cw * inv) @ self.Bm
        Rs -= (P_cw * inv) @ self._sup_Phi.T
        Rb[-1] = 0.0
        Rs[-1] = 0.0
        self._R_el, self._Rb, self._Rs, self._el_cols = R_el, Rb, Rs, el_cols
        self._P_cw = P_cw  # mode shapes at the contact-wire DOFs (row C: a fixed DOF, zeros)

    def _residual_at(self, x):
        """At load points x: (R (P, P) among them, dropper elongations per unit load (D, P),
        steady-arm uplift per unit load (S, P))."""
        at = self._at(x)
        return at.R, at.Rb, at.Rs

    def _element(self, k: int):
        """Contiguous copies of one contact-wire element's rows (mode shapes (4, m), residual
        to the droppers (4, D) and steady arms (4, S), its residual block (4, 4)), kept for the
        last few elements: a load stays on an element for many steps."""
        hit = self._el_cache.get(k)
        if hit is None:
            cols = self._el_cols[k]
            hit = (np.ascontiguousarray(self._Phi[self._cw_rows[k]]),
                   np.ascontiguousarray(self._Rb[cols]), np.ascontiguousarray(self._Rs[cols]),
                   self._R_el[k])
            if len(self._el_cache) > 16:
                self._el_cache.clear()
            self._el_cache[k] = hit
        return hit

    def _at(self, x) -> "_At":
        """Everything that depends on the load positions only, cached for the last few."""
        x = np.atleast_1d(np.asarray(x, float))
        key = x.tobytes()
        hit = self._at_cache.get(key)
        if hit is not None:
            return hit
        e, coef = self._locate_uncached(x)
        blocks = [self._element(k) for k in e.tolist()]
        phi = np.stack([c @ blk[0] for c, blk in zip(coef, blocks)])  # (P, m)
        static = (coef * self.setup.q[self._cw_full[e]]).sum(axis=1)
        Rc = np.stack([blk[3] @ c for c, blk in zip(coef, blocks)])  # (P, 4): R_e coef
        R = (coef @ Rc.T) * (e[:, None] == e[None, :])  # loads in one element only
        Rb = np.stack([c @ blk[1] for c, blk in zip(coef, blocks)], axis=1)  # (D, P)
        Rs = np.stack([c @ blk[2] for c, blk in zip(coef, blocks)], axis=1)  # (S, P)
        out = _At(x=x.copy(), e=e, coef=coef, phi=phi, static=static, R=R, Rb=Rb, Rs=Rs, per_dt={})
        if len(self._at_cache) > 8:
            self._at_cache.clear()
        self._at_cache[key] = out
        return out

    def _augment(self, omega2, Phi, rows):
        """The modes plus the droppers' static release shapes (modal truncation augmentation):
        a slack dropper lets the contact wire move apart from the messenger, a local shape the
        taut modes below the cut-off cannot make (in them every dropper is a nearly rigid link).
        The static responses K^-1 b_d to each dropper's force pair, made M-orthogonal to the
        modes (then also K-orthogonal, the modes being exact), are diagonalised among
        themselves (Rayleigh-Ritz): D more coordinates that keep the system diagonal, and a
        dropper's release is represented exactly in statics. Returns the eigenvalues and the
        rows `rows` of all the shapes, in ascending order (only those rows are made: the whole
        (n, m + D) array's concatenation and reordering cost 0.7 s on the seed line)."""
        D = self.k_d.size
        if D == 0 or omega2.size >= self.free.size:
            return omega2, np.ascontiguousarray(Phi[rows])
        Psi = BandedCholesky(self.K).solve(np.asfortranarray(self.B.toarray()))
        Psi -= Phi @ (Phi.T @ (self.M @ Psi))
        Psi -= Phi @ (Phi.T @ (self.M @ Psi))  # twice: orthogonal to round-off
        Kp = Psi.T @ (self.K @ Psi)
        Mp = Psi.T @ (self.M @ Psi)
        w, X = scipy.linalg.eigh(0.5 * (Kp + Kp.T), 0.5 * (Mp + Mp.T))
        m = omega2.size
        # the rows of the (n, m) F-ordered modes gathered column-wise, then one transposing
        # copy (4x faster than Phi[rows] and a concatenation)
        shapes = np.empty((m + D, rows.size))
        np.take(Phi.T, rows, axis=1, out=shapes[:m])
        shapes[m:] = (Psi[rows] @ X).T
        phi_rows = np.ascontiguousarray(shapes.T)
        omega2 = np.concatenate([omega2, w])
        order = np.argsort(omega2, kind="stable")
        if np.array_equal(order, np.arange(order.size)):  # the rule: M-orthogonal to the modes,
            return omega2, phi_rows  # the release shapes lie above them (Courant-Fischer)
        return omega2[order], np.ascontiguousarray(phi_rows[:, order])

    # --- set-up --------------------------------------------------------------------------------
    @property
    def n_dofs(self) -> int:
        """Size of the state vectors (the number of modes)."""
        return self.omega2.size

    @property
    def n_fe_dofs(self) -> int:
        return self.free.size

    def operator(self, dt: float) -> _ModalOperator:
        key = round(dt, 15)
        op = self._mops.get(key)
        if op is None:
            am, af, g, b = self.am, self.af, self.gamma, self.nb
            w2 = self.omega2
            c = self.alpha + self.beta * w2  # modal damping (Rayleigh)
            s_inv = 1.0 / ((1 - am) + (1 - af) * g * dt * c + (1 - af) * b * dt * dt * w2)
            Z = self.Bm * s_inv[:, None]
            # -a_m a - c v_c - w2 u_c with u_c = u + (1-af) dt v + (1-af) dt^2 (1/2 - b) a,
            # v_c = v + (1-af) dt (1-g) a
            pu = -w2 * s_inv
            pv = -(c + w2 * (1 - af) * dt) * s_inv
            pa = -(am + c * (1 - af) * dt * (1 - g) + w2 * (1 - af) * dt * dt * (0.5 - b)) * s_inv
            op = _ModalOperator(dt=dt, s_inv=s_inv, Z=Z, BtZ=self.BmT @ Z,
                                d_slack=(1 - af) * b * dt * dt * self.k_d, pu=pu, pv=pv, pa=pa,
                                s_inv_af=af * s_inv, s_inv_1af=(1 - af) * s_inv,
                                uh_v=dt, uh_a=dt * dt * (0.5 - b), vh_a=dt * (1 - g),
                                bt_unit=self._P_cw @ (Z * ((1 - af) * b * dt * dt)),
                                slack_sets={},
                                A3=np.array([[1.0, dt, dt * dt * (0.5 - b)],
                                             [0.0, 1.0, dt * (1 - g)], [0.0, 0.0, 0.0]]),
                                PX=np.stack([pu, pv, pa]),
                                cvec=np.array([[b * dt * dt], [g * dt], [1.0]]),
                                bdt2=b * dt * dt, gdt=g * dt,
                                reach_per_c=math.sqrt(
                                    (1 - af) * (g * dt * self.beta + b * dt * dt)
                                    / ((1 - am) + (1 - af) * g * dt * self.alpha)))
            self._mops[key] = op
        return op

    def _phi_at(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(phi (P, m): the mode shapes' contact-wire heights at x, static heights (P,))."""
        at = self._at(x)
        return at.phi, at.static

    def load_vector(self, x, f) -> np.ndarray:
        """Vertical point forces f at x on the contact wire as modal forces Phi^T F."""
        phi, _ = self._phi_at(x)
        return np.asarray(f, float) @ phi

    # --- droppers in modal coordinates (used by the inherited Woodbury helpers) ----------------
    def _bt(self, y: np.ndarray, idx=None) -> np.ndarray:
        B = self.BmT if idx is None else self.BmT[idx]
        return B @ y

    def _b(self, idx, weights: np.ndarray) -> np.ndarray:
        return self.Bm[:, idx] @ weights

    # --- state ---------------------------------------------------------------------------------
    def initialize(self, x=(), f=()) -> None:
        """Static equilibrium of the modal model under forces f at x, droppers slackened where
        the load compresses them (the same active-set iteration as the full model)."""
        m = self.n_dofs
        x = np.atleast_1d(np.asarray(x, float))
        f = np.atleast_1d(np.asarray(f, float))
        F = self.load_vector(x, f) if x.size else np.zeros(m)
        res = self._residual_at(x)[1] @ f if x.size else 0.0  # residual dropper elongations
        inv = 1.0 / self.omega2
        Zk = self.Bm * inv[:, None]
        BtZ = self.BmT @ Zk
        slack = np.zeros(self.k_d.size, bool)
        for _ in range(self.options.max_active_set_iterations):
            idx = np.nonzero(slack)[0]
            y = inv * (F + self._b(idx, self.N0[idx]))
            u = self._woodbury(y, Zk, BtZ, self.k_d, slack)
            new = self.N0 + self.k_d * (self._bt(u) + res) < 0.0
            if np.array_equal(new, slack):
                break
            slack = new
        zeros = np.zeros(m)
        self._state = CatenaryState(time=0.0, u=u, v=zeros.copy(), a=zeros.copy(), slack=slack,
                                    load_x=x.copy(), load_f=f.copy())
        self._last = (x, f)
        self._base = None
        self._fbase = self._rs_last = self._t1 = self._one_free = self._one_phi = None
        self.prepare_step(self.options.time_step_s)

    def prepare_step(self, dt: float) -> None:
        """As `CatenaryDynamics.prepare_step`: the modal operator and the step tables of dt
        (0.14 s at EN 50318)."""
        self._step_tables(dt)

    def _next_state(self, st, dt, u1, v1, a1, slack, x1, f1) -> CatenaryState:
        return CatenaryState(time=st.time + dt, u=u1, v=v1, a=a1, slack=slack, load_x=x1,
                             load_f=f1)

    # --- outputs -------------------------------------------------------------------------------
    def wire_height(self, x) -> np.ndarray:
        """Contact-wire height at x: modes, plus the static correction of the loads of the last
        step where x lies in a loaded element."""
        st = self._require()
        x = np.atleast_1d(np.asarray(x, float))
        phi, static = self._phi_at(x)
        out = static + phi @ st.u
        if st.load_x.size and np.any(st.load_f):
            e, coef = self._locate(x)
            el, cl = self._locate(st.load_x)
            same = e[:, None] == el[None, :]
            if same.any():
                R = np.einsum("pa,pab,qb->pq", coef, self._R_el[e], cl) * same
                out = out + R @ st.load_f
        return out

    def wire_velocity(self, x) -> np.ndarray:
        """Vertical velocity of the contact wire at x: the modes' (the static correction's rate
        is left out: it does not enter the pantograph's force, seed Eq. 11 has no contact
        damping)."""
        phi, _ = self._phi_at(x)
        return phi @ self._require().v

    def dropper_forces(self) -> np.ndarray:
        st = self._require()
        bt = self._bt(st.u)
        if st.load_x.size:
            bt = bt + self._residual_at(st.load_x)[1] @ st.load_f
        return np.where(st.slack, 0.0, self.N0 + self.k_d * bt)

    def support_uplift(self) -> np.ndarray:
        st = self._require()
        if self._uplift_at is not None and self._uplift_at[0] is st:  # made by the commit
            return self._uplift_at[1].copy()
        if not (st.load_x.size and any(st.load_f.tolist())):
            return self._sup_Phi @ st.u
        rs = self._uplift_residual(st.load_x)
        if self.use_kernels:
            return modal_kernels.uplift(self._sup_Phi, st.u, rs, st.load_f)
        return self._sup_Phi @ st.u + _times(rs, st.load_f)

    def _uplift_residual(self, x) -> np.ndarray:
        """(S, P): the steady arms' residual uplift per unit load at x (the last positions'
        kept: the step's own, see `_position`)."""
        hit = self._rs_last
        key = x.tobytes()
        if hit is not None and hit[0] == key:
            return hit[1]
        e, coef = self._locate(x)
        rs = self._rs_of(e.tolist(), coef)
        self._rs_last = (key, rs)
        return rs

    def _rs_of(self, e: list, coef: np.ndarray) -> np.ndarray:
        """(S, P): the steady arms' residual uplift per unit load at elements e, Hermite
        coefficients coef (P, 4); one function for the step and the state's outputs (the same
        numbers whichever computed them)."""
        if len(e) == 1:
            return (coef @ self._rs_element(e[0])).T
        rs = np.empty((self._sup_Phi.shape[0], len(e)))
        for p, k in enumerate(e):
            rs[:, p] = coef[p] @ self._rs_element(k)
        return rs

    def _rs_element(self, k: int) -> np.ndarray:
        hit = self._rs_el.get(k)
        if hit is None:
            if len(self._rs_el) > 64:
                self._rs_el.clear()
            hit = self._rs_el[k] = np.ascontiguousarray(self._Rs[self._el_cols[k]])
        return hit

    # --- stepping ------------------------------------------------------------------------------
    # One step is a few numpy calls on preallocated arrays, or six compiled kernels where numba
    # is installed (modal_kernels.py: the position tables, the free step, the droppers' float32
    # elongations, the slack correction, the slack test, the commit with the steady arms'
    # uplift; docs/fast_catenary.md, "Cost"): the state is one (4, m)
    # array [u; v; a; scratch], so that the free end state and the committed end state are one
    # small matrix product each ([u_free; v_free; a_free] = A4 @ [u; v; a; a_free]); what
    # depends on a load's position is its element's mode-shape rows (a view) and one product
    # with a small per-element table made once per step length (static height, residual
    # flexibility, unit-load responses of the droppers); the slack droppers' Woodbury
    # correction is worked out among the slack droppers (s x s) and applied to the state once,
    # at the commit. The algorithm is the one before (modal_reference.py;
    # tests/test_modal_step.py: the same numbers to round-off). One load that carries its
    # force (a pantograph, every driver's one-pantograph run) takes one kernel call per
    # prediction and one per commit (_predict_one, _commit_one: predict_one and commit_one run
    # the same jitted helpers in turn): the Python between separate kernels, and the
    # `_Position` of each new position, cost more than the kernels' own work once the other
    # layers of a coupled step have evicted the caches (docs/fast_catenary.md, "Session 12").

    def _reset_step_caches(self) -> None:
        self._tables: dict[float, _StepTables] = {}  # per step length (_step_tables)
        self._tables_by_op: dict[int, _StepTables] = {}
        self._all_loaded: dict[int, np.ndarray] = {}
        self._rs_el: dict[int, np.ndarray] = {}
        self._no_slack = np.zeros(self.k_d.size, bool).tobytes()
        self._fbase = self._buf = self._rs_last = self._t1 = None
        # the compiled kernels where they are switched on (modal_kernels.py), else numpy calls
        self.use_kernels = modal_kernels.enabled()
        self._scratch = np.empty(self.n_dofs)  # _free_step's
        self._no_cm = np.zeros((0, 1))
        self._no_zs = np.zeros((self.n_dofs, 0))  # the compiled commit's Zs without slack
        self._no_corr = np.zeros(0)
        self._uplift_at = None  # (state, the steady arms' uplift there) made by a compiled commit
        self._el_row0 = None  # _step_tables
        # _predict_one's: (state, inputs, the free step's arrays) of the last prediction, and
        # (position bytes, mode shapes) of the last committed load (the next start load's)
        self._one_free = self._one_phi = None
        D = self.k_d.size
        self._one_ops = (np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0, np.int64),
                         np.zeros((0, 0)), np.zeros((D, 0)))  # no slack dropper

    def predict(self, dt: float, x1, f0, x0=None, loaded=None) -> Prediction:
        """As `CatenaryDynamics.predict`."""
        st = self._state
        if st is None or not (dt > 0 and math.isfinite(dt)):
            self._step_inputs(dt, x1, f0, x0)  # raises the checks' own message
        x1, f0 = _vec(x1), _vec(f0)
        x0 = self._last[0] if x0 is None else _vec(x0)
        if x0.shape != x1.shape:
            x0 = x1
        tab = self._tables.get(dt)
        if tab is None:
            tab = self._step_tables(dt)
        P = x1.size
        if P == 1 and self.use_kernels and (loaded is None or loaded[0]):
            return self._predict_one(st, tab, dt, x1, f0, x0)
        if loaded is None:
            loaded = self._all_loaded.get(P)
            if loaded is None:
                loaded = self._all_loaded[P] = np.ones(P, bool)
        else:
            loaded = np.asarray(loaded, bool)
        Xf, elong, pos, wv = self._free_step(st, tab, x0, x1, f0, loaded)
        bt_free = elong.bt
        if st.slack.tobytes() == self._no_slack:
            return Prediction(dt=dt, x1=x1, w_free=pos.static + wv[:, 0], v_free=wv[:, 1],
                              G=pos.G0, H=pos.H0,
                              _parts=(st, Xf, pos, None, tab, x1, bt_free, pos.btZa0, elong,
                                      None))
        # slack droppers (Woodbury, in the space of the s slack droppers): their removed forces
        # and stiffness give the correction Z_s (zc0 + corr1 f1) of the end acceleration;
        # zc0 is affine in [u; v; a; a0], corr1 in the unit end loads
        sl = self._slack_set(tab, st.slack)
        X4 = self._stacked4(st)
        if self.use_kernels:
            w_free, v_free, G, H, corr, btZa, Cm = modal_kernels.slack_step(
                sl.h0, sl.K1, sl.W, self.BmT, sl.idx, tab.cu, X4, Xf, sl.W1, pos.pz, pos.pzl,
                sl.bBtZs, bt_free, pos.btZa0, pos.phiZa0, pos.near, pos.Rl, pos.static, wv,
                tab.bdt2, tab.gdt)
            return Prediction(dt=dt, x1=x1, w_free=w_free, v_free=v_free, G=G, H=H,
                              _parts=(st, Xf, pos, (sl, Cm), tab, x1, bt_free + corr, btZa,
                                      elong, corr))
        if sl.Q is None:
            self._slack_set_numpy(tab, sl)
        X4[3] = Xf[2]
        zc0 = sl.h0 + sl.Q @ X4.ravel()
        Cm = np.empty((zc0.size, 1 + P))
        Cm[:, 0] = zc0
        np.matmul(sl.W1, pos.pzl[:, sl.idx].T, out=Cm[:, 1:])
        pzs = pos.pz[:, sl.idx]  # (P, s): phi S^-1 b_s at the loads
        PC = pzs @ Cm
        BC = sl.bBtZs @ Cm
        if P == 1:  # the (1, 1) arrays from floats: the same operations, a few us less
            pc0, pc1 = PC[0].tolist()
            z = pos.phiZa0[0, 0] + pc1
            w, v, g, h = np.array([pos.static[0] + wv[0, 0] + tab.bdt2 * pc0,
                                   wv[0, 1] + tab.gdt * pc0, tab.bdt2 * z + pos.Rl[0, 0],
                                   tab.gdt * z]).reshape(4, 1)
            return Prediction(dt=dt, x1=x1, w_free=w, v_free=v, G=g.reshape(1, 1),
                              H=h.reshape(1, 1),
                              _parts=(st, Xf, pos, (sl, Cm), tab, x1, bt_free + BC[:, 0],
                                      pos.btZa0 + BC[:, 1:], elong, BC[:, 0]))
        phiZa = pos.phiZa0 + PC[:, 1:] * pos.near
        return Prediction(dt=dt, x1=x1, w_free=pos.static + wv[:, 0] + tab.bdt2 * PC[:, 0],
                          v_free=wv[:, 1] + tab.gdt * PC[:, 0], G=tab.bdt2 * phiZa + pos.Rl,
                          H=tab.gdt * phiZa,
                          _parts=(st, Xf, pos, (sl, Cm), tab, x1, bt_free + BC[:, 0],
                                  pos.btZa0 + BC[:, 1:], elong, BC[:, 0]))

    def commit(self, pred: Prediction, f1, force: bool = False) -> bool:
        """As `CatenaryDynamics.commit` (one slack test instead of two)."""
        st, Xf, pos, fix, tab, x1 = pred._parts[:6]
        if st is not self._state:
            raise DynamicsError("commit() of a prediction made from another state")
        f1 = _vec(f1)
        if type(pos) is _OneAt:
            return self._commit_one(pred, f1, force)
        slack = self._slack_after(pred, f1)
        changed = slack.tobytes() != st.slack.tobytes()
        if not force and changed:
            self._state = replace(st, slack=slack)
            return False
        X4 = self._stacked4(st)
        X1 = np.empty_like(X4)
        f1e = f1 if pos.all_loaded else f1 * pos.loaded  # the loads that carry an end force
        up = None
        if self.use_kernels:
            Zs, Cm = self._slack_columns(tab, fix)
            up = np.empty(self._sup_Phi.shape[0])
            modal_kernels.commit_step(X4, Xf, pos.phi, tab.op.s_inv_1af, f1e, Zs, Cm, tab.A4,
                                      X1, self._sup_Phi, pos.rs, f1, up)
            t1 = None
        else:
            a1 = X4[3]  # the state's scratch row: [u; v; a; a1] -> A4 -> the end state
            t1 = _times_rows(f1e, pos.phis)  # (1 - a_f) S^-1 phi^T f1
            np.add(Xf[2], t1, out=a1)
            if fix is not None:
                sl, Cm = fix
                a1 += _times(sl.Zs, Cm[:, 0] + Cm[:, 1:] @ f1)
            np.matmul(tab.A4, X4, out=X1[:3])
        self._committed(st, pred.dt, X1, slack, x1, f1, pos, up)
        self._t1 = None if t1 is None else (pos, f1.tobytes(), t1)  # next step's start loads
        return True

    def _committed(self, st, dt, X1, slack, x1, f1, pos, up) -> None:
        """The state a commit ends in, X1[:3] = [u1; v1; a1] with this slack set, and what the
        next steps read of it: its stacked block, the load's position (the uplift's residual
        and the next start load's mode shapes) and the steady arms' uplift (None: not made)."""
        u1, v1, a1 = X1[0], X1[1], X1[2]
        self._state = self._next_state(st, dt, u1, v1, a1, slack, x1, f1)
        self._buf = (u1, v1, a1, X1)
        self._rs_last = (pos.key, pos.rs)
        self._one_phi = (pos.key, pos.phi)  # the next step's start load (_predict_one)
        self._last = (x1, f1)
        self._uplift_at = None if up is None else (self._state, up)

    def _slack_columns(self, tab, fix) -> tuple[np.ndarray, np.ndarray]:
        """(Z_s, Cm) of a prediction's slack correction for the compiled commit: S^-1 b_s of
        its slack droppers (m, s) contiguous, made once per slack set, and [zc0, corr1]; empty
        without slack droppers."""
        if fix is None:
            return self._no_zs, self._no_cm
        sl, Cm = fix
        if sl.Zs is None:
            sl.Zs = np.ascontiguousarray(tab.op.Z[:, sl.idx])
        return sl.Zs, Cm

    def _commit_one(self, pred: Prediction, f1: np.ndarray, force: bool) -> bool:
        """`commit` of a `_predict_one` prediction: its slack test and (unless that changes
        the slack set) the end state with the steady arms' uplift in one kernel call
        (commit_one: the numbers of slack_test and commit_step)."""
        st, Xf, at, fix, tab, x1, bt_free, btZa, elong, corr = pred._parts
        Zs, Cm = self._slack_columns(tab, fix)
        X4 = self._stacked4(st)
        X1 = np.empty_like(X4)
        up = np.empty(self._sup_Phi.shape[0])
        slack = np.empty(st.slack.size, bool)
        if not modal_kernels.commit_one(
                bt_free, btZa, f1, self.k_d, self.N0, elong.bound, self.BmT, elong.uf, elong.bt,
                elong.exact_rows(), self._no_corr if corr is None else corr, st.slack, force,
                X4, Xf, at.phi, tab.op.s_inv_1af, Zs, Cm, tab.A4, X1, self._sup_Phi, at.rs, up,
                slack):
            self._state = replace(st, slack=slack)
            return False
        self._committed(st, pred.dt, X1, slack, x1, f1, at, up)
        self._t1 = None
        return True

    def refine(self, pred: Prediction, f1) -> bool:
        """As `CatenaryDynamics.refine`."""
        st = pred._parts[0]
        f1 = _vec(f1)
        slack = self._slack_after(pred, f1)
        if slack.tobytes() == st.slack.tobytes():
            return True
        self._state = replace(st, slack=slack)
        return False

    def _slack_after(self, pred: Prediction, f1: np.ndarray) -> np.ndarray:
        """Which droppers a step with end forces f1 leaves slack: N0 + k (b^T u_free + the
        slack correction + B^T Z_a f1) < 0, with b^T u_free from the float32 pass and, for the
        droppers whose force lies within that pass's rounding bound of zero, from their float64
        rows (BT32_SAFETY): the decisions of the float64 product."""
        bt_free, btZa, elong, corr = pred._parts[6:10]
        if self.use_kernels:
            return modal_kernels.slack_test(bt_free, btZa, f1, self.k_d, self.N0, elong.bound,
                                            self.BmT, elong.uf, elong.bt, elong.exact_rows(),
                                            self._no_corr if corr is None else corr)
        e = _times(btZa, f1)
        e += bt_free
        e *= self.k_d
        e += self.N0
        near = np.abs(e) <= elong.bound
        if np.count_nonzero(near):
            idx = np.flatnonzero(near)
            elong.make_exact(self.BmT, idx)
            if bt_free is not elong.bt:  # this prediction's own: the exact rows plus its part
                bt_free[idx] = elong.bt[idx] + corr[idx]
            e[idx] = (btZa[idx] @ f1 + bt_free[idx]) * self.k_d[idx] + self.N0[idx]
        return e < 0.0

    def _stacked4(self, st) -> np.ndarray:
        """The state as one (4, m) array [u; v; a; scratch] (the array itself when the state was
        made by commit, else a new one)."""
        b = self._buf
        if b is not None and b[0] is st.u and b[1] is st.v and b[2] is st.a:
            return b[3]
        X4 = np.empty((4, self.n_dofs))
        X4[0], X4[1], X4[2] = st.u, st.v, st.a
        self._buf = (st.u, st.v, st.a, X4)
        return X4

    def _free_step(self, st, tab, x0, x1, f0, loaded):
        """The slack-independent part of a step (cached for the active-set iterations): the
        all-taut free end state Xf = [u_free; v_free; a0] (no end load), the droppers'
        elongations there, the end positions' tables and the loads' heights and velocities
        there (P, 2)."""
        key = (tab.dt, x0.tobytes(), x1.tobytes(), f0.tobytes(), loaded.tobytes())
        cached = self._fbase
        if cached is not None and cached[1] == key:
            c = cached[0]
            if c is st or (c.u is st.u and c.v is st.v and c.a is st.a) or (
                    np.array_equal(c.u, st.u) and np.array_equal(c.v, st.v)
                    and np.array_equal(c.a, st.a)):
                return cached[2]
        X4 = self._stacked4(st)
        start = self.af != 0.0 and any(f0.tolist())
        pos = self._position(tab, x1, loaded)
        if self.use_kernels:
            phi0 = self._position(tab, x0, loaded).phi if start else pos.phi
            Xf = np.empty((3, self.n_dofs))
            wv = np.empty((x1.size, 2))
            modal_kernels.free_step(X4, tab.op.PX, tab.A4, f0, phi0, tab.op.s_inv_af,
                                    x0.size if start else 0, pos.phi, Xf, wv)
        else:
            a0 = X4[3]  # PX . [u; v; a], term by term (einsum: the same sums, 3x the time)
            PX, tmp = tab.op.PX, self._scratch
            np.multiply(PX[0], X4[0], out=a0)
            np.multiply(PX[1], X4[1], out=tmp)
            a0 += tmp
            np.multiply(PX[2], X4[2], out=tmp)
            a0 += tmp
            if start:
                pos0 = self._position(tab, x0, loaded)
                t1 = self._t1  # the last commit's (1 - a_f) S^-1 phi^T f1: the same if a_f = 1/2
                if tab.same_af and t1 is not None and t1[0] is pos0 and pos0.all_loaded and (
                        t1[1] == f0.tobytes()):
                    a0 += t1[2]
                elif tab.same_af:
                    a0 += _times_rows(f0, pos0.phis)
                else:
                    a0 += f0 @ (pos0.phi * tab.op.s_inv_af)
            Xf = tab.A4 @ X4
            wv = pos.phi @ Xf[:2].T
        out = (Xf, self._free_elongations(Xf[0]), pos, wv)
        self._fbase = (st, key, out)
        return out

    def _predict_one(self, st, tab, dt, x1, f0, x0) -> Prediction:
        """`predict` of one loaded load with the kernels: one kernel call (predict_one: the
        numbers of position, free_step, elongations and slack_step), the free step kept for the
        active-set iterations' next prediction (another slack set, the same inputs)."""
        key = (dt, x0.tobytes(), x1.tobytes(), f0.tobytes())
        start = self.af != 0.0 and f0[0] != 0.0  # the start load's a_f S^-1 phi0^T f0
        fb = self._one_free
        if fb is not None and fb[1] == key and (fb[0] is st or (
                fb[0].u is st.u and fb[0].v is st.v and fb[0].a is st.a)):
            at, Xf, elong, wv, sm, k, coef = fb[2]
            free, phi0 = False, at.phi  # (phi0 is not read without the free step)
        else:
            k, c = self._hermite(float(x1[0]))
            coef = np.array(c)
            m, D = self.n_dofs, self.k_d.size
            phi, rs = np.empty((1, m)), np.empty((self._Rs.shape[1], 1))
            Xf, wv, sm = np.empty((3, m)), np.empty((1, 2)), np.empty((1, tab.small.shape[2]))
            elong = _FreeElongations(np.empty(D), Xf[0], np.empty(D))
            at = _OneAt(phi, rs, x1.tobytes())
            free, phi0 = True, phi
            if start:
                last = self._one_phi
                phi0 = (last[1] if last is not None and last[0] == key[1] else
                        self._position(tab, x0, _LOADED_1).phi)
            self._one_free = (st, key, (at, Xf, elong, wv, sm, k, coef))
        D = self.k_d.size
        res, btZa = np.empty((4, 1)), np.empty((D, 1))
        if st.slack.tobytes() == self._no_slack:
            sl, o, Cm, corr, bt_free = None, self._one_ops, self._no_cm, self._no_corr, elong.bt
        else:
            sl = self._slack_set(tab, st.slack)
            o = (sl.h0, sl.K1, sl.W, sl.idx, sl.W1, sl.bBtZs)
            Cm, corr, bt_free = np.empty((sl.idx.size, 2)), np.empty(D), np.empty(D)
        modal_kernels.predict_one(
            self._stacked4(st), tab.op.PX, tab.A4, f0, phi0, tab.op.s_inv_af,
            1 if start else 0, self._P_cw, self._el_cols, tab.small, self._Rs, k, coef,
            self.BmT32, self._bt32_starts, self._bt32_bound, free, o[0], o[1], o[2], self.BmT,
            o[3], tab.cu, o[4], o[5], tab.bdt2, tab.gdt, _NEAR_1, at.phi, sm, at.rs, Xf, wv,
            elong.bt, elong.bound, res, btZa, Cm, corr, bt_free)
        return Prediction(dt=dt, x1=x1, w_free=res[0], v_free=res[1], G=res[2:3], H=res[3:4],
                          _parts=(st, Xf, at, None if sl is None else (sl, Cm), tab, x1, bt_free,
                                  btZa, elong, None if sl is None else corr))

    def _free_elongations(self, uf: np.ndarray) -> "_FreeElongations":
        """The droppers' b^T u_free from the float32 copy of B^T, with its rounding bound in N
        per dropper (BT32_SAFETY)."""
        if self.use_kernels:
            bt, bound = modal_kernels.elongations(self.BmT32, uf, self._bt32_starts,
                                                  self._bt32_bound)
            return _FreeElongations(bt, uf, bound)
        norms = np.sqrt(np.add.reduceat(uf * uf, self._bt32_starts))  # ||u_k|| per block
        return _FreeElongations((self.BmT32 @ uf.astype(np.float32)).astype(np.float64), uf,
                                self._bt32_bound @ norms)

    def _step_tables(self, dt: float) -> "_StepTables":
        self._kernels_loaded()
        op = self.operator(dt)
        if self._el_row0 is None:
            # each contact-wire element's mode-shape rows: a view of _P_cw where its four DOFs
            # are consecutive there (all but the line's ends), else a copy (_element_rows)
            first = self._el_cols[:, 0]
            self._el_row0 = np.where(
                np.all(self._el_cols == first[:, None] + np.arange(4), axis=1), first,
                -1).tolist()
        tab = self._tables_by_op.get(id(op))
        if tab is None or tab.op is not op:
            af, b, g = self.af, self.nb, self.gamma
            # per element (E, 4, K): static heights q, R_e^T, T = E (1 - a_f) S^-1 E^T, the
            # droppers' elongations per unit end load with their residual part, phi S^-1 b_d
            cols = self._el_cols
            T = np.empty((cols.shape[0], 4, 4))
            for e0 in range(0, cols.shape[0], 256):  # (256, 4, m) at a time: long lines
                P_el = self._P_cw[cols[e0:e0 + 256]]
                T[e0:e0 + 256] = np.einsum("eam,ebm->eab", P_el * op.s_inv_1af, P_el)
            small = np.concatenate([
                self.setup.q[self._cw_full][:, :, None],
                np.transpose(self._R_el, (0, 2, 1)), T,
                op.bt_unit[cols] + self._Rb[cols],
                (self._P_cw @ op.Z)[cols]], axis=2)
            tab = _StepTables(
                op=op, dt=op.dt,
                A4=np.array([[1.0, dt, dt * dt * (0.5 - b), b * dt * dt],
                             [0.0, 1.0, dt * (1 - g), g * dt], [0.0, 0.0, 0.0, 1.0]]),
                cu=np.array([1.0, (1 - af) * dt, (1 - af) * dt * dt * (0.5 - b)]),
                bdt2=op.bdt2, gdt=op.gdt, one_af=1.0 - af, same_af=af == 1.0 - af,
                reach=STEP_REACH * op.reach_per_c * self._wave_speed + 1.0,
                small=np.ascontiguousarray(small), positions={}, slack_sets={})
            self._tables_by_op[id(op)] = tab
        self._tables[dt] = tab
        return tab

    def _element_rows(self, k: int) -> np.ndarray:
        """(4, m): the mode shapes at contact-wire element k's DOFs."""
        j = self._el_row0[k]
        if j >= 0:
            return self._P_cw[j:j + 4]
        return self._P_cw[self._el_cols[k]]

    def _position(self, tab, x, loaded) -> "_Position":
        """Everything a step needs at load positions x, cached for the last few positions."""
        key, lkey = x.tobytes(), loaded.tobytes()
        hit = tab.positions.get((key, lkey, self.use_kernels))
        if hit is not None:
            return hit
        P = x.size
        if P == 1:
            k, c = self._hermite(float(x[0]))
            if self.use_kernels:
                phi, sm, rs = modal_kernels.position(self._P_cw, self._el_cols, tab.small,
                                                     self._Rs, np.array([k]), np.array([c]))
            else:
                coef = np.array([c])
                phi, sm = coef @ self._element_rows(k), coef @ tab.small[k]
                rs = self._rs_of([k], coef)
            return self._one_position(tab, key, loaded, c, phi, sm, rs)
        rs = None
        if self.use_kernels:
            e, coef = self._locate_uncached(x)
            phi, sm, rs = modal_kernels.position(self._P_cw, self._el_cols, tab.small, self._Rs,
                                                 np.ascontiguousarray(e, np.int64),
                                                 np.ascontiguousarray(coef))
            e = e.tolist()
        else:
            e, coef = self._locate_uncached(x)
            e = e.tolist()
            phi = np.empty((P, self.n_dofs))
            sm = np.empty((P, tab.small.shape[2]))
            for p, k in enumerate(e):
                np.dot(coef[p], self._element_rows(k), out=phi[p])
                np.dot(coef[p], tab.small[k], out=sm[p])
        # sm[q, R or T block] @ c_p: R[p, q] = c_p R_e c_q and phi_p (1 - a_f) S^-1 phi_q
        # for loads in one element (the residual flexibility is local: see _at)
        RT = sm[:, 1:9].reshape(P, 2, 4) @ coef.T  # (q, 2, p)
        ea = np.asarray(e)
        same = ea[:, None] == ea[None, :]
        near = np.abs(x[:, None] - x[None, :]) <= tab.reach
        near.setflags(write=False)  # read-only like _NEAR_1: one kernel signature for both
        R = RT[:, 0, :].T * same
        phiZa0 = RT[:, 1, :].T * same
        for p, q in zip(*np.nonzero(near & ~same)):  # near loads in different elements
            phiZa0[p, q] = phi[p] @ (phi[q] * tab.op.s_inv_1af)
        phiZa0 = phiZa0 * (near & loaded[None, :])
        Rl = R * loaded
        return self._keep_position(
            tab, key, loaded, phi, sm[:, 0].copy(), Rl, phiZa0, near, tab.bdt2 * phiZa0 + Rl,
            tab.gdt * phiZa0, sm, self._rs_of(e, coef) if rs is None else rs)

    def _one_position(self, tab, key, loaded, c, phi, sm, rs) -> "_Position":
        """`_position` of one load with Hermite coefficients c, from its tables phi (1, m),
        sm (1, W) and rs (S, 1)."""
        # R = c R_e c and phi (1 - a_f) S^-1 phi^T from the R and T blocks
        q, r0, r1, r2, r3, t0, t1, t2, t3 = sm[0, :9].tolist()
        c0, c1, c2, c3 = c
        R = t = 0.0
        if loaded[0]:
            R = c0 * r0 + c1 * r1 + c2 * r2 + c3 * r3
            t = c0 * t0 + c1 * t1 + c2 * t2 + c3 * t3
        Rl, phiZa0, G0, H0 = np.array([R, t, tab.bdt2 * t + R, tab.gdt * t]).reshape(4, 1, 1)
        return self._keep_position(tab, key, loaded, phi, np.array([q]), Rl, phiZa0, _NEAR_1,
                                   G0, H0, sm, rs)

    def _keep_position(self, tab, key, loaded, phi, static, Rl, phiZa0, near, G0, H0, sm,
                       rs) -> "_Position":
        """The `_Position` of these tables, kept in the step tables' positions."""
        D = self.k_d.size
        lkey = loaded.tobytes()
        all_loaded = lkey == b"\x01" * loaded.size
        bt = sm[:, 9:9 + D].T
        pz = sm[:, 9 + D:9 + 2 * D]
        if loaded.size > 1:  # C-contiguous as for one load: the kernels' one signature for both
            bt, pz = np.ascontiguousarray(bt), np.ascontiguousarray(pz)
        if all_loaded:
            btZa0, pzl = bt, pz
        else:
            btZa0, pzl = bt * loaded, pz * loaded[:, None]
        phis = None if self.use_kernels else phi * tab.op.s_inv_1af
        pos = _Position(phi, phis, static, Rl, phiZa0, near, G0, H0, btZa0, pz, pzl, rs, key,
                        all_loaded, loaded.copy())
        if len(tab.positions) > 8:
            tab.positions.clear()
        tab.positions[(key, lkey, self.use_kernels)] = pos
        return pos

    def _hermite(self, xp: float):
        """(element, cubic Hermite coefficients) of one position on the load wire: the same
        numbers as `_locate_uncached`."""
        lo, hi = self._xl[0], self._xl[-1]
        if not (lo - 1e-9 <= xp <= hi + 1e-9):
            raise DynamicsError(f"position x = {xp!r} m is off the line [{lo:g}, {hi:g}] m")
        k = min(max(bisect.bisect_right(self._xl, xp) - 1, 0), len(self._xl) - 2)
        xa, xb = self._xl[k], self._xl[k + 1]
        xi = (xp - xa) / (xb - xa)
        x2, x3, L = xi * xi, xi * xi * xi, self._cw_L0l[k]
        return k, (1 - 3 * x2 + 2 * x3, L * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3, L * (x3 - x2))

    def _slack_set(self, tab, slack) -> "_SlackSet":
        """The Woodbury operators of a set of slack droppers, cached per step length: a set
        usually lasts many steps. zc0 = c0 + W (b_s^T a0 + b_s^T Z_s c0) with the removed
        forces c0 = N0_s + k_s b_s^T u_c, u_c = cu . [u; v; a]: zc0 = h0 + K1 b_s^T u_c +
        W b_s^T a0."""
        key = slack.tobytes()
        hit = tab.slack_sets.get(key)
        if hit is None:
            op = tab.op
            idx = np.nonzero(slack)[0]
            BtZss = op.BtZ[np.ix_(idx, idx)]
            W = np.linalg.inv(np.diag(1.0 / op.d_slack[idx]) - BtZss)
            IWB = np.eye(idx.size) + W @ BtZss
            hit = _SlackSet(idx=idx, W=W, K1=IWB * self.k_d[idx], h0=IWB @ self.N0[idx],
                            W1=tab.one_af * W,
                            bBtZs=np.ascontiguousarray(tab.bdt2 * op.BtZ[:, idx]), Q=None,
                            Zs=None)
            if len(tab.slack_sets) > 64:
                tab.slack_sets.clear()
            tab.slack_sets[key] = hit
        return hit

    def _slack_set_numpy(self, tab, sl) -> None:
        """The numpy step's operators of a slack set: zc0 = h0 + Q [u; v; a; a0], Q (s, 4 m),
        and Z_s."""
        m = self.n_dofs
        BmTs = self.BmT[sl.idx]
        K1B = sl.K1 @ BmTs
        Q = np.empty((sl.idx.size, 4 * m))
        for j in range(3):
            Q[:, j * m:(j + 1) * m] = K1B * tab.cu[j]
        Q[:, 3 * m:] = sl.W @ BmTs
        sl.Q, sl.Zs = Q, np.ascontiguousarray(tab.op.Z[:, sl.idx])


_NEAR_1 = np.ones((1, 1), bool)  # one load: near itself
_NEAR_1.setflags(write=False)
_LOADED_1 = np.ones(1, bool)  # one load that carries its force
_LOADED_1.setflags(write=False)


def _times(A: np.ndarray, f: np.ndarray) -> np.ndarray:
    """A @ f for (n, k) A and (k,) f (k loads or slack droppers): with k = 1, A[:, 0] * f[0], the
    same numbers (a sum of one product) without matmul's cost on an inner dimension of one (up
    to 5 us a call on a column of 2,100)."""
    return A[:, 0] * f[0] if f.size == 1 else A @ f


def _times_rows(f: np.ndarray, A: np.ndarray) -> np.ndarray:
    """f @ A for (k,) f and (k, m) A: with k = 1, f[0] * A[0], the same numbers."""
    return A[0] * f[0] if f.size == 1 else f @ A


def _vec(a) -> np.ndarray:
    """a as a 1-D float array (itself when it is one)."""
    if type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64:
        return a
    return np.atleast_1d(np.asarray(a, float))


@dataclass
class _StepTables:
    """Per step length, for the fast step: [u_free; v_free; a] = A4 @ [u; v; a; a_free]; the
    droppers' u_c = cu . [u; v; a]; the per-element table `small` (E, 4, 9 + 2 D): static
    heights, R_e^T, E (1 - a_f) S^-1 E^T, the droppers' elongations per unit end load and
    phi S^-1 b_d at the element's DOFs; positions and slack sets met so far."""

    op: _ModalOperator
    dt: float
    A4: np.ndarray
    cu: np.ndarray
    bdt2: float
    gdt: float
    one_af: float
    same_af: bool  # a_f = 1 - a_f: the start loads' a_f S^-1 is the end loads' (1 - a_f) S^-1
    reach: float  # loads farther apart than this do not couple within one step (see _unit)
    small: np.ndarray
    positions: dict
    slack_sets: dict


class _Position(NamedTuple):
    """At the loads' positions, for one step length (`_position`)."""

    phi: np.ndarray  # (P, m) mode shapes
    phis: np.ndarray | None  # (P, m) (1 - a_f) S^-1 phi (the numpy step's)
    static: np.ndarray  # (P,) static heights
    Rl: np.ndarray  # (P, P) residual flexibility among the loads, end-loaded columns
    phiZa0: np.ndarray  # (P, P) phi (1 - a_f) S^-1 phi^T, near and end-loaded pairs
    near: np.ndarray  # (P, P) loads near enough to couple within a step
    G0: np.ndarray  # all-taut compliance and its velocity counterpart
    H0: np.ndarray
    btZa0: np.ndarray  # (D, P) dropper elongations per unit end load (all taut)
    pz: np.ndarray  # (P, D) phi S^-1 b_d
    pzl: np.ndarray  # the same, zero for loads that carry no end force
    rs: np.ndarray  # (S, P) the steady arms' residual uplift per unit load
    key: bytes  # the positions' bytes
    all_loaded: bool
    loaded: np.ndarray


class _OneAt(NamedTuple):
    """What `_commit_one` reads of one load's position made by `_predict_one` (as a
    `_Position`'s fields of the same names); its type marks the prediction as one of those."""

    phi: np.ndarray  # (1, m)
    rs: np.ndarray  # (S, 1)
    key: bytes


class _FreeElongations:
    """The droppers' elongations b^T u_free of one free step: `bt` from the float32 copy of
    B^T, made float64 row by row for the droppers a slack test finds within `bound` (N) of
    zero (`make_exact`; shared by the predictions of the step's active-set iterations)."""

    __slots__ = ("bt", "uf", "bound", "exact")

    def __init__(self, bt: np.ndarray, uf: np.ndarray, bound: np.ndarray):
        self.bt, self.uf, self.bound = bt, uf, bound
        self.exact = None  # which rows are float64 already: made when first asked for

    def exact_rows(self) -> np.ndarray:
        """The flags of the rows made float64 already (the compiled slack test sets them)."""
        if self.exact is None:
            self.exact = np.zeros(self.bt.size, bool)
        return self.exact

    def make_exact(self, BmT: np.ndarray, idx: np.ndarray) -> None:
        exact = self.exact_rows()
        todo = idx[~exact[idx]]
        if todo.size:
            self.bt[todo] = BmT[todo] @ self.uf
            exact[todo] = True


@dataclass
class _SlackSet:
    """The Woodbury operators of one set of slack droppers s, for one step length."""

    idx: np.ndarray
    W: np.ndarray  # (diag(1 / w_s) - b_s^T S^-1 b_s)^-1
    K1: np.ndarray  # (I + W b_s^T S^-1 b_s) diag(k_s)
    h0: np.ndarray  # (I + W b_s^T S^-1 b_s) N0_s
    W1: np.ndarray  # (1 - a_f) W
    bBtZs: np.ndarray  # (D, s) beta dt^2 b^T S^-1 b_s
    Q: np.ndarray | None  # the numpy step's (s, 4 m): zc0 = h0 + Q [u; v; a; a0]
    Zs: np.ndarray | None  # the numpy step's S^-1 b_s (m, s)

"""The eigenmodes of the catenary's pencil (K, M) below a cut-off: omega^2 ascending and the
mass-normalised mode shapes (modal.py's coordinates).

Three solvers, chosen by `eigenmodes` (`method="auto"`):

- dense: LAPACK's generalised symmetric solver on the dense pencil, up to DENSE_MAX_DOFS;
- banded (the catenary's case): the line's interleaved numbering keeps K and M banded (half
  bandwidth 11 for the 1 m ANCF mesh, whatever the line's length), so
  1. every eigenvalue comes from LAPACK's banded reduction: the split Cholesky factor of M
     (dpbstf), the pencil made a standard banded problem with the same bandwidth (Crawford's
     algorithm, dsbgst), reduced to tridiagonal form (dsbtrd) whose eigenvalues dsterf gives,
     O(n^2 kd) in all (EN 50318, 5,122 DOFs: 1.4 s) and no n x n array;
  2. each mode below the cut-off by inverse iteration with its own eigenvalue as the shift (a
     factorisation of K - lambda M and INVERSE_ITERATIONS solves: where numba is there the
     compiled LDL^T without pivoting of eigen_numba.py, 3-5x cheaper than LAPACK's pivoted
     banded LU, dgbtrf, which takes over for a shift where the LDL^T breaks down or its growth
     passes LDLT_GROWTH_MAX (3 % of the seed line's modes) and for every mode that iterates
     again; the same modes to round-off: 1 - |phi_lu^T M phi_ldlt| <= 1e-14), the modes of a
     cluster (relative gaps below CLUSTER_GAP) kept M-orthogonal to each other while they
     iterate and then diagonalised among themselves (Rayleigh-Ritz), each eigenvalue the
     Rayleigh quotient of its vector. The reduction's eigenvalues are off by about
     eps ||S^-T K S^-1|| (1e-7 at EN 50318) while neighbours outside a cluster lie at least
     CLUSTER_GAP lambda away, so each iteration takes their share down by 1e-5 or more. Every
     mode's backward error is checked (`mode_residuals`, RESIDUAL_TOL; measured <= 5e-13 with
     the LDL^T, whose backward error grows with its growth, <= 3e-16 with the LU alone); a
     cluster with a mode that misses it iterates again, and a mode that cannot be had raises.
  The banded routines are LAPACK's as scipy ships them (scipy.linalg.cython_lapack's function
  pointers, called through ctypes: scipy.linalg.lapack does not wrap dsbgst or dsbtrd); where
  they cannot be reached the sliced solver runs;
- sliced: shift-invert Lanczos (ARPACK through scipy's eigsh) over successive slices of the
  spectrum, SLICE_MODES eigenpairs each, each accepting only the eigenvalues it provably has
  all of: 2-6.5 times the banded solver's time on the catenary (benchmarks/eigensolver.py:
  EN 50318 18.8 s against 6.4 s, seed-base 17.8 s against 8.4 s; the 40-span line ~15 min
  against 118-139 s), kept for pencils that are not banded.

All three find the same eigenvalues as dense LAPACK (tests/test_fast_catenary.py).
"""

from __future__ import annotations

import ctypes
import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.linalg import lapack

from . import modal_kernels


class EigenError(RuntimeError):
    """The eigen-analysis failed; the message says why (modal.py turns it into a
    DynamicsError)."""


DENSE_MAX_DOFS = 2500  # up to this size the dense generalised eigensolver is the faster one
SLICE_MODES = 160  # eigenpairs per shift-invert slice: only the sliced solver's speed depends on it
BANDED_MAX_KD = 64  # half bandwidths up to this go to the banded solver (the catenary's: 11)
CLUSTER_GAP = 1e-3  # relative gap below which neighbouring modes iterate as one cluster
INVERSE_ITERATIONS = 2  # solves per mode (measured: 3 give the same residuals at EN 50318)
RESIDUAL_TOL = 1e-12  # the backward error a mode must reach (mode_residuals; eps 1.1e-16)
MAX_EXTRA_ROUNDS = 3  # further rounds of INVERSE_ITERATIONS for a mode that misses it
# Inverse iteration's factorisations as the compiled LDL^T without pivoting (eigen_numba.py)
# where numba is there, LAPACK's pivoted LU for a shift whose LDL^T breaks down or grows past
# this (its growth bounds the backward error's entries at (kd + 1) eps growth |A|); measured on
# the seed line: median 248, residuals <= 3e-13 below it, up to 5e-12 above (72 of 2,284
# shifts; docs/fast_catenary.md, "Modes")
LDLT_GROWTH_MAX = 1e4
THREADS_ENV = "OCL_COSIM_THREADS"  # threads of the banded solver's inverse iteration (threads())
MAX_THREADS = 4
NOT_HELD = ("the catenary has a mode of zero or negative stiffness: some part of it is not "
            "held")


def eigenmodes(K: sp.spmatrix, M: sp.spmatrix, omega2_max: float, method: str = "auto",
               slice_modes: int = SLICE_MODES, dense_max_dofs: int = DENSE_MAX_DOFS,
               report=None) -> tuple[np.ndarray, np.ndarray]:
    """(omega^2 ascending, Phi mass-normalised) of every mode of K phi = omega^2 M phi with
    omega^2 <= omega2_max. K must be positive definite (a held structure). `method`: "auto"
    (dense up to `dense_max_dofs`, else banded where the pencil is banded and LAPACK's banded
    routines are reachable, else sliced), "dense", "banded" or "sliced". `report(omega2,
    count)`, if given, is called as the modes come: every mode up to omega2 found, count so
    far; the banded solver first calls `report(omega2, count, shapes_next=True)` when it has
    the eigenvalues (count of them up to omega2) and goes on to their shapes."""
    K, M = sp.csc_matrix(K), sp.csc_matrix(M)
    n = K.shape[0]
    if method == "auto":
        if n <= dense_max_dofs:
            method = "dense"
        elif half_bandwidth(K, M) <= BANDED_MAX_KD and _banded_routines() is not None:
            method = "banded"
        else:
            method = "sliced"
    if method == "dense":
        lam, Phi = scipy.linalg.eigh(K.toarray(), M.toarray(),
                                     subset_by_value=(-np.inf, omega2_max))
    elif method == "banded":
        lam, Phi = banded_eigenmodes(K, M, omega2_max, report=report)
    elif method == "sliced":
        lam, Phi = sliced_eigenmodes(K, M, omega2_max, slice_modes=slice_modes, report=report)
    else:
        raise ValueError(f"eigenmodes: method {method!r} is not auto, dense, banded or sliced")
    if lam.size and lam[0] <= 0:
        raise EigenError(NOT_HELD)
    return lam, Phi


def half_bandwidth(*matrices: sp.spmatrix) -> int:
    """The largest |i - j| of a stored entry of any of the matrices."""
    kd = 0
    for A in matrices:
        A = sp.coo_matrix(A)
        if A.nnz:
            kd = max(kd, int(np.max(np.abs(A.row.astype(np.int64) - A.col))))
    return kd


# -- banded -------------------------------------------------------------------------------------
_ROUTINES: dict | None = None


def _banded_routines() -> dict | None:
    """LAPACK's dpbstf, dsbgst and dsbtrd as ctypes functions (scipy.linalg.cython_lapack's
    pointers, LP64 ints as its signatures say), or None where they cannot be reached."""
    global _ROUTINES
    if _ROUTINES is None:
        try:
            from scipy.linalg import cython_lapack

            capi = cython_lapack.__pyx_capi__
            name_of = ctypes.pythonapi.PyCapsule_GetName
            name_of.restype, name_of.argtypes = ctypes.c_char_p, [ctypes.py_object]
            pointer = ctypes.pythonapi.PyCapsule_GetPointer
            pointer.restype, pointer.argtypes = ctypes.c_void_p, [ctypes.py_object,
                                                                  ctypes.c_char_p]
            P, C = ctypes.c_void_p, ctypes.c_char_p
            args = {"dpbstf": [C] + [P] * 5, "dsbgst": [C, C] + [P] * 11,
                    "dsbtrd": [C, C] + [P] * 10, "dgbtrf": [P] * 8, "dgbtrs": [C] + [P] * 10}
            found = {}
            for name, argtypes in args.items():
                cap = capi[name]
                address = pointer(cap, name_of(cap))
                if not address:
                    raise LookupError(name)
                found[name] = ctypes.CFUNCTYPE(None, *argtypes)(address)
            _ROUTINES = found
        except (ImportError, AttributeError, KeyError, LookupError, TypeError, ValueError):
            _ROUTINES = {}
    return _ROUTINES or None


def threads() -> int:
    """How many threads the banded solver's inverse iteration uses: OCL_COSIM_THREADS if set,
    else OPENBLAS_NUM_THREADS or OMP_NUM_THREADS if set (a process pinned to one core for
    measurements stays on one), else the CPUs this process may use, at most MAX_THREADS. A
    sweep's workers set it to 1 (they fill the cores). The modes are the same whatever the
    count: each cluster of modes is computed from its own start vectors."""
    for name in (THREADS_ENV, "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        value = os.environ.get(name, "").strip()
        if value:
            try:
                return max(1, min(int(value), MAX_THREADS))
            except ValueError:
                if name == THREADS_ENV:
                    raise EigenError(f"{THREADS_ENV}: expected a whole number of threads, got "
                                     f"{value!r}") from None
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_THREADS))


class _BandLU:
    """K - lambda M's banded LU (dgbtrf) and its solves (dgbtrs) on buffers of its own: called
    through ctypes, which lets other threads run meanwhile (scipy's wrappers hold the GIL);
    scipy.linalg.lapack's wrappers where the pointers cannot be had."""

    def __init__(self, KB: np.ndarray, MB: np.ndarray, kd: int):
        self.KB, self.MB, self.kd, self.n = KB, MB, kd, KB.shape[1]
        self.ab = np.zeros_like(KB, order="F")
        self.piv = np.zeros(self.n, np.int32)
        f = _banded_routines()
        self._f = f if f and "dgbtrf" in f else None
        self._lu = None
        if self._f is not None:
            c = ctypes.c_int
            self._n, self._kd, self._ld = c(self.n), c(kd), c(KB.shape[0])
            self._one, self._info = c(1), c(0)

    def factor(self, shift: float) -> int:
        """LU of K - shift M; LAPACK's info (0: done; > 0: exactly singular)."""
        # K - shift M (dgbtrf's first kd rows: its workspace, zero in KB and MB) by numpy, not
        # BLAS: a multithreaded BLAS's daxpy wakes its threads, which then spin on the cores
        # the other modes' threads need
        np.multiply(self.MB, -shift, out=self.ab)
        self.ab += self.KB
        if self._f is None:
            self._lu, piv, info = lapack.dgbtrf(self.ab, self.kd, self.kd, overwrite_ab=1)
            self._piv = piv
            return int(info)
        r, p = ctypes.byref, lambda a: a.ctypes.data_as(ctypes.c_void_p)
        self._f["dgbtrf"](r(self._n), r(self._n), r(self._kd), r(self._kd), p(self.ab),
                          r(self._ld), p(self.piv), r(self._info))
        return self._info.value

    def solve(self, b: np.ndarray) -> np.ndarray:
        """The factor's solve of b (a contiguous float64 vector, overwritten: the answer)."""
        if self._f is None:
            return lapack.dgbtrs(self._lu, self.kd, self.kd, b, self._piv, overwrite_b=1)[0]
        r, p = ctypes.byref, lambda a: a.ctypes.data_as(ctypes.c_void_p)
        self._f["dgbtrs"](b"N", r(self._n), r(self._kd), r(self._kd), r(self._one), p(self.ab),
                          r(self._ld), p(self.piv), p(b), r(self._n), r(self._info))
        if self._info.value:
            raise EigenError(f"LAPACK dgbtrs failed (info {self._info.value})")
        return b


class _BandLDLT:
    """K - lambda M's LDL^T without pivoting (eigen_numba.py, compiled, 3-5x cheaper than
    dgbtrf) and its solves; LAPACK's pivoted LU (`_BandLU`) for a shift where it breaks down
    or its growth passes LDLT_GROWTH_MAX, and for every shift once `lu_only` is set (the
    modes that iterate again). `ldlt`, `lu`: how many factorisations took each way."""

    def __init__(self, KB: np.ndarray, MB: np.ndarray, kd: int):
        self._lu = _BandLU(KB, MB, kd)
        self.KL = np.asfortranarray(KB[2 * kd:])  # the lower band: KL[r, j] = K[j + r, j]
        self.ML = np.asfortranarray(MB[2 * kd:])
        self.L = np.empty_like(self.KL, order="F")
        self.d = np.empty(KB.shape[1])
        self.lu_only = False
        self._on_lu = False
        self.ldlt = self.lu = 0

    def factor(self, shift: float) -> int:
        """0 when factored; LAPACK's info of the LU where that was taken."""
        if not self.lu_only:
            info, growth = modal_kernels.ldlt_factor(self.KL, self.ML, shift, self.L, self.d)
            if info == 0 and growth <= LDLT_GROWTH_MAX:
                self._on_lu = False
                self.ldlt += 1
                return 0
        self._on_lu = True
        self.lu += 1
        return self._lu.factor(shift)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._on_lu:
            return self._lu.solve(b)
        return modal_kernels.ldlt_solve(self.L, self.d, b)


def _band_factors(KB: np.ndarray, MB: np.ndarray, kd: int, count: int) -> list:
    """`count` factor objects for the inverse iteration's threads: the compiled LDL^T where its
    kernels can be had (numba installed, OCL_COSIM_NUMBA not off), else LAPACK's LU."""
    if modal_kernels.enabled() and modal_kernels.load("eigen"):
        return [_BandLDLT(KB, MB, kd) for _ in range(count)]
    return [_BandLU(KB, MB, kd) for _ in range(count)]


def upper_band(A: sp.spmatrix, kd: int | None = None) -> np.ndarray:
    """A's upper triangle in LAPACK's symmetric band storage, (kd + 1, n), Fortran order (kd:
    the upper triangle's half bandwidth when None); dpbtrf's and dsbgst's input."""
    A = sp.coo_matrix(A)
    up = A.row <= A.col
    if kd is None:
        kd = int(np.max(A.col[up] - A.row[up], initial=0))
    ab = np.zeros((kd + 1, A.shape[0]), order="F")
    np.add.at(ab, (kd + A.row[up] - A.col[up], A.col[up]), A.data[up])
    return ab


def _general_band(A: sp.spmatrix, kd: int) -> np.ndarray:
    """A in dgbtrf's band storage (kl = ku = kd, with kd rows for the fill), Fortran order."""
    A = sp.coo_matrix(A)
    ab = np.zeros((3 * kd + 1, A.shape[0]), order="F")
    np.add.at(ab, (2 * kd + A.row - A.col, A.col), A.data)
    return ab


def banded_eigenvalues(K: sp.spmatrix, M: sp.spmatrix, kd: int | None = None) -> np.ndarray:
    """Every eigenvalue of the banded pencil (K, M), ascending (LAPACK dpbstf, dsbgst, dsbtrd,
    dsterf; absolute accuracy about eps ||S^-T K S^-1||)."""
    f = _banded_routines()
    if f is None:
        raise EigenError("LAPACK's banded eigenvalue routines cannot be reached through scipy")
    n = K.shape[0]
    kd = half_bandwidth(K, M) if kd is None else kd
    ab, bb = upper_band(K, kd), upper_band(M, kd)
    info = ctypes.c_int(0)
    ref = ctypes.byref

    def i(v):
        return ref(ctypes.c_int(v))

    def p(a):
        return a.ctypes.data_as(ctypes.c_void_p)

    f["dpbstf"](b"U", i(n), i(kd), p(bb), i(kd + 1), ref(info))
    if info.value:
        raise EigenError(f"the catenary's mass matrix is not positive definite (LAPACK dpbstf "
                         f"info {info.value})")
    work, none = np.zeros(2 * n), np.zeros((1, 1))
    f["dsbgst"](b"N", b"U", i(n), i(kd), i(kd), p(ab), i(kd + 1), p(bb), i(kd + 1), p(none),
                i(1), p(work), ref(info))
    if info.value:
        raise EigenError(f"LAPACK dsbgst failed (info {info.value})")
    d, e = np.zeros(n), np.zeros(max(n - 1, 1))
    f["dsbtrd"](b"N", b"U", i(n), i(kd), p(ab), i(kd + 1), p(d), p(e), p(none), i(1), p(work),
                ref(info))
    if info.value:
        raise EigenError(f"LAPACK dsbtrd failed (info {info.value})")
    lam, info2 = lapack.dsterf(d, e[:n - 1])[:2]
    if info2:
        raise EigenError(f"LAPACK dsterf failed (info {info2})")
    return np.sort(lam)


def banded_eigenmodes(K: sp.spmatrix, M: sp.spmatrix, omega2_max: float,
                      report=None) -> tuple[np.ndarray, np.ndarray]:
    """The modes up to omega2_max of a banded pencil: the eigenvalues from the banded
    reduction, each mode by inverse iteration at its eigenvalue (see the module's text)."""
    K, M = sp.csr_matrix(K), sp.csr_matrix(M)
    n = K.shape[0]
    kd = half_bandwidth(K, M)
    lam = banded_eigenvalues(K, M, kd)
    if lam.size and lam[0] <= 0:  # eigenmodes' check, before the shapes' work
        raise EigenError(NOT_HELD)
    lam = lam[lam <= omega2_max]
    m = lam.size
    if report is not None:
        report(float(lam[-1]) if m else 0.0, m, shapes_next=True)
    Phi = np.empty((n, m), order="F")  # a mode per contiguous column
    w = np.empty(m)
    if m == 0:
        return w, Phi
    KB, MB = _general_band(K, kd), _general_band(M, kd)
    rng = np.random.default_rng(12345)  # the start vectors: the same modes every time
    gaps = np.diff(lam) / np.maximum(np.abs(lam[1:]), np.finfo(float).tiny)
    starts = np.concatenate([[0], np.flatnonzero(gaps > CLUSTER_GAP) + 1, [m]]).tolist()
    clusters = list(zip(starts[:-1], starts[1:]))
    n_threads = min(threads(), len(clusters))
    factors = _band_factors(KB, MB, kd, n_threads)  # one per thread: its buffers
    free = list(factors)

    def iterate(c0: int, c1: int, x0: np.ndarray) -> None:
        """The modes c0..c1-1 (one cluster) from start vectors x0 (n, c1 - c0) into Phi, w."""
        lu = free.pop()  # list.pop / append are atomic: one factor per running task
        try:
            for i in range(c0, c1):
                shift = float(lam[i])
                for attempt in range(1, 4):
                    info = lu.factor(shift)
                    if info == 0:
                        break
                    if info < 0:
                        raise EigenError(f"LAPACK dgbtrf failed (info {info})")
                    # exactly singular: the shift is the eigenvalue to the last bit; step off it
                    shift = float(lam[i]) * (1.0 + 1e-13 * attempt) + 1e-300
                prev = Phi[:, c0:i]
                Mx = M @ x0[:, i - c0]
                for _ in range(INVERSE_ITERATIONS):
                    x = lu.solve(Mx)
                    Mx = M @ x
                    if i > c0:  # M-orthogonal to the cluster's modes before it
                        x -= prev @ (prev.T @ Mx)
                        Mx = M @ x
                    scale = 1.0 / math.sqrt(float(x @ Mx))
                    x *= scale
                    Mx *= scale  # M x of the scaled x: the next solve's right-hand side
                Phi[:, i] = x
        finally:
            free.append(lu)
        P = Phi[:, c0:c1]
        if c1 - c0 > 1:  # Rayleigh-Ritz among the cluster's modes
            KP = K @ P
            Kp, Mp = P.T @ KP, P.T @ (M @ P)
            w[c0:c1], X = scipy.linalg.eigh(0.5 * (Kp + Kp.T), 0.5 * (Mp + Mp.T))
            Phi[:, c0:c1] = P @ X
        else:
            w[c0] = float(P[:, 0] @ (K @ P[:, 0]))

    def run_all(todo, start) -> None:
        """iterate() over the clusters `todo` in order, `start(c0, c1)` their start vectors
        (drawn in order here, whatever the threads do: the same modes with any number), on
        n_threads threads (each cluster writes only its own columns), reported in order."""
        if n_threads == 1:
            for c0, c1 in todo:
                iterate(c0, c1, start(c0, c1))
                if report is not None:
                    report(float(lam[c1 - 1]), c1)
            return
        with ThreadPoolExecutor(n_threads, thread_name_prefix="ocl-modes") as pool:
            pending = []
            for c0, c1 in todo:
                pending.append((c1, pool.submit(iterate, c0, c1, start(c0, c1))))
                while len(pending) > 2 * n_threads:  # start vectors of a few clusters at a time
                    done_c1, fut = pending.pop(0)
                    fut.result()
                    if report is not None:
                        report(float(lam[done_c1 - 1]), done_c1)
            for done_c1, fut in pending:
                fut.result()
                if report is not None:
                    report(float(lam[done_c1 - 1]), done_c1)

    run_all(clusters, lambda c0, c1: rng.standard_normal((n, c1 - c0)))
    for _ in range(MAX_EXTRA_ROUNDS):  # the modes that miss RESIDUAL_TOL iterate again
        bad = ~(mode_residuals(K, M, w, Phi) <= RESIDUAL_TOL)  # NaN: missed too
        if not bad.any():
            break

        def again(c0, c1):
            start = Phi[:, c0:c1].copy()
            return start if np.isfinite(start).all() else rng.standard_normal(start.shape)

        for f in factors:  # LAPACK's pivoted LU for the modes that iterate again
            f.lu_only = True

        run_all([(c0, c1) for c0, c1 in clusters if bad[c0:c1].any()], again)
    else:
        res = mode_residuals(K, M, w, Phi)
        if not (res <= RESIDUAL_TOL).all():
            j = int(np.argmax(np.where(res <= RESIDUAL_TOL, 0.0, np.nan_to_num(res, nan=np.inf))))
            raise EigenError(f"the banded eigensolver could not resolve the mode at "
                             f"{math.sqrt(max(lam[j], 0.0)) / (2 * math.pi):.3f} Hz (backward "
                             f"error {res[j]:.1e}, expected <= {RESIDUAL_TOL:g})")
    order = np.argsort(w, kind="stable")
    if np.array_equal(order, np.arange(m)):
        return w, Phi
    return w[order], Phi[:, order]


def mode_residuals(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, Phi: np.ndarray,
                   chunk: int = 128) -> np.ndarray:
    """Each mode's residual ||K phi - lambda M phi|| relative to the size the rounding of K phi
    and M phi can reach, || |K| |phi| + |lambda| |M| |phi| || (a componentwise backward error:
    about eps for a mode as exact as double precision can hold it). The plain relative residual
    ||r|| / ||K phi|| is no measure for the lowest modes of a long line: their K phi is the
    small difference of the wires' large axial and bending terms (2.4 km line, 0.35 Hz: 1.3e-9
    for a mode exact to the last digits). `chunk` modes at a time (the temporaries of a few
    thousand at once cost more than the products)."""
    K, M = sp.csr_matrix(K), sp.csr_matrix(M)
    Kabs, Mabs = abs(K), abs(M)
    out = np.empty(lam.size)
    for j0 in range(0, lam.size, chunk):
        P, lj = np.ascontiguousarray(Phi[:, j0:j0 + chunk]), lam[j0:j0 + chunk]
        r = np.linalg.norm(K @ P - (M @ P) * lj, axis=0)
        Pa = np.abs(P)
        scale = np.linalg.norm(Kabs @ Pa + (Mabs @ Pa) * np.abs(lj), axis=0)
        out[j0:j0 + chunk] = r / np.maximum(scale, np.finfo(float).tiny)
    return out


# -- sliced (ARPACK) ----------------------------------------------------------------------------
def sliced_eigenmodes(K: sp.spmatrix, M: sp.spmatrix, omega2_max: float,
                      slice_modes: int = SLICE_MODES,
                      report=None) -> tuple[np.ndarray, np.ndarray]:
    """Spectrum slicing: shift-invert Lanczos at a shift s returns the k eigenvalues nearest s,
    so it has all of them in [s - r, s + r] (r: the distance of the farthest). Slices start at
    0 and move up; a slice whose interval leaves a gap above the part already covered is
    retried with a nearer shift; each slice hands over at the middle of a gap between two of
    its eigenvalues, so that no eigenvalue is taken twice or missed."""
    K, M = sp.csc_matrix(K), sp.csc_matrix(M)
    n = K.shape[0]
    k = int(min(slice_modes, n - 2))
    if k < 1:
        raise EigenError(f"eigenmodes: a model of {n} DOFs is too small for the sliced solver")
    lams, vecs = [], []
    covered = 0.0  # every eigenvalue <= covered is in lams
    shift = 0.0
    for _ in range(100 + 20 * n // max(k, 1)):  # far more slices than a spectrum needs
        if covered >= omega2_max:
            break
        w, V = sla.eigsh(K, k=k, M=M, sigma=shift, which="LM")
        order = np.argsort(w)
        w, V = w[order], V[:, order]
        r = float(np.max(np.abs(w - shift)))  # every eigenvalue within r of the shift is in w
        if covered > 0.0 and shift - r > covered:  # a gap between the slices: shift down
            shift = covered + 0.5 * (shift - covered)
            continue
        if w[-1] - shift >= r * (1.0 - 1e-12):
            # the farthest found is above the shift: it may have an unfound twin at the same
            # distance, so hand over in the gap below it
            cut = 0.5 * (w[-1] + w[-2]) if w.size >= 2 else float(w[-1])
        else:  # nothing unfound below shift + r: hand over between the last found and it
            cut = 0.5 * (w[-1] + shift + r)
        if cut <= covered:  # nothing new in this slice (a cluster below): look further up
            shift = max(shift, float(w[-1])) + r
            continue
        cut = min(cut, omega2_max)
        take = (w > covered) & (w <= cut) if covered > 0.0 else (w <= cut)
        lams.append(w[take])
        vecs.append(V[:, take])
        covered = cut
        if report is not None:
            report(covered, sum(x.size for x in lams))
        if len(w) < k:  # asked for all there are
            break
        shift = cut + 0.9 * r  # its interval, about as wide as this one, starts below `cut`
    else:
        raise EigenError(f"eigenmodes: the sliced eigensolver did not reach "
                         f"{math.sqrt(omega2_max) / (2 * math.pi):g} Hz")
    lam = np.concatenate(lams)
    Phi = np.concatenate(vecs, axis=1)
    order = np.argsort(lam)
    lam, Phi = lam[order], Phi[:, order]
    # eigsh returns M-orthonormal vectors per slice; normalise again for the other slices
    norms = np.sqrt(np.einsum("ij,ij->j", Phi, M @ Phi))
    return lam, Phi / norms

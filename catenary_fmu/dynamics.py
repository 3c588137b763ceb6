"""Catenary dynamics (seed Eq. 9-10): generalised-alpha time integration from the form-found state.

The equation of motion M U'' + C U' + F(U) = F_ext (seed Eq. 10) is written for the displacement
u = q - q_static from the form-found configuration. Wires, springs and taut droppers enter through
the tangent stiffness K at that configuration (geometric stiffness of the tensions included);
the droppers keep their one nonlinearity exactly: a dropper whose force N0 + k b.u would become
compressive is slack, and its axial stiffness and static force are removed until it is taut again
(seed Sec. 2.1). With a set S of slack droppers the internal force is

    F(u) = W + K u - sum_{d in S} (N0_d + k_d b_d.u) b_d                 (piecewise linear)

(b_d: the dropper's unit elongation vector). The wires' own geometric nonlinearity is left out:
vibration amplitudes of a few centimetres on tensioned wires change the stiffness by far less than
a per cent (docs/dynamics.md).

Time integration: generalised-alpha (Chung & Hulbert 1993) with spectral radius rho_inf at
infinite frequency: rho_inf = 1 is the trapezoidal rule (no numerical dissipation, energy kept for
linear systems); rho_inf < 1 damps only the high, unresolved modes, second order throughout. The
effective matrix S = (1 - a_m) M + (1 - a_f) gamma dt C + (1 - a_f) beta dt^2 K is factorised once
per step length; slack droppers are low-rank corrections applied with the Woodbury identity on
precomputed S^-1 b_d, so a step costs one sparse back-substitution.

Rayleigh damping C = alpha M + beta K with K of the all-taut catenary (seed Eq. 10).

Call order: `CatenaryDynamics.from_statics(statics, DynamicsOptions())` (or the constructor with a
`DynamicSetup` for any structure) -> `initialize(x, f)` (static deflection
under the initial contact forces) -> repeatedly either `step(dt, x0, x1, f0, f1)` (forces given as
a ramp over the step) or, for implicit coupling, `predict(dt, x1, f0)` -> `commit(prediction,
f1)`; outputs `wire_height(x)`, `wire_velocity(x)`, `support_uplift()`; `get_state()` /
`set_state()` at any point after `initialize`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from .catenary import CW
from . import modal_kernels
from .eigen import upper_band
from .statics import CatenaryStatics
from .structure import Structure


class DynamicsError(ValueError):
    """A request the dynamic model cannot carry out (bad step, position off the line, ...)."""


@dataclass(frozen=True)
class DynamicsOptions:
    time_step_s: float = 1e-3  # integration step; longer steps are split into equal sub-steps
    rho_inf: float = 1.0  # generalised-alpha spectral radius at infinite frequency, in [0, 1]
    max_active_set_iterations: int = 8
    # memory for the precomputed responses S^-1 e_j to unit loads at the load wire's DOFs (one
    # column of the reduced size per DOF); above it (long lines) each step solves for its loads
    load_response_budget_mb: float = 512.0

    def __post_init__(self):
        if not (self.time_step_s > 0 and math.isfinite(self.time_step_s)):
            raise DynamicsError(f"time_step_s: expected a positive time, got {self.time_step_s!r}")
        if not 0.0 <= self.rho_inf <= 1.0:
            raise DynamicsError(f"rho_inf: expected a value in [0, 1], got {self.rho_inf!r}")
        if not self.load_response_budget_mb >= 0:
            raise DynamicsError("load_response_budget_mb: expected a size >= 0 in MB, got "
                                f"{self.load_response_budget_mb!r}")


@dataclass(frozen=True)
class DynamicSetup:
    """What the dynamics start from: a structure in static equilibrium at q with lengths L0,
    Rayleigh coefficients, the wire that carries the moving loads (its nodes at `node_x` along
    the line) and the DOFs whose uplift is reported (the steady arms)."""

    structure: Structure
    q: np.ndarray
    L0: np.ndarray
    alpha_per_s: float
    beta_s: float
    load_wire: int
    node_x: np.ndarray
    support_dofs: np.ndarray


_NO_WINDOW = np.zeros(0, int)
_NO_WINDOW.setflags(write=False)


@dataclass(frozen=True)
class CatenaryState:
    """A deep copy of the dynamic state (reduced displacement, velocity, acceleration vectors).
    `load_x` / `load_f`: the loads' positions and forces at the end of the last step, for a
    model whose outputs depend on them (the modal one's static correction); empty otherwise."""

    time: float
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    slack: np.ndarray
    load_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_f: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # the windowed model's window (first and last fine span) the vectors are coordinates of;
    # empty for the other models (catenary_fmu/window.py; one shared read-only empty array:
    # a state is made every step)
    window: np.ndarray = field(default_factory=lambda: _NO_WINDOW)

    def copy(self) -> "CatenaryState":
        X = _block(self)
        if X is not None:  # the rows of one block (the full model's step): keep it
            u, v, a = X.copy()
        else:
            u, v, a = self.u.copy(), self.v.copy(), self.a.copy()
        return CatenaryState(time=self.time, u=u, v=v, a=a,
                             slack=self.slack.copy(), load_x=np.array(self.load_x, float),
                             load_f=np.array(self.load_f, float),
                             window=np.array(self.window, int))


@dataclass(frozen=True)
class Prediction:
    """The affine response of one step to the end-of-step contact forces f1 (one per load):
    wire height at the loads' end positions w = w_free + G f1, vertical velocity v_free + H f1."""

    dt: float
    x1: np.ndarray
    w_free: np.ndarray
    v_free: np.ndarray
    G: np.ndarray
    H: np.ndarray
    _parts: tuple


def _block(st: "CatenaryState") -> np.ndarray | None:
    """The contiguous (3, n) block whose rows are the state's u, v, a (as the full model's step
    makes them), or None."""
    X = st.u.base
    if (X is not None and X is st.v.base and X is st.a.base and X.shape == (3, st.u.size)
            and X.flags.c_contiguous):
        return X
    return None


def _motion(st: "CatenaryState") -> np.ndarray:
    """The state's u, v, a as the rows of one (3, n) array: its block (no copy), else stacked."""
    X = _block(st)
    return np.stack([st.u, st.v, st.a]) if X is None else X


def _same_motion(a: "CatenaryState", b: "CatenaryState") -> bool:
    """Whether two states have the same displacements, velocities and accelerations (the slack
    guess does not enter the slack-independent solve)."""
    return (np.array_equal(a.u, b.u) and np.array_equal(a.v, b.v)
            and np.array_equal(a.a, b.a))


def _gather(B: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """The columns of a sparse matrix as padded (columns, width) index and value arrays (padding:
    index 0, value 0), so that B^T y is one gather and one row sum."""
    B = sp.csc_matrix(B)
    B.sort_indices()
    counts = np.diff(B.indptr)
    width = int(counts.max(initial=0))
    idx = np.zeros((B.shape[1], width), dtype=np.intp)
    val = np.zeros((B.shape[1], width))
    pos = np.arange(B.nnz) - np.repeat(B.indptr[:-1], counts)
    col = np.repeat(np.arange(B.shape[1]), counts)
    idx[col, pos] = B.indices
    val[col, pos] = B.data
    return idx, val


def _plus_product(Y: np.ndarray, Z: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Y + Z @ C for (n, k) Y, (n, s) Z, (s, k) C, in Y's memory order; for a few columns of Z
    (a step's slack droppers) as column-by-column products (a matmul with an inner dimension of
    one or two is several times slower; one column: the same numbers)."""
    s, k = C.shape
    if s > 2 or not Y.flags.f_contiguous:
        return Y + Z @ C
    out = Y.copy(order="F")
    tmp = np.empty(Y.shape[0])
    for j in range(s):
        for c, coef in enumerate(C[j].tolist()):
            np.multiply(Z[:, j], coef, out=tmp)
            out[:, c] += tmp
    return out


class BandedCholesky:
    """Cholesky factor of a symmetric positive definite banded sparse matrix (LAPACK dpbtrf /
    dpbtrs). The interleaved node numbering of catenary.py keeps the half-bandwidth at about three
    nodes' DOFs, so a solve costs O(n * bandwidth)."""

    def __init__(self, A: sp.spmatrix):
        c, info = lapack.dpbtrf(upper_band(A), lower=0)
        if info != 0:
            raise DynamicsError(f"the effective stiffness matrix is not positive definite "
                                f"(LAPACK dpbtrf info {info}): some part of the catenary is not "
                                "held, or a mass or stiffness is negative")
        self._c = c
        self._rd = None

    @property
    def band(self) -> np.ndarray:
        """The factor U (S = U^T U) in LAPACK's upper band storage, (kd + 1, n), Fortran order."""
        return self._c

    @property
    def rdiag(self) -> np.ndarray:
        """1 / diag(U), for the compiled solve (fe_numba.fe_free)."""
        if self._rd is None:
            self._rd = 1.0 / self._c[-1]
        return self._rd

    def solve(self, b: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """S^-1 b; `overwrite`: b may be overwritten (and is the answer where it is a
        contiguous float64 array: no copy)."""
        x, info = lapack.dpbtrs(self._c, b, lower=0, overwrite_b=overwrite)
        if info != 0:
            raise DynamicsError(f"banded solve failed (LAPACK dpbtrs info {info})")
        return x


class _Columns:
    """Columns S^-1 r_j of a fixed set of right-hand sides r_j, solved all at once (eager) or
    the first time each is asked for (lazy: a windowed model reads only the columns where its
    loads go and of the droppers that slacken)."""

    def __init__(self, lu: "BandedCholesky", rhs, n: int, m: int, eager: bool):
        self._lu, self._rhs = lu, rhs  # rhs(j) -> (n, len(j)) dense right-hand sides
        self.A = np.zeros((n, m), order="F")
        self._done = np.zeros(m, bool)
        if eager and m:
            self.A[:] = lu.solve(rhs(np.arange(m)))
            self._done[:] = True

    def cols(self, j) -> np.ndarray:
        """The columns j, (n, len(j))."""
        j = np.asarray(j)
        if j.ndim == 1 and 0 < j.size <= 8:  # consecutive columns already solved: a view
            jl = j.tolist()
            j0, j1 = jl[0], jl[-1] + 1
            if j0 >= 0 and jl == list(range(j0, j1)) and self._done[j0:j1].all():
                return self.A[:, j0:j1]
        todo = j[~self._done[j]]
        if todo.size:
            todo = np.unique(todo)
            self.A[:, todo] = self._lu.solve(self._rhs(todo))
            self._done[todo] = True
        return self.A[:, j]


@dataclass
class _Operator:
    """Everything that depends on the step length: the factorised S and S^-1 B."""

    dt: float
    lu: BandedCholesky
    Z: np.ndarray  # S^-1 B, (n, D)
    BtZ: np.ndarray  # B^T S^-1 B, (D, D)
    d_slack: np.ndarray  # (1 - a_f) beta dt^2 k_d: the Woodbury weights
    c_m: float  # S = c_m M + c_k K
    c_k: float
    predictors: np.ndarray  # (5, 3): see CatenaryDynamics._predictors
    # S^-1 e_j for the load wire's reduced DOFs j (columns in the order of _cw_dofs), or None
    # when they exceed the memory budget (then each step solves for its unit loads)
    W: _Columns | None = None
    slack_tables: dict = field(default_factory=dict)  # per slack set: see _slack_tables
    Zc: _Columns | None = None  # S^-1 b_d column by column (lazy models; Z, BtZ then None)
    units_ready: set = field(default_factory=set)  # contact-wire elements with W's columns


@dataclass(frozen=True)
class FineSystem:
    """The structure's linear system at the static state, over its free DOFs: what every model
    of the same setup reads (a window of it among them, catenary_fmu/window.py)."""

    free: np.ndarray  # the free full DOFs
    red: np.ndarray  # full DOF -> index among the free ones (-1: fixed)
    K: sp.csr_matrix
    M: sp.csr_matrix
    B: sp.csc_matrix  # the droppers' unit elongation vectors b_d (free DOFs x droppers)
    k_d: np.ndarray
    N0: np.ndarray
    axial: dict
    b_idx: np.ndarray  # B's columns as gather arrays: b_d.y = sum(y[b_idx[d]] * b_val[d])
    b_val: np.ndarray

    @classmethod
    def of(cls, setup: DynamicSetup) -> "FineSystem":
        s = setup.structure
        N = s.n_dofs
        free = np.setdiff1d(np.arange(N), s.fixed_dofs)
        red = np.full(N, -1)
        red[free] = np.arange(free.size)
        asm = s.assemble(setup.q, setup.L0, tangent=True)
        K = asm.K.tocsr()[free][:, free].tocsr()
        M = s.mass_matrix(setup.L0).tocsr()[free][:, free].tocsr()
        dr = s.droppers
        d = s.dim
        top = red[s.pos_dof(dr.top[:, None], np.arange(d))]
        bot = red[s.pos_dof(dr.bottom[:, None], np.arange(d))]
        r_top = setup.q[s.pos_dof(dr.top[:, None], np.arange(d))]
        r_bot = setup.q[s.pos_dof(dr.bottom[:, None], np.arange(d))]
        delta = r_top - r_bot
        n_vec = delta / np.linalg.norm(delta, axis=1)[:, None]
        L0 = setup.L0[s.length_slices()["droppers"]]
        k_d = dr.EA / L0 if dr.EA is not None else np.full(dr.count, float(dr.stiffness))
        rows = np.concatenate([top, bot], axis=1).ravel()
        vals = np.concatenate([n_vec, -n_vec], axis=1).ravel()
        cols = np.repeat(np.arange(dr.count), 2 * d)
        keep = rows >= 0
        B = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(free.size, dr.count))
        rows, vals = rows.reshape(dr.count, 2 * d), vals.reshape(dr.count, 2 * d)
        return cls(free=free, red=red, K=K, M=M, B=B, k_d=k_d,
                   N0=asm.axial["droppers"].copy(), axial=asm.axial,
                   b_idx=np.where(rows >= 0, rows, 0), b_val=np.where(rows >= 0, vals, 0.0))


@dataclass(frozen=True)
class Basis:
    """Coordinates of a model reduced from the fine system: u_free = T xi, each coordinate one
    of the free DOFs (`dofs`, full numbering; T is the identity on their rows), the others
    interpolated from them (catenary_fmu/window.py)."""

    dofs: np.ndarray  # the full DOFs that are the coordinates, in order
    T: sp.csr_matrix  # (free DOFs, coordinates)


class CatenaryDynamics:
    _KERNELS = "fe"  # the compiled kernels' set it steps with (modal_kernels.load)

    def __init__(self, setup: DynamicSetup, options: DynamicsOptions = DynamicsOptions(),
                 fine: FineSystem | None = None, basis: Basis | None = None, lazy: bool = False):
        self.setup = setup
        self._lazy = lazy  # solve the unit-load and dropper responses when first needed
        self.options = options
        s = setup.structure
        self._s = s
        fine = FineSystem.of(setup) if fine is None else fine
        self.fine, self.basis = fine, basis
        d = s.dim
        if basis is None:
            self.free, self._red = fine.free, fine.red
            self.K, self.M, self.B = fine.K, fine.M, fine.B
            self._b_idx, self._b_val = fine.b_idx, fine.b_val
        else:
            self.free = basis.dofs
            self._red = np.full(s.n_dofs, -1)
            self._red[basis.dofs] = np.arange(basis.dofs.size)
            T = basis.T
            self.K = (T.T @ fine.K @ T).tocsr()
            self.M = (T.T @ fine.M @ T).tocsr()
            self.B = (T.T @ fine.B).tocsc()
            self._b_idx, self._b_val = _gather(self.B)
        self.alpha, self.beta = setup.alpha_per_s, setup.beta_s
        self.k_d = fine.k_d
        self.N0 = fine.N0.copy()
        self._axial = fine.axial  # element forces at the static state (the fast path reads them)
        self.Bt = self.B.T.tocsr()
        # generalised-alpha coefficients (Chung & Hulbert 1993)
        rho = options.rho_inf
        self.am = (2 * rho - 1) / (rho + 1)
        self.af = rho / (rho + 1)
        self.gamma = 0.5 - self.am + self.af
        self.nb = 0.25 * (1 - self.am + self.af) ** 2
        self._ops: dict[float, _Operator] = {}
        # load-wire interpolation data
        self._x = np.asarray(setup.node_x, float)
        w = s.wires[setup.load_wire]
        self._cw_L0 = setup.L0[s.length_slices()[w.name]]
        cw_z = s.element_dofs(w).reshape(-1, 4, d)[:, :, s.vertical]
        self._cw_full = cw_z
        self._cw_red = self._red[cw_z]
        self._support_red = self._red[np.asarray(setup.support_dofs, int)]
        self._support_held = self._support_red >= 0  # support_uplift's (0 where rigid)
        self._support_at = np.maximum(self._support_red, 0)
        # the load wire's free DOFs, and for each element DOF its column among them (-1: fixed)
        self._cw_dofs = np.unique(self._cw_red[self._cw_red >= 0])
        self._cw_col = np.full(self._cw_red.shape, -1)
        free_cw = self._cw_red >= 0
        self._cw_col[free_cw] = np.searchsorted(self._cw_dofs, self._cw_red[free_cw])
        self._located: dict[bytes, tuple] = {}
        self._base = None
        self._xl = self._x.tolist()
        self._cw_L0l = self._cw_L0.tolist()
        self._state: CatenaryState | None = None
        # the compiled kernels where they are switched on (modal_kernels.py) for the step's
        # O(n) passes (the free solve, the prediction, the commit: fe_numba.py), else numpy and
        # LAPACK: the same numbers to round-off
        self.use_kernels = modal_kernels.enabled()
        self._Kr = None  # K in row band storage (_band_K)
        # the compiled prediction (_fe_predict): the static heights of each contact-wire
        # element's DOFs, the slack tables of no slack dropper (made at its first use)
        self._cw_q = setup.q[self._cw_full]
        self._fe_no_slack = None

    @classmethod
    def from_statics(cls, statics: CatenaryStatics,
                     options: DynamicsOptions = DynamicsOptions()) -> "CatenaryDynamics":
        """The dynamic catenary starting from a form-found configuration."""
        m = statics.model
        setup = DynamicSetup(structure=statics.structure, q=statics.q, L0=statics.L0,
                             alpha_per_s=statics.line.damping.alpha_per_s,
                             beta_s=statics.line.damping.beta_s, load_wire=CW, node_x=m.x,
                             support_dofs=m.dof(CW, m.support_index, m.z))
        return cls(setup, options)

    # --- set-up --------------------------------------------------------------------------------
    @property
    def n_dofs(self) -> int:
        return self.free.size

    def operator(self, dt: float) -> _Operator:
        key = round(dt, 15)
        op = self._ops.get(key)
        if op is None:
            c_m = (1 - self.am) + (1 - self.af) * self.gamma * dt * self.alpha
            c_k = (1 - self.af) * (self.gamma * dt * self.beta + self.nb * dt * dt)
            lu = BandedCholesky(c_m * self.M + c_k * self.K)
            n, cols = self.n_dofs, self._cw_dofs
            Z = BtZ = Zc = None
            if self._lazy:
                Zc = _Columns(lu, lambda j: self.B[:, j].toarray(), n, self.B.shape[1], False)
            else:
                Z = lu.solve(self.B.toarray()) if self.B.shape[1] else np.zeros((n, 0))
                BtZ = self.Bt @ Z
            W = None
            if cols.size and n * cols.size * 8 / 2**20 <= self.options.load_response_budget_mb:
                def unit(j):
                    E = np.zeros((n, j.size), order="F")
                    E[cols[j], np.arange(j.size)] = 1.0
                    return E
                W = _Columns(lu, unit, n, cols.size, eager=not self._lazy)
            op = _Operator(dt=dt, lu=lu, Z=Z, BtZ=BtZ, Zc=Zc,
                           d_slack=(1 - self.af) * self.nb * dt * dt * self.k_d,
                           c_m=c_m, c_k=c_k, W=W, predictors=self._predictors(dt, c_m, c_k))
            self._ops[key] = op
        return op

    def _predictors(self, dt: float, c_m: float, c_k: float) -> np.ndarray:
        """The (5, 3) matrix taking the state's rows (u, v, a) to u_hat, v_hat, the argument
        c_k x_m / c_m - u_c - beta v_c of the step's one sparse product, x_m / c_m and u_c
        (x_m = a_m a + alpha v_c; u_c, v_c the alpha-level predictors)."""
        am, af, g, b = self.am, self.af, self.gamma, self.nb
        u, v, a = np.eye(3)  # the state's rows
        u_hat = u + dt * v + dt * dt * (0.5 - b) * a
        v_hat = v + dt * (1 - g) * a
        u_c = (1 - af) * u_hat + af * u
        v_c = (1 - af) * v_hat + af * v
        x_m = am * a + self.alpha * v_c
        arg = (c_k / c_m) * x_m - (u_c + self.beta * v_c)
        return np.array([u_hat, v_hat, arg, x_m / c_m, u_c])

    def load_vector(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Vertical point forces f (upwards) at positions x on the contact wire, spread by the
        element shape functions, as a reduced vector."""
        return self._add_loads(np.zeros(self.n_dofs), x, f)

    def _load_rows(self, x, f) -> tuple[np.ndarray, np.ndarray]:
        """(reduced rows (P, 4), -1 where fixed; values (P, 4)) of the point forces f at x,
        spread by the element shape functions."""
        e, coef = self._locate(x)
        return self._cw_red[e], coef * np.asarray(f, float)[:, None]

    def _add_loads(self, out: np.ndarray, x, f) -> np.ndarray:
        """`out` (a reduced vector) plus the point forces f at x, spread as in load_vector."""
        idx, vals = self._load_rows(x, f)
        for i, v in zip(idx, vals):  # load by load (np.add.at's order): an element's DOFs differ
            if i.min() >= 0:
                out[i] += v
            else:
                keep = i >= 0
                out[i[keep]] += v[keep]
        return out

    def _locate(self, x):
        x = np.atleast_1d(np.asarray(x, float))
        key = x.tobytes()
        hit = self._located.get(key)
        if hit is not None:
            return hit
        out = self._locate_uncached(x)
        if len(self._located) > 16:
            self._located.clear()
        self._located[key] = out
        return out

    def _locate_uncached(self, x):
        lo, hi = float(self._x[0]), float(self._x[-1])
        n_el = self._x.size - 1
        e = np.empty(x.size, dtype=int)
        coef = np.empty((x.size, 4))
        for p, xp in enumerate(x.tolist()):  # a few points per call: plain floats are fastest
            if not (lo - 1e-9 <= xp <= hi + 1e-9):
                raise DynamicsError(f"position x = {xp!r} m is off the line [{lo:g}, {hi:g}] m")
            k = min(max(bisect.bisect_right(self._xl, xp) - 1, 0), n_el - 1)
            xa, xb = self._xl[k], self._xl[k + 1]
            xi = (xp - xa) / (xb - xa)
            x2, x3, L = xi * xi, xi * xi * xi, self._cw_L0l[k]
            e[p] = k
            coef[p] = (1 - 3 * x2 + 2 * x3, L * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3,
                       L * (x3 - x2))  # cubic Hermite, slopes scaled by L0 (ancf.py)
        return e, coef

    def _interp(self, vec_red, x, static=None):
        e, coef = self._locate(x)
        idx = self._cw_red[e]
        vals = np.where(idx >= 0, vec_red[np.maximum(idx, 0)], 0.0)
        out = np.einsum("pa,pa->p", coef, vals)
        if static is not None:
            out += np.einsum("pa,pa->p", coef, static[self._cw_full[e]])
        return out

    # --- state ---------------------------------------------------------------------------------
    def initialize(self, x=(), f=()) -> None:
        """Time 0: static equilibrium under vertical forces f at x (the pantographs' static
        uplift), droppers slackened where that load compresses them."""
        F = self.load_vector(x, f) if len(x) else np.zeros(self.n_dofs)
        slack = np.zeros(self.k_d.size, bool)
        lu = BandedCholesky(self.K)
        Zk = lu.solve(self.B.toarray()) if self.B.shape[1] else np.zeros((self.n_dofs, 0))
        BtZ = self.Bt @ Zk
        for _ in range(self.options.max_active_set_iterations):
            idx = np.nonzero(slack)[0]
            y = lu.solve(F + self._b(idx, self.N0[idx]))
            u = self._woodbury(y, Zk, BtZ, self.k_d, slack)
            new = self.N0 + self.k_d * self._bt(u) < 0.0
            if np.array_equal(new, slack):
                break
            slack = new
        zeros = np.zeros(self.n_dofs)
        self._state = CatenaryState(time=0.0, u=u, v=zeros.copy(), a=zeros.copy(), slack=slack)
        self._last = (np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(f, float)))
        self.prepare_step(self.options.time_step_s)

    def prepare_step(self, dt: float) -> None:
        """What every step of length dt needs, made now rather than in the first step (the
        factorisation and the unit-load responses: 0.3 s at EN 50318; the compiled kernels'
        load, ~0.5-1.3 s, where they are on), so that a run's set-up, not its stepping, carries
        it (as the FMU's static start does with its first prediction)."""
        self.operator(dt)
        self._kernels_loaded()

    def get_state(self) -> CatenaryState:
        return self._require().copy()

    def set_state(self, state: CatenaryState) -> None:
        if state.u.shape != (self.n_dofs,):
            raise DynamicsError(f"state of {state.u.shape} DOFs does not fit this model "
                                f"({self.n_dofs} DOFs)")
        self._state = state.copy()

    def _require(self) -> CatenaryState:
        if self._state is None:
            raise DynamicsError("initialize() must be called before stepping or reading outputs")
        return self._state

    @property
    def time(self) -> float:
        return self._require().time

    @property
    def slack(self) -> np.ndarray:
        return self._require().slack.copy()

    def dropper_forces(self) -> np.ndarray:
        st = self._require()
        return np.where(st.slack, 0.0, self.N0 + self.k_d * self._bt(st.u))

    # --- outputs -------------------------------------------------------------------------------
    def wire_height(self, x) -> np.ndarray:
        """Absolute contact-wire height at x [m]."""
        return self._interp(self._require().u, x, static=self.setup.q)

    def wire_velocity(self, x) -> np.ndarray:
        """Vertical velocity of the contact wire at x [m/s]."""
        return self._interp(self._require().v, x)

    def support_uplift(self) -> np.ndarray:
        """Vertical displacement of the contact wire at every support (steady arm) from its
        static position [m] (0 where the support is rigid)."""
        u = self._require().u
        return np.where(self._support_held, u[self._support_at], 0.0)

    # --- stepping ------------------------------------------------------------------------------
    def step(self, dt: float, x0, x1, f0, f1) -> None:
        """Advance by dt with loads moving linearly from x0 to x1 and forces ramping from f0 to
        f1 (arrays, one entry per load); split into equal sub-steps of at most time_step_s."""
        x0, x1 = np.atleast_1d(np.asarray(x0, float)), np.atleast_1d(np.asarray(x1, float))
        f0, f1 = np.atleast_1d(np.asarray(f0, float)), np.atleast_1d(np.asarray(f1, float))
        n = max(1, math.ceil(dt / self.options.time_step_s - 1e-9))
        h = dt / n
        for i in range(n):
            s0, s1 = i / n, (i + 1) / n
            xa, xb = x0 + (x1 - x0) * s0, x0 + (x1 - x0) * s1
            fa, fb = f0 + (f1 - f0) * s0, f0 + (f1 - f0) * s1
            self._last = (xa, fa)
            tries = self.options.max_active_set_iterations
            for k in range(tries):
                if self.commit(self.predict(h, xb, fa, xa), fb, force=k == tries - 1):
                    break

    def _step_inputs(self, dt: float, x1, f0, x0):
        """(state, x1, f0, x0) of a step, checked and as arrays; x0 None: the last positions
        (and x1 when their count differs)."""
        if not (dt > 0 and math.isfinite(dt)):
            raise DynamicsError(f"step: expected a positive step length, got {dt!r}")
        st = self._require()
        x1 = np.atleast_1d(np.asarray(x1, float))
        f0 = np.atleast_1d(np.asarray(f0, float))
        x0 = self._last[0] if x0 is None else np.atleast_1d(np.asarray(x0, float))
        if x0.shape != x1.shape:
            x0 = x1
        return st, x1, f0, x0

    def predict(self, dt: float, x1, f0, x0=None, loaded=None) -> Prediction:
        """One integration step's response to its end forces, with the loads going from x0 (the
        last positions if None) with forces f0 to x1 with forces f1 still unknown. `loaded`
        (bool per load, default all) marks the loads that may carry an end force: the others
        get no compliance column (saves a solve each) and must end the step with zero force."""
        st, x1, f0, x0 = self._step_inputs(dt, x1, f0, x0)
        op = self.operator(dt)
        if (loaded is None or np.all(loaded)) and x1.size and self._fe_band(op) is not None:
            return self._fe_predict(st, op, dt, x1, f0, x0)
        g, b = self.gamma, self.nb
        loaded = np.ones(x1.size, bool) if loaded is None else np.asarray(loaded, bool)
        P4, Y0 = self._base_solve(st, op, dt, x0, x1, f0, loaded)
        slack = st.slack
        if slack.any():
            # the slack droppers' static forces N0_s + k_s b_s.u_c on the free column and their
            # stiffness removed from S (Woodbury), in one product: with Z_s = S^-1 B_s and
            # C = (N0_s + k_s b_s.u_c) e_1^T, Y = Y0 + Z_s [C + W_s (B_s^T Y0 + B_s^T Z_s C)],
            # W_s = (diag(1/w_s) - B_s^T Z_s)^-1 cached per slack set
            sidx, Zs, inv_small, BtZs = self._slack_tables(op, slack)
            C = np.zeros((sidx.size, Y0.shape[1]))
            C[:, 0] = self.N0[sidx] + self.k_d[sidx] * self._bt(P4[4], sidx)
            Y = _plus_product(Y0, Zs, C + inv_small @ (self._bt(Y0, sidx) + BtZs @ C))
        else:
            Y = Y0
        a0 = Y[:, 0]
        all_loaded = Y.shape[1] == 1 + x1.size
        if all_loaded:
            Za = Y[:, 1:]
        else:
            Za = np.zeros((self.n_dofs, x1.size))
            Za[:, loaded] = Y[:, 1:]
        e, coef = self._locate(x1)
        idx = self._cw_red[e]
        fixed = idx < 0
        # the reduced vectors' values at the load points, gathered once: the rows u_hat, v_hat
        # of P4 (2, P) and the columns a0, S^-1 unit loads of Y (P, 1 + loaded)
        YP = Y[np.maximum(idx, 0)]
        PP = P4[:2][:, np.maximum(idx, 0)]
        if fixed.any():
            YP[fixed] = 0.0
            PP[:, fixed] = 0.0
        at_Y = np.einsum("pa,pak->pk", coef, YP)
        at_P = np.einsum("pa,kpa->kp", coef, PP)
        at_a0 = at_Y[:, 0]
        if all_loaded:
            at_Za = at_Y[:, 1:]
        else:
            at_Za = np.zeros((x1.size, x1.size))
            at_Za[:, loaded] = at_Y[:, 1:]
        static = np.einsum("pa,pa->p", coef, self.setup.q[self._cw_full[e]])
        # the step's free end (f1 = 0) u_hat + b dt^2 a0, v_hat + g dt a0, read at the loads and
        # the droppers only (no full vectors); the droppers' elongations as an affine map of f1
        bdt2, gdt = b * dt * dt, g * dt
        bY = self._bt(Y)  # b^T a0 and b^T Z_a (loaded columns)
        bt_free = self._bt(P4[0]) + bdt2 * bY[:, 0]
        if all_loaded:
            bt_Za = bdt2 * bY[:, 1:]
        else:
            bt_Za = np.zeros((self.k_d.size, x1.size))
            bt_Za[:, loaded] = bdt2 * bY[:, 1:]
        return Prediction(dt=dt, x1=x1, w_free=static + at_P[0] + bdt2 * at_a0,
                          v_free=at_P[1] + gdt * at_a0, G=bdt2 * at_Za, H=gdt * at_Za,
                          _parts=(st, P4, None, a0, Za, x1, bt_free, bt_Za))

    def _base_solve(self, st, op, dt, x0, x1, f0, loaded):
        """The slack-independent part of a step: the predictors and S^-1 [F_alpha - M (a_m a) -
        C v_c - K u_c, unit loads at x1], cached so that trying another set of slack droppers
        (active-set iteration) costs no solve. Returns (P, Y): P the rows u_hat, v_hat, the
        product's argument, x_m / c_m and u_c (one small matrix times the state's (3, n) block);
        Y the free response and one column per loaded load."""
        key = (dt, x0.tobytes(), x1.tobytes(), f0.tobytes(), loaded.tobytes())
        cached = self._base
        if cached is not None and cached[1] == key and (
                cached[0] is st or _same_motion(cached[0], st)):
            return cached[2]
        af = self.af
        n_l = int(loaded.sum())
        Kr = self._fe_band(op)
        if Kr is not None:  # the same in one compiled call (fe_free)
            P = np.empty((5, self.n_dofs))
            Y = np.empty((self.n_dofs, 1 + n_l), order="F")
            l_idx, l_val = self._load_rows(x0, af * f0)
            modal_kernels.fe_free(_motion(st), op.predictors, Kr, op.lu.band, op.lu.rdiag,
                                  l_idx.ravel(), l_val.ravel(), P, Y[:, 0])
            if n_l:
                self._unit_columns(op, x1, loaded, n_l, Y)
        else:
            P = op.predictors @ _motion(st)
            # S^-1 [af F - M x_m - K (u_c + beta v_c)] with one sparse product: M = (S - c_k K)
            # / c_m, so it is S^-1 [af F + K (c_k x_m / c_m - u_c - beta v_c)] - x_m / c_m (row
            # 2 of P is that argument, row 3 x_m / c_m)
            rhs = self.K @ P[2]
            if x0.size:
                self._add_loads(rhs, x0, af * f0)
            if op.W is None:
                cols = np.empty((self.n_dofs, 1 + n_l), order="F")
                cols[:, 0] = rhs
                for k, xk in enumerate(x1[loaded]):
                    cols[:, k + 1] = self.load_vector([xk], [1.0 - af])
                Y = op.lu.solve(cols)
            else:  # the unit loads' responses from the precomputed S^-1 e_j: one solve
                Y = np.empty((self.n_dofs, 1 + n_l), order="F")
                Y[:, 0] = op.lu.solve(rhs, overwrite=True)  # rhs is this step's own
                self._unit_columns(op, x1, loaded, n_l, Y)
            Y[:, 0] -= P[3]
        out = (P, Y)
        # keyed by the state (identity, or equal motion after a rollback: a master's trial steps
        # of one step from a restored state then cost no new solve)
        self._base = (st, key, out)
        return out

    def _fe_predict(self, st, op: _Operator, dt: float, x1, f0, x0) -> Prediction:
        """`predict` of loads that all may carry force, with the compiled kernels: the free solve
        (`_base_solve` without the loads' columns, fe_free) and the rest (the loads' unit
        responses, the slack droppers' Woodbury correction, the values at the loads, the
        droppers' elongations) as one call (fe_numba.fe_predict): the numbers of the numpy path
        to round-off."""
        L = x1.size
        P, Y0 = self._base_solve(st, op, dt, x0, x1, f0, np.zeros(L, bool))  # no load column
        if st.slack.any():
            sidx, Zs, inv_small, BtZs = self._slack_tables(op, st.slack)
        else:
            if self._fe_no_slack is None:
                self._fe_no_slack = (np.zeros(0, np.int64), np.zeros((self.n_dofs, 0), order="F"),
                                     np.zeros((0, 0)), np.zeros((0, 0)))
            sidx, Zs, inv_small, BtZs = self._fe_no_slack
        e, coef = self._locate(x1)
        for k in e.tolist():  # a lazy model's unit-load responses solved where its loads go
            if k not in op.units_ready:
                op.W.cols(np.maximum(self._cw_col[k], 0))
                op.units_ready.add(k)
        D = self.k_d.size
        Y = np.empty((self.n_dofs, 1 + L), order="F")
        w_free, v_free, G, H = np.empty(L), np.empty(L), np.empty((L, L)), np.empty((L, L))
        bt_free, bt_Za = np.empty(D), np.empty((D, L))
        modal_kernels.fe_predict(P, Y0[:, 0], op.W.A, self._cw_col[e], 1.0 - self.af, sidx, Zs,
                                 inv_small, BtZs, self.N0, self.k_d, self._b_idx, self._b_val,
                                 self._cw_red[e], coef, self._cw_q[e], self.nb * dt * dt,
                                 self.gamma * dt, Y, w_free, v_free, G, H, bt_free, bt_Za)
        return Prediction(dt=dt, x1=x1, w_free=w_free, v_free=v_free, G=G, H=H,
                          _parts=(st, P, None, Y[:, 0], Y[:, 1:], x1, bt_free, bt_Za))

    def _fe_commit(self, pred: Prediction, f1: np.ndarray, force: bool) -> bool:
        """`commit` with the compiled kernels: the slack test and the end motion as one call
        (fe_numba.fe_commit), for a prediction of either path."""
        st, P, _, a0, Za, x1, bt_free, bt_Za = pred._parts
        dt = pred.dt
        slack = np.empty(self.k_d.size, bool)
        X = np.empty((3, self.n_dofs))
        if not modal_kernels.fe_commit(bt_free, bt_Za, f1, self.k_d, self.N0, st.slack,
                                       bool(force), P, np.ascontiguousarray(a0),
                                       Za if Za.flags.f_contiguous else np.ascontiguousarray(Za),
                                       self.nb * dt * dt, self.gamma * dt, slack, X):
            self._state = replace(st, slack=slack)
            return False
        self._state = self._next_state(st, dt, X[0], X[1], X[2], slack, x1, f1)
        self._last = (x1, f1)
        return True

    def _unit_columns(self, op: _Operator, x1, loaded, n_l: int, Y: np.ndarray) -> None:
        """Y[:, 1:] = the loaded loads' unit responses at x1, from the precomputed S^-1 e_j."""
        e, coef = self._locate(x1 if n_l == x1.size else x1[loaded])
        jj = self._cw_col[e]
        w = np.where(jj >= 0, (1.0 - self.af) * coef, 0.0)
        for k in range(n_l):
            Y[:, k + 1] = op.W.cols(np.maximum(jj[k], 0)) @ w[k]

    def _kernels_loaded(self) -> bool:
        """Whether the compiled kernels are used: switched on and loaded (now, at the first
        use: the set `_KERNELS`, fe_numba.py here, modal_numba.py for the modal model), else
        (modal_kernels.load says why) the numpy step from here on."""
        if self.use_kernels and not modal_kernels.load(self._KERNELS):
            self.use_kernels = False
        return self.use_kernels

    def _fe_band(self, op: _Operator) -> np.ndarray | None:
        """K's band for the compiled free solve where it runs (kernels loaded, the unit loads'
        responses precomputed, K within S's band), else None (the numpy step)."""
        return (self._band_K(op) if op.W is not None and self._kernels_loaded() else None)

    def _band_K(self, op: _Operator) -> np.ndarray | None:
        """K in row band storage of S's half bandwidth (fe_numba.fe_free), made once; None
        where K reaches outside S's band or S is diagonal (then numpy's product)."""
        kd = op.lu.band.shape[0] - 1
        if self._Kr is None or self._Kr[0] != kd:
            K = self.K.tocoo()
            off = K.col - K.row
            Kr = None
            if kd >= 1 and (not off.size or np.abs(off).max() <= kd):
                Kr = np.zeros((self.n_dofs, 2 * kd + 1))
                np.add.at(Kr, (K.row, kd + off), K.data)
            self._Kr = (kd, Kr)
        return self._Kr[1]

    def commit(self, pred: Prediction, f1, force: bool = False) -> bool:
        """Take the predicted step with end forces f1. Returns False (and leaves the state as it
        was, with an updated guess of the slack droppers) when the step changed a dropper's
        state: predict again. force=True takes the step whatever the droppers did (the last
        active-set iteration)."""
        st = pred._parts[0]
        if st is not self._state:
            raise DynamicsError("commit() of a prediction made from another state")
        f1 = np.atleast_1d(np.asarray(f1, float))
        if f1.shape != pred.x1.shape:  # the compiled commit would read past the forces
            raise DynamicsError(f"commit: expected {pred.x1.size} end force(s), one per load of "
                                f"the prediction, got {f1.size}")
        if self._kernels_loaded():
            return self._fe_commit(pred, f1, force)
        slack = self._slack_after(pred, f1)
        x1, dt = pred._parts[5], pred.dt
        if not force and slack.tobytes() != st.slack.tobytes():
            self._state = replace(st, slack=slack)
            return False
        u1, v1, a1 = self._end_motion(pred, f1)
        self._state = self._next_state(st, dt, u1, v1, a1, slack, x1, f1)
        self._last = (x1, f1)
        return True

    def refine(self, pred: Prediction, f1) -> bool:
        """Check a prediction against likely end forces f1 without stepping: True if the droppers
        would keep the states the prediction assumed; else False, with the guess updated (predict
        again). Lets a master see a prediction whose slack droppers already fit its step."""
        st = pred._parts[0]
        slack = self._slack_after(pred, np.atleast_1d(np.asarray(f1, float)))
        if np.array_equal(slack, st.slack):
            return True
        self._state = replace(st, slack=slack)
        return False

    def _slack_after(self, pred: Prediction, f1: np.ndarray) -> np.ndarray:
        """Which droppers a step with end forces f1 leaves slack."""
        bt_free, bt_Za = pred._parts[6], pred._parts[7]
        return self.N0 + self.k_d * (bt_free + bt_Za @ f1) < 0.0

    def _next_state(self, st, dt, u1, v1, a1, slack, x1, f1) -> CatenaryState:
        return CatenaryState(time=st.time + dt, u=u1, v=v1, a=a1, slack=slack)

    def _end_motion(self, pred: Prediction, f1: np.ndarray):
        """(u1, v1, a1) of the step with end forces f1: rows of one (3, n) block, so the next
        step reads the state with one small product."""
        P, a0, Za = pred._parts[1], pred._parts[3], pred._parts[4]
        dt, b, g = pred.dt, self.nb, self.gamma
        X = np.empty((3, self.n_dofs))
        u1, v1, a1 = X
        np.dot(Za, f1, out=a1)
        a1 += a0
        np.multiply(a1, b * dt * dt, out=u1)
        u1 += P[0]
        np.multiply(a1, g * dt, out=v1)
        v1 += P[1]
        return u1, v1, a1

    # --- helpers -------------------------------------------------------------------------------
    def _bt(self, y: np.ndarray, idx=None) -> np.ndarray:
        """b_d . y for the droppers idx (all if None); y may be (n,) or (n, k)."""
        bi = self._b_idx if idx is None else self._b_idx[idx]
        bv = self._b_val if idx is None else self._b_val[idx]
        if y.ndim == 1:
            return np.einsum("dj,dj->d", y[bi], bv)
        return np.einsum("djk,dj->dk", y[bi], bv)

    def _b(self, idx, weights: np.ndarray) -> np.ndarray:
        """sum_d weights_d b_d over the droppers idx, as a reduced vector."""
        out = np.zeros(self.n_dofs)
        np.add.at(out, self._b_idx[idx].ravel(), (self._b_val[idx] * weights[:, None]).ravel())
        return out

    def _slack_tables(self, op: _Operator, slack: np.ndarray):
        """(indices, Z_s = S^-1 B_s, (diag(1/w_s) - B_s^T Z_s)^-1, B_s^T Z_s) of a set of slack
        droppers, cached per set: the set changes only every few steps."""
        key = slack.tobytes()
        hit = op.slack_tables.get(key)
        if hit is None:
            idx = np.nonzero(slack)[0]
            if op.Zc is None:
                Zs, BtZs = op.Z[:, idx], op.BtZ[np.ix_(idx, idx)]
            else:
                Zs = op.Zc.cols(idx)
                BtZs = self.Bt[idx] @ Zs
            hit = (idx, np.asfortranarray(Zs),
                   np.linalg.inv(np.diag(1.0 / op.d_slack[idx]) - BtZs), BtZs)
            if len(op.slack_tables) >= 64:
                op.slack_tables.clear()
            op.slack_tables[key] = hit
        return hit

    def _woodbury(self, Y, Z, BtZ, w, slack):
        """(S - B_s diag(w) B_s^T)^-1 r from Y = S^-1 r and Z = S^-1 B: the slack droppers'
        stiffness w removed (Woodbury identity)."""
        if not slack.any():
            return Y
        idx = np.nonzero(slack)[0]
        Zs = Z[:, idx]
        small = np.diag(1.0 / w[idx]) - BtZ[np.ix_(idx, idx)]
        BtY = self._bt(Y, idx)
        return Y + Zs @ np.linalg.solve(small, BtY)

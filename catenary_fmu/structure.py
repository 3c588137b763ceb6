"""The assembled structure: wires (ANCF elements), droppers, springs, lumped masses, constraints.

A `Structure` is topology and material only; geometry lives in the coordinate vector q and the
unstrained lengths L0 (all wire elements, wire by wire, then all droppers). Degrees of freedom are
numbered node * 2d + k: k < d the position, k >= d the slope (d = 2: x, z; d = 3: x, y, z).

`Structure.assemble(q, L0)` forms (seed Eq. 6) the internal-force vector F(q, L0) (wires, droppers,
springs), and on request the tangent K_C = dF/dq and K_L = dF/dL0 as sparse matrices; `weight(L0)`
is the gravity load and its L0-derivative; `mass_matrix(L0)` the consistent mass (seed Eq. 9).
Static equilibrium is F(q, L0) = weight + applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import ancf
from .dropper import dropper_forces

GRAVITY = 9.81  # m/s^2, standard value used by EN 50318 model descriptions (recalled)


@dataclass(frozen=True)
class Wire:
    """A chain of ANCF elements through `nodes` (global node indices, in order)."""

    name: str
    nodes: np.ndarray
    EA: float
    EI: float
    mass_per_m: float
    # None: the weight acts where it is (consistent nodal loads). Else (left, right, share):
    # element e's weight is carried at global nodes left[e] and right[e], share[e] of it at
    # left[e] (a wire straight between the nodes that hold it: line.CONTACT_WIRE_SHAPES)
    weight_carried_at: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(
        default=None, compare=False)

    @property
    def n_elements(self) -> int:
        return len(self.nodes) - 1


@dataclass(frozen=True)
class DropperSet:
    """Tension-only cables from `top` nodes (messenger) to `bottom` nodes (contact wire). Axial law
    N = EA (l - L0) / L0 if EA is given, else N = k (l - L0); N = 0 when l < L0 (slack)."""

    top: np.ndarray
    bottom: np.ndarray
    EA: float | None
    stiffness: float | None
    mass_per_m: float
    clamp_mass_top: float
    clamp_mass_bottom: float

    @property
    def count(self) -> int:
        return len(self.top)


@dataclass(frozen=True)
class Springs:
    """Linear springs to ground on single DOFs: force -k (q[dof] - rest)."""

    dof: np.ndarray
    stiffness: np.ndarray
    rest: np.ndarray


@dataclass(frozen=True)
class Structure:
    dim: int
    n_nodes: int
    wires: tuple[Wire, ...]
    droppers: DropperSet
    springs: Springs
    mass_nodes: np.ndarray  # lumped masses (steady arms, claws, clamps) at these nodes
    masses: np.ndarray
    fixed_dofs: np.ndarray  # rigid constraints (anchors, lateral registration)
    applied: np.ndarray  # constant external forces (balance weights), length n_dofs
    gravity: float = GRAVITY
    dof_labels: dict = field(default_factory=dict, compare=False)

    # --- numbering -----------------------------------------------------------------------------
    @property
    def ndpn(self) -> int:
        return 2 * self.dim

    @property
    def n_dofs(self) -> int:
        return self.n_nodes * self.ndpn

    @property
    def vertical(self) -> int:
        return self.dim - 1

    def pos_dof(self, node, comp):
        return np.asarray(node) * self.ndpn + comp

    def slope_dof(self, node, comp):
        return np.asarray(node) * self.ndpn + self.dim + comp

    @property
    def n_lengths(self) -> int:
        return sum(w.n_elements for w in self.wires) + self.droppers.count

    def length_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for w in self.wires:
            out[w.name] = slice(start, start + w.n_elements)
            start += w.n_elements
        out["droppers"] = slice(start, start + self.droppers.count)
        return out

    def element_dofs(self, wire: Wire) -> np.ndarray:
        """(E, 4d) global DOFs of every element of a wire, ordered as ancf's e = [r_i, r'_i, r_j, r'_j]."""
        n = self.ndpn
        a, b = wire.nodes[:-1], wire.nodes[1:]
        k = np.arange(n)
        return np.concatenate([a[:, None] * n + k, b[:, None] * n + k], axis=1)

    def describe_dof(self, dof: int) -> str:
        node, k = divmod(int(dof), self.ndpn)
        axes = "xyz" if self.dim == 3 else "xz"
        what = (f"{axes[k]} position" if k < self.dim else f"{axes[k - self.dim]} slope")
        return f"{self.dof_labels.get(node, f'node {node}')}, {what}"

    # --- element views -------------------------------------------------------------------------
    def element_coordinates(self, q: np.ndarray, wire: Wire) -> np.ndarray:
        return q[self.element_dofs(wire)].reshape(-1, 4, self.dim)

    # --- assembly ------------------------------------------------------------------------------
    def assemble(self, q: np.ndarray, L0: np.ndarray, tangent: bool = True,
                 bilateral_droppers: bool = False) -> "Assembly":
        """Internal forces F(q, L0) and, with tangent=True, K_C = dF/dq and K_L = dF/dL0."""
        N, nL = self.n_dofs, self.n_lengths
        F = np.zeros(N)
        rows, cols, vals = [], [], []
        lrows, lcols, lvals = [], [], []
        slices = self.length_slices()
        axial = {}
        for w in self.wires:
            dofs = self.element_dofs(w)
            sl = slices[w.name]
            res = ancf.internal_forces(q[dofs].reshape(-1, 4, self.dim), L0[sl], w.EA, w.EI,
                                       tangent=tangent)
            np.add.at(F, dofs, res.Q.reshape(dofs.shape))
            axial[w.name] = res
            if tangent:
                nd = dofs.shape[1]
                rows.append(np.repeat(dofs, nd, axis=1).ravel())
                cols.append(np.tile(dofs, (1, nd)).ravel())
                vals.append(res.K.ravel())
                lrows.append(dofs.ravel())
                lcols.append(np.repeat(np.arange(sl.start, sl.stop), nd))
                lvals.append(res.KL.ravel())
        dr = self.droppers
        if dr.count:
            d = self.dim
            top = self.pos_dof(dr.top[:, None], np.arange(d))
            bot = self.pos_dof(dr.bottom[:, None], np.arange(d))
            sl = slices["droppers"]
            out = dropper_forces(q[top], q[bot], L0[sl], dr.EA, dr.stiffness,
                                 bilateral=bilateral_droppers)
            np.add.at(F, top, out.f_top)
            np.add.at(F, bot, -out.f_top)
            axial["droppers"] = out.N
            if tangent:
                dofs = np.concatenate([top, bot], axis=1)
                Kb = out.K  # (D, d, d)
                Kd = _bar_block(Kb)
                nd = 2 * d
                rows.append(np.repeat(dofs, nd, axis=1).ravel())
                cols.append(np.tile(dofs, (1, nd)).ravel())
                vals.append(Kd.ravel())
                lrows.append(dofs.ravel())
                lcols.append(np.repeat(np.arange(sl.start, sl.stop), nd))
                lvals.append(np.concatenate([out.dN_dL0[:, None] * out.n,
                                             -out.dN_dL0[:, None] * out.n], axis=1).ravel())
        else:
            axial["droppers"] = np.zeros(0)
        spr = self.springs
        if spr.dof.size:
            np.add.at(F, spr.dof, spr.stiffness * (q[spr.dof] - spr.rest))
            if tangent:
                rows.append(spr.dof)
                cols.append(spr.dof)
                vals.append(spr.stiffness)
        K = KL = None
        if tangent:
            K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(N, N))
            KL = sp.csr_matrix((np.concatenate(lvals), (np.concatenate(lrows),
                                                        np.concatenate(lcols))), shape=(N, nL))
        return Assembly(F=F, K=K, KL=KL, axial=axial)

    def weight(self, L0: np.ndarray):
        """Gravity load (N,) (vertical, negative) and its L0-derivative (sparse N x n_lengths)."""
        N, v, g = self.n_dofs, self.vertical, self.gravity
        W = np.zeros(N)
        rows, cols, vals = [], [], []
        slices = self.length_slices()
        for w in self.wires:
            sl = slices[w.name]
            if w.weight_carried_at is not None:
                left, right, share = w.weight_carried_at
                lv, rv = self.pos_dof(left, v), self.pos_dof(right, v)
                weight = g * w.mass_per_m * L0[sl]
                np.add.at(W, lv, -share * weight)
                np.add.at(W, rv, -(1.0 - share) * weight)
                idx = np.arange(sl.start, sl.stop)
                rows += [lv, rv]
                cols += [idx, idx]
                vals += [-g * w.mass_per_m * share, -g * w.mass_per_m * (1.0 - share)]
                continue
            Wa, dWa = ancf.weight_coefficients(L0[sl], w.mass_per_m)
            dofs = self.element_dofs(w).reshape(-1, 4, self.dim)[:, :, v]
            np.add.at(W, dofs, -g * Wa)
            rows.append(dofs.ravel())
            cols.append(np.repeat(np.arange(sl.start, sl.stop), 4))
            vals.append((-g * dWa).ravel())
        dr = self.droppers
        if dr.count:
            sl = slices["droppers"]
            half = 0.5 * dr.mass_per_m * L0[sl]
            top, bot = self.pos_dof(dr.top, v), self.pos_dof(dr.bottom, v)
            np.add.at(W, top, -g * (half + dr.clamp_mass_top))
            np.add.at(W, bot, -g * (half + dr.clamp_mass_bottom))
            idx = np.arange(sl.start, sl.stop)
            rows += [top, bot]
            cols += [idx, idx]
            vals += [np.full(idx.size, -0.5 * g * dr.mass_per_m)] * 2
        np.add.at(W, self.pos_dof(self.mass_nodes, v), -g * self.masses)
        dW = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(N, self.n_lengths))
        return W, dW

    def mass_matrix(self, L0: np.ndarray) -> sp.csr_matrix:
        """Consistent wire masses + lumped dropper, clamp and support masses (seed Eq. 9)."""
        N, d = self.n_dofs, self.dim
        rows, cols, vals = [], [], []
        slices = self.length_slices()
        for w in self.wires:
            dofs = self.element_dofs(w)
            Me = ancf.mass_matrices(L0[slices[w.name]], w.mass_per_m, d)
            nd = dofs.shape[1]
            rows.append(np.repeat(dofs, nd, axis=1).ravel())
            cols.append(np.tile(dofs, (1, nd)).ravel())
            vals.append(Me.ravel())
        lumped = np.zeros(N)
        dr = self.droppers
        if dr.count:
            half = 0.5 * dr.mass_per_m * L0[slices["droppers"]]
            for k in range(d):
                np.add.at(lumped, self.pos_dof(dr.top, k), half + dr.clamp_mass_top)
                np.add.at(lumped, self.pos_dof(dr.bottom, k), half + dr.clamp_mass_bottom)
        for k in range(d):
            np.add.at(lumped, self.pos_dof(self.mass_nodes, k), self.masses)
        rows.append(np.arange(N))
        cols.append(np.arange(N))
        vals.append(lumped)
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(N, N))


def _bar_block(Kb: np.ndarray) -> np.ndarray:
    """[[K, -K], [-K, K]] for every dropper, shape (D, 2d, 2d)."""
    return np.concatenate([np.concatenate([Kb, -Kb], axis=2),
                           np.concatenate([-Kb, Kb], axis=2)], axis=1)


@dataclass(frozen=True)
class Assembly:
    """F: internal forces (N,); K: dF/dq; KL: dF/dL0; axial: per wire its `ancf.ElementResponse`
    (element forces, Gauss-point axial forces and tangents), for the droppers their axial forces."""

    F: np.ndarray
    K: sp.csr_matrix | None
    KL: sp.csr_matrix | None
    axial: dict

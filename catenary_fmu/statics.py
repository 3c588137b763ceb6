"""Static analysis: form-finding of a line, equilibrium from given lengths, elasticity.

Call order: `form_find(line, MeshOptions())` -> `CatenaryStatics` (the found geometry, the
unstrained lengths, the support preloads and the analysis model) -> its reports
(`dropper_lengths()`, `contact_wire_heights()`, `tensions()`, `elasticity(...)`) and
`verify()`, which solves the static equilibrium again from the found lengths alone.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .catenary import CW, MW, CatenaryModel, MeshOptions, build_catenary
from .formfinding import FormFindingError, NewtonOptions, solve_form_finding
from .line import LineDefinition
from .structure import Structure

log = logging.getLogger(__name__)


class StaticSolveError(RuntimeError):
    """Static equilibrium could not be found."""


def solve_equilibrium(structure: Structure, q0: np.ndarray, L0: np.ndarray,
                      options: NewtonOptions = NewtonOptions(), extra_force=None):
    """Static equilibrium F(q, L0) = W(L0) + applied (+ extra_force) with the lengths given, the
    fixed DOFs held at their values in q0 and tension-only droppers. Newton with backtracking.
    Returns (q, iterations, max residual)."""
    s = structure
    free = np.setdiff1d(np.arange(s.n_dofs), s.fixed_dofs)
    W, _ = s.weight(L0)
    load = W + s.applied + (0.0 if extra_force is None else extra_force)
    q = q0.astype(float).copy()

    def residual(qq):
        return s.assemble(qq, L0, tangent=False).F - load

    R = residual(q)
    res = float(np.abs(R[free]).max())
    for it in range(1, options.max_iterations + 1):
        K = s.assemble(q, L0, tangent=True).K.tocsc()[free][:, free]
        dq = spla.spsolve(K, -R[free])
        if not np.all(np.isfinite(dq)):
            raise StaticSolveError("static stiffness matrix is singular: some part of the "
                                   "structure is not held")
        alpha = 1.0
        for _ in range(30):  # backtracking on the residual norm
            trial = q.copy()
            trial[free] += alpha * dq
            Rt = residual(trial)
            if np.linalg.norm(Rt[free]) < np.linalg.norm(R[free]) or alpha < 1e-6:
                break
            alpha *= 0.5
        q, R = trial, Rt
        res = float(np.abs(R[free]).max())
        step = float(alpha * np.abs(dq).max())
        if res < options.force_tolerance_N and step < 1e3 * options.length_tolerance_m:
            return q, it, res
    raise StaticSolveError(f"static equilibrium not found in {options.max_iterations} "
                           f"iterations (largest residual {res:.3e} N)")


@dataclass(frozen=True)
class CatenaryStatics:
    """A form-found catenary. `model.structure` is the analysis model: its springs carry the found
    preloads, so q is its static equilibrium with the lengths L0."""

    model: CatenaryModel
    q: np.ndarray
    L0: np.ndarray
    support_force_dofs: np.ndarray
    support_forces: np.ndarray
    iterations: int
    residual_history: tuple[float, ...]

    @property
    def line(self) -> LineDefinition:
        return self.model.line

    @property
    def structure(self) -> Structure:
        return self.model.structure

    # --- reports -------------------------------------------------------------------------------
    def dropper_lengths(self) -> list[list[float]]:
        """Unstrained dropper lengths per span [m]."""
        L = self.L0[self.structure.length_slices()["droppers"]]
        return self._per_span(L)

    def contact_wire_heights(self, q: np.ndarray | None = None) -> list[list[float]]:
        """Contact-wire height at every dropper relative to the supports' design height, per span."""
        q = self.q if q is None else q
        m = self.model
        z = q[m.dof(CW, m.dropper_index, m.z)] - self.line.contact_wire_height_m
        return self._per_span(z)

    def target_heights(self) -> list[list[float]]:
        return [list(map(float, t)) for t in self.line.presag_targets_m()]

    def messenger_heights(self) -> np.ndarray:
        m = self.model
        return self.q[m.dof(MW, np.arange(m.n_grid), m.z)]

    def contact_wire_profile(self, q: np.ndarray | None = None) -> np.ndarray:
        q = self.q if q is None else q
        m = self.model
        return q[m.dof(CW, np.arange(m.n_grid), m.z)]

    def tensions(self) -> dict:
        """Tension of each wire [N]. `horizontal_*`: the horizontal section force transmitted
        through every node (the design tension: constant along a wire in equilibrium, since no
        horizontal load acts between its ends); `axial_*`: the axial force at the Gauss points,
        which also carries the bending shear's share near kinks (supports, droppers)."""
        asm = self.structure.assemble(self.q, self.L0, tangent=False)
        out = {}
        for w, spec in zip(self.structure.wires, (self.line.contact_wire,
                                                  self.line.messenger_wire)):
            res = asm.axial[w.name]
            section = res.Q[:, 2, :-1]  # force the element exerts on its right node, horizontal
            horiz = np.linalg.norm(section, axis=-1)
            out[w.name] = {"design_N": spec.tension_N,
                           "horizontal_N": float(horiz.mean()),
                           "horizontal_min_N": float(horiz.min()),
                           "horizontal_max_N": float(horiz.max()),
                           "axial_min_N": float(res.N.min()),
                           "axial_max_N": float(res.N.max())}
        dN = asm.axial["droppers"]
        out["droppers"] = {"min_N": float(dN.min()), "max_N": float(dN.max())}
        return out

    def max_height_error(self, q: np.ndarray | None = None) -> float:
        got = np.concatenate([np.asarray(h) for h in self.contact_wire_heights(q)])
        want = np.concatenate([np.asarray(h) for h in self.target_heights()])
        return float(np.abs(got - want).max())

    def verify(self) -> "VerifiedStatics":
        """Static equilibrium again from the found unstrained lengths alone, started from the
        taut-string guess (not from the found coordinates): the geometry it returns must be
        the found one."""
        q0, _ = self.model.initial_guess()
        q0[self.structure.fixed_dofs] = self.q[self.structure.fixed_dofs]
        q, it, res = solve_equilibrium(self.structure, q0, self.L0)
        return VerifiedStatics(q=q, iterations=it, max_residual_N=res,
                               max_height_error_m=self.max_height_error(q),
                               max_coordinate_change_m=float(np.abs(q - self.q).max()))

    # --- elasticity ----------------------------------------------------------------------------
    def elasticity(self, x: np.ndarray) -> np.ndarray:
        """Static uplift of the contact wire per unit upward force at each x [m/N]: the tangent
        (small-force) elasticity e(x) = N(x)^T K_T^-1 N(x) at the found configuration."""
        s = self.structure
        free = np.setdiff1d(np.arange(s.n_dofs), s.fixed_dofs)
        K = s.assemble(self.q, self.L0, tangent=True).K.tocsc()[free][:, free]
        loads = self.point_load_vectors(np.asarray(x, float))
        lu = spla.splu(K)
        u = lu.solve(loads[free].toarray())
        disp = np.zeros((s.n_dofs, u.shape[1]))
        disp[free] = u
        return np.einsum("ij,ij->j", loads.toarray(), disp)

    def point_load_vectors(self, x: np.ndarray) -> sp.csc_matrix:
        """Unit vertical loads on the contact wire at each x spread by the shape functions,
        one column per x (N, len(x))."""
        from .ancf import shape_coefficients
        s, m = self.structure, self.model
        w = s.wires[CW]
        e = np.clip(np.searchsorted(m.x, x, side="right") - 1, 0, m.n_grid - 2)
        L = self.L0[s.length_slices()[w.name]][e]
        xi = (x - m.x[e]) / (m.x[e + 1] - m.x[e])
        coef = shape_coefficients(xi[:, None], L)[:, 0, :]  # (P, 4)
        dofs = s.element_dofs(w)[e].reshape(-1, 4, s.dim)[:, :, s.vertical]
        cols = np.repeat(np.arange(x.size), 4)
        return sp.csc_matrix((coef.ravel(), (dofs.ravel(), cols)), shape=(s.n_dofs, x.size))

    def elasticity_profile(self, span: int | None = None, points_per_span: int = 101):
        """(x, elasticity m/N) along one span (default: the middle one)."""
        xs = self.line.support_x_m
        k = self.line.n_spans // 2 if span is None else span
        x = np.linspace(xs[k], xs[k + 1], points_per_span)
        return x, self.elasticity(x)

    # --- helpers -------------------------------------------------------------------------------
    def _per_span(self, values: np.ndarray) -> list[list[float]]:
        spans = self.model.dropper_span
        return [[float(v) for v in values[spans == k]] for k in range(self.line.n_spans)]


@dataclass(frozen=True)
class VerifiedStatics:
    q: np.ndarray
    iterations: int
    max_residual_N: float
    max_height_error_m: float
    max_coordinate_change_m: float


def uniformity(elasticity: np.ndarray) -> float:
    """Non-uniformity of the elasticity (e_max - e_min) / (e_max + e_min) (EN 50119 practice,
    recalled), as a fraction."""
    e = np.asarray(elasticity)
    return float((e.max() - e.min()) / (e.max() + e.min()))


def form_find(line: LineDefinition, options: MeshOptions = MeshOptions(),
              newton: NewtonOptions = NewtonOptions()) -> CatenaryStatics:
    """Form-finding of a line (seed Eq. 5-8) -> the static configuration with the designed
    tensions and pre-sag, and the analysis model that holds it."""
    model = build_catenary(line, options)
    problem = model.form_finding_problem()
    sol = solve_form_finding(problem, newton)
    dN = model.structure.assemble(sol.q, sol.L0, tangent=False, bilateral_droppers=True)
    compressed = np.nonzero(dN.axial["droppers"] <= 0.0)[0]
    if compressed.size:
        j = int(compressed[0])
        raise FormFindingError(
            f"{len(compressed)} dropper(s) would have to push to hold the designed geometry, "
            f"first at x = {model.x[model.dropper_index[j]]:.2f} m (force "
            f"{dN.axial['droppers'][j]:.1f} N); reduce the pre-sag or check the dropper positions")
    analysis = model.with_support_forces(sol.q, problem.force_dofs, sol.support_forces)
    log.info("form-finding of %s converged in %d iterations (residual %.2e N)", line.name,
             sol.iterations, sol.max_residual_N)
    return CatenaryStatics(model=analysis, q=sol.q, L0=sol.L0,
                           support_force_dofs=problem.force_dofs,
                           support_forces=sol.support_forces, iterations=sol.iterations,
                           residual_history=sol.residual_history)

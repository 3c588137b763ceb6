"""Form-finding (seed Eq. 5-8): nodal coordinates and unstrained lengths found together.

The static equilibrium F(q, L0) = W(L0) + P of every degree of freedom is one equation each. Some
coordinates are *prescribed* by the design (seed Eq. 8, "constrained displacements imposed by the
design specification"): every node's x, the contact-wire heights at the droppers (pre-sag), the
wire heights and lateral positions at the supports. Each prescribed coordinate frees one other
unknown that balances its equation: an unstrained length (wire elements balance the x equations so
that the wire carries its design tension; droppers balance the contact-wire heights) or a support
force (steady-arm and messenger-support preloads, anchor reactions). Newton's method on

    R(q_free, L0, f) = F(q, L0) - W(L0) - P - B f = 0
    [K_C[:, free] | K_L - dW/dL0 | -B] [dq, dL0, df] = -R          (seed Eq. 7-8)

The droppers are kept bilateral during the iteration (a slack dropper has no length column);
a dropper left in compression at the solution is reported as a design that cannot be built.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .structure import Springs, Structure

log = logging.getLogger(__name__)


class FormFindingError(RuntimeError):
    """Form-finding did not converge, or its solution is not a buildable catenary."""


@dataclass(frozen=True)
class FormFindingProblem:
    """The structure, a starting point, and which coordinates the design prescribes.

    q0: starting coordinates (N,); the prescribed entries hold their target values.
    L0: starting unstrained lengths (n_lengths,).
    prescribed: DOFs fixed at their target (every length unknown and every force unknown
        balances one of them, so len(prescribed) = n_lengths + len(force_dofs)).
    force_dofs: the prescribed DOFs whose equation is balanced by an unknown force (support
        preload or reaction) rather than by a length. The structure's springs exert no force
        during form-finding: on a force DOF the unknown is their preload, elsewhere they are
        unloaded in the found configuration.
    """

    structure: Structure
    q0: np.ndarray
    L0: np.ndarray
    prescribed: np.ndarray
    force_dofs: np.ndarray


@dataclass(frozen=True)
class FormFindingSolution:
    q: np.ndarray
    L0: np.ndarray
    support_forces: np.ndarray  # upward/outward force on the structure at each force DOF
    iterations: int
    residual_history: tuple[float, ...]

    @property
    def max_residual_N(self) -> float:
        return self.residual_history[-1]


@dataclass(frozen=True)
class NewtonOptions:
    max_iterations: int = 40
    force_tolerance_N: float = 1e-5  # largest equilibrium residual accepted
    length_tolerance_m: float = 1e-9  # largest length/coordinate update accepted


def solve_form_finding(problem: FormFindingProblem,
                       options: NewtonOptions = NewtonOptions()) -> FormFindingSolution:
    s = problem.structure
    N = s.n_dofs
    prescribed = np.unique(problem.prescribed)
    force_dofs = np.asarray(problem.force_dofs, dtype=int)
    free = np.setdiff1d(np.arange(N), prescribed)
    n_unknowns = free.size + s.n_lengths + force_dofs.size
    if n_unknowns != N:
        raise FormFindingError(
            f"form-finding problem is not square: {N} equilibrium equations but {n_unknowns} "
            f"unknowns ({free.size} coordinates, {s.n_lengths} lengths, {force_dofs.size} forces)")
    # Springs carry no force of their own in form-finding: on a force DOF the unknown force is
    # theirs, elsewhere they are unloaded at the found configuration (their rest position is
    # placed there afterwards).
    structure = _without_springs(s, np.zeros(s.springs.dof.size, bool))
    B = sp.csr_matrix((np.ones(force_dofs.size), (force_dofs, np.arange(force_dofs.size))),
                      shape=(N, force_dofs.size))
    q, L0 = problem.q0.astype(float).copy(), problem.L0.astype(float).copy()
    f = np.zeros(force_dofs.size)
    history = []
    rhs_const = structure.applied
    for it in range(1, options.max_iterations + 1):
        asm = structure.assemble(q, L0, tangent=True, bilateral_droppers=True)
        W, dW = structure.weight(L0)
        R = asm.F - W - rhs_const - B @ f
        res = float(np.abs(R).max())
        history.append(res)
        J = sp.hstack([asm.K.tocsc()[:, free], (asm.KL - dW).tocsc(), -B.tocsc()]).tocsc()
        try:
            delta = spla.spsolve(J, -R)
        except RuntimeError as exc:  # singular factor
            raise FormFindingError(f"form-finding matrix is singular at iteration {it}: {exc}; "
                                   "check that every wire is held at both ends") from None
        if not np.all(np.isfinite(delta)):
            raise FormFindingError(f"form-finding matrix is singular at iteration {it}; check "
                                   "that every wire is held at both ends and every dropper has a "
                                   "positive length")
        dq, dL, df = np.split(delta, [free.size, free.size + s.n_lengths])
        # damp steps that would make a length non-positive
        scale = 1.0
        shrink = dL < 0
        if np.any(shrink):
            ratio = np.min(-0.5 * L0[shrink] / dL[shrink])
            scale = min(1.0, ratio)
        q[free] += scale * dq
        L0 += scale * dL
        f += scale * df
        step = max(float(np.abs(dq).max(initial=0.0)), float(np.abs(dL).max(initial=0.0)))
        log.debug("form-finding iteration %d: residual %.3e N, step %.3e", it, res, step)
        if res < options.force_tolerance_N and step < options.length_tolerance_m:
            break
    else:
        asm = structure.assemble(q, L0, tangent=False, bilateral_droppers=True)
        W, _ = structure.weight(L0)
        R = asm.F - W - rhs_const - B @ f
        worst = int(np.argmax(np.abs(R)))
        raise FormFindingError(
            f"form-finding did not converge in {options.max_iterations} iterations: the largest "
            f"residual is {abs(R[worst]):.3e} N in the equilibrium of {s.describe_dof(worst)} "
            f"(tolerance {options.force_tolerance_N:g} N); residuals by iteration: "
            + ", ".join(f"{r:.2e}" for r in history[-6:]))
    # final residual at the accepted point
    asm = structure.assemble(q, L0, tangent=False, bilateral_droppers=True)
    W, _ = structure.weight(L0)
    history.append(float(np.abs(asm.F - W - rhs_const - B @ f).max()))
    return FormFindingSolution(q=q, L0=L0, support_forces=f, iterations=it,
                               residual_history=tuple(history))


def _without_springs(s: Structure, keep: np.ndarray) -> Structure:
    sp_ = s.springs
    return replace(s, springs=Springs(dof=sp_.dof[keep], stiffness=sp_.stiffness[keep],
                                      rest=sp_.rest[keep]))

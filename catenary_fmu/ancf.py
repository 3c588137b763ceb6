"""ANCF cable/beam element for the contact and messenger wires (seed Eq. 1-5).

Gradient-deficient ANCF element (Gerstmayr & Shabana 2006; Shabana 2015, seed ref. [63]) in d = 2
(x, z) or d = 3 (x, y, z) dimensions. Nodal coordinates (seed Eq. 1), per node the position r and
the slope r' = dr/dchi, chi the arc length in the unstrained configuration; element vector
e = [r_i, r'_i, r_j, r'_j], stored as an array of shape (..., 4, d).

Interpolation (seed Eq. 2), with xi = chi / L0 in [0, 1] and cubic Hermite functions H:
    r(xi) = H1 r_i + L0 H2 r'_i + H3 r_j + L0 H4 r'_j
Strain energy (seed Eq. 3):
    U = 1/2 int_0^L0 (EA eps^2 + EI kappa^2) dchi,  eps = |r_chi| - 1,  kappa^2 ~ |r_chichi|^2
(engineering axial strain, so the axial force is exactly EA eps; the curvature is the usual small-
strain ANCF cable approximation, which makes the bending stiffness constant).
Generalised internal force Q = dU/de (seed Eq. 4), tangent stiffness K_T = dQ/de and the stiffness
with respect to the unstrained length K_L = dQ/dL0 (seed Eq. 5), all evaluated for every element
at once (arrays with a leading element axis). The mass matrix is consistent, with the mass per
unstrained length, so it and the weight depend on L0 too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# 5-point Gauss-Legendre on [0, 1]: exact for the degree-8 polynomials of the axial integrand's
# smooth part; the strain itself is not polynomial, and 5 points keep its error at round-off for
# the gently curved wires of a catenary.
_GP, _GW = np.polynomial.legendre.leggauss(5)
GAUSS_XI = 0.5 * (_GP + 1.0)
GAUSS_W = 0.5 * _GW


def hermite(xi: np.ndarray):
    """Cubic Hermite functions on [0, 1] and their first and second xi-derivatives, shape (.., 4)."""
    xi = np.asarray(xi, dtype=float)
    x2, x3 = xi * xi, xi * xi * xi
    h = np.stack([1 - 3 * x2 + 2 * x3, xi - 2 * x2 + x3, 3 * x2 - 2 * x3, -x2 + x3], axis=-1)
    dh = np.stack([-6 * xi + 6 * x2, 1 - 4 * xi + 3 * x2, 6 * xi - 6 * x2, -2 * xi + 3 * x2], -1)
    ddh = np.stack([-6 + 12 * xi, -4 + 6 * xi, 6 - 12 * xi, -2 + 6 * xi], axis=-1)
    return h, dh, ddh


_H, _DH, _DDH = hermite(GAUSS_XI)  # (G, 4)
_HS = np.array([1.0, 0.0, 1.0, 0.0])  # which coefficients are not scaled by L0 (positions)


def shape_coefficients(xi: np.ndarray, L0: np.ndarray) -> np.ndarray:
    """Position coefficients N_a(xi; L0) so that r = sum_a N_a e_a; shape (E, P, 4) for xi (E, P)."""
    h, _, _ = hermite(xi)
    L = np.asarray(L0, dtype=float)[..., None, None]
    return np.where(_HS > 0, h, h * L)


@dataclass(frozen=True)
class ElementResponse:
    """Internal forces of a set of elements: Q (E, 4, d); K (E, 4d, 4d) = dQ/de; KL (E, 4d) = dQ/dL0;
    axial force at the Gauss points N (E, G) and the unit tangents t (E, G, d)."""

    Q: np.ndarray
    K: np.ndarray | None
    KL: np.ndarray | None
    N: np.ndarray
    t: np.ndarray


def internal_forces(e: np.ndarray, L0: np.ndarray, EA: np.ndarray, EI: np.ndarray,
                    tangent: bool = True) -> ElementResponse:
    """Q, K_T and K_L (seed Eq. 4-5) of elements with nodal coordinates e (E, 4, d).

    EA and EI are per element (E,) or scalars. With tangent=False only Q (and N, t) are formed.
    """
    e = np.array(e, dtype=float)
    E, _, d = e.shape
    # Q, K and K_L are translation invariant: work relative to each element's first node so that
    # the strain is not computed from differences of large absolute coordinates (round-off)
    e[:, 2, :] -= e[:, 0, :]
    e[:, 0, :] = 0.0
    L = np.asarray(L0, dtype=float).reshape(E)
    EA = np.broadcast_to(np.asarray(EA, dtype=float), (E,))
    EI = np.broadcast_to(np.asarray(EI, dtype=float), (E,))
    invL = 1.0 / L
    # chi-derivative coefficients at the Gauss points, (E, G, 4)
    c1 = np.where(_HS > 0, _DH[None] * invL[:, None, None], _DH[None])
    c2 = np.where(_HS > 0, _DDH[None] * (invL * invL)[:, None, None], _DDH[None] * invL[:, None, None])
    r1 = np.einsum("ega,ead->egd", c1, e)  # r_chi
    r2 = np.einsum("ega,ead->egd", c2, e)  # r_chichi
    s = np.sqrt(np.einsum("egd,egd->eg", r1, r1))
    t = r1 / s[..., None]
    eps = s - 1.0
    N = EA[:, None] * eps  # axial force at the Gauss points
    wL = GAUSS_W[None, :] * L[:, None]  # (E, G) quadrature weight times Jacobian dchi/dxi
    Q = (np.einsum("eg,ega,egd->ead", wL * N, c1, t)
         + np.einsum("eg,ega,egd->ead", wL * EI[:, None], c2, r2))
    if not tangent:
        return ElementResponse(Q=Q, K=None, KL=None, N=N, t=t)

    eye = np.eye(d)
    tt = np.einsum("egi,egj->egij", t, t)
    # d2U/de2: axial material + geometric (N/s (I - t t^T)) + bending
    D = EA[:, None, None, None] * tt + (N / s)[..., None, None] * (eye - tt)
    K = np.einsum("eg,ega,egb,egij->eaibj", wL, c1, c1, D)
    K = K + np.einsum("eg,ega,egb,ij->eaibj", wL * EI[:, None], c2, c2, eye)
    K = K.reshape(E, 4 * d, 4 * d)

    # dQ/dL0 at fixed e: the coefficients depend on L0 (see the module docstring)
    dc1 = np.where(_HS > 0, -_DH[None] * (invL * invL)[:, None, None], 0.0)
    dc2 = np.where(_HS > 0, -2.0 * _DDH[None] * (invL ** 3)[:, None, None],
                   -_DDH[None] * (invL * invL)[:, None, None])
    dr1 = np.einsum("ega,ead->egd", dc1, e)
    dr2 = np.einsum("ega,ead->egd", dc2, e)
    ds = np.einsum("egd,egd->eg", t, dr1)  # d|r_chi|/dL0
    dt = (dr1 - t * ds[..., None]) / s[..., None]
    KL = (Q * invL[:, None, None]  # from the Jacobian L0 of the quadrature
          + np.einsum("eg,ega,egd->ead", wL * EA[:, None] * ds, c1, t)
          + np.einsum("eg,ega,egd->ead", wL * N, dc1, t)
          + np.einsum("eg,ega,egd->ead", wL * N, c1, dt)
          + np.einsum("eg,ega,egd->ead", wL * EI[:, None], dc2, r2)
          + np.einsum("eg,ega,egd->ead", wL * EI[:, None], c2, dr2))
    return ElementResponse(Q=Q, K=K, KL=KL.reshape(E, 4 * d), N=N, t=t)


# ------------------------------------------------------------------------------------------------
# mass and weight (consistent, mass per unstrained length mu)

def _mass_integrals() -> np.ndarray:
    """int_0^1 H_a H_b dxi, exact (degree 6 with 5 Gauss points)."""
    return np.einsum("g,ga,gb->ab", GAUSS_W, _H, _H)


_MH = _mass_integrals()


def mass_matrices(L0: np.ndarray, mu: np.ndarray, d: int) -> np.ndarray:
    """Consistent element mass matrices (E, 4d, 4d): M = mu L0 int N^T N dxi (seed Eq. 9)."""
    L = np.asarray(L0, dtype=float)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), L.shape)
    scale = np.where(_HS > 0, 1.0, 0.0)[None, :] + np.where(_HS > 0, 0.0, 1.0)[None, :] * L[:, None]
    m4 = (mu * L)[:, None, None] * _MH[None] * scale[:, :, None] * scale[:, None, :]
    return np.einsum("eab,ij->eaibj", m4, np.eye(d)).reshape(L.size, 4 * d, 4 * d)


def weight_coefficients(L0: np.ndarray, mu: np.ndarray):
    """Consistent nodal weight of each element per unit g, and its L0-derivative, both (E, 4):
    the vertical load is -g * W (positions get mu L0 / 2, slopes +-mu L0^2 / 12)."""
    L = np.asarray(L0, dtype=float)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), L.shape)
    W = np.stack([mu * L / 2, mu * L * L / 12, mu * L / 2, -mu * L * L / 12], axis=-1)
    dW = np.stack([mu / 2, mu * L / 6, mu / 2, -mu * L / 6], axis=-1)
    return W, dW

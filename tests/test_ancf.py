"""The ANCF wire element (seed Eq. 1-5): derivatives against finite differences, energy."""

import numpy as np
import pytest

from catenary_fmu import ancf
from catenary_fmu.dropper import dropper_forces
from tolerances import FD_DERIVATIVE_REL


def _elements(d, rng, E=4):
    L0 = rng.uniform(0.4, 2.0, E)
    e = np.zeros((E, 4, d))
    e[:, 2, 0] = L0 * 1.002
    e[:, 1, 0] = e[:, 3, 0] = 1.002
    e += rng.normal(scale=0.03, size=e.shape)  # bent, stretched, rotated: a general state
    e[:, 0, :] += rng.normal(scale=100.0, size=(E, d))  # far from the origin (translation)
    e[:, 2, :] += e[:, 0, :]
    return e, L0


def _energy(e, L0, EA, EI):
    """Seed Eq. (3) by the element's own quadrature: U = 1/2 int (EA eps^2 + EI kappa^2) dchi."""
    _, dh, ddh = ancf.hermite(ancf.GAUSS_XI)
    U = np.zeros(len(L0))
    for k, L in enumerate(L0):
        c1 = np.where(ancf._HS > 0, dh / L, dh)
        c2 = np.where(ancf._HS > 0, ddh / L**2, ddh / L)
        r1 = c1 @ e[k]
        r2 = c2 @ e[k]
        eps = np.linalg.norm(r1, axis=1) - 1.0
        U[k] = 0.5 * L * ancf.GAUSS_W @ (EA * eps**2 + EI * np.sum(r2**2, axis=1))
    return U


@pytest.mark.parametrize("d", [2, 3])
def test_internal_force_is_the_gradient_of_the_strain_energy(d):
    rng = np.random.default_rng(1)
    e, L0 = _elements(d, rng)
    EA, EI = 1.4e7, 195.0
    Q = ancf.internal_forces(e, L0, EA, EI, tangent=False).Q
    h = 1e-7
    for a in range(4):
        for i in range(d):
            de = np.zeros_like(e)
            de[:, a, i] = h
            dU = (_energy(e + de, L0, EA, EI) - _energy(e - de, L0, EA, EI)) / (2 * h)
            np.testing.assert_allclose(Q[:, a, i], dU, rtol=1e-5, atol=1e-6 * np.abs(Q).max())


@pytest.mark.parametrize("d", [2, 3])
def test_tangent_stiffnesses_equal_finite_differences(d):
    """K_T = dQ/de and K_L = dQ/dL0 (seed Eq. 5) against central differences."""
    rng = np.random.default_rng(2)
    e, L0 = _elements(d, rng)
    EA, EI = 1.4e7, 195.0
    res = ancf.internal_forces(e, L0, EA, EI)
    h = 1e-7
    K_fd = np.zeros_like(res.K)
    for k in range(4 * d):
        de = np.zeros(4 * d)
        de[k] = h
        de = de.reshape(4, d)
        qp = ancf.internal_forces(e + de, L0, EA, EI, tangent=False).Q.reshape(len(L0), -1)
        qm = ancf.internal_forces(e - de, L0, EA, EI, tangent=False).Q.reshape(len(L0), -1)
        K_fd[:, :, k] = (qp - qm) / (2 * h)
    scale = np.abs(res.K).max()
    assert np.abs(K_fd - res.K).max() < FD_DERIVATIVE_REL * scale
    qp = ancf.internal_forces(e, L0 + h, EA, EI, tangent=False).Q.reshape(len(L0), -1)
    qm = ancf.internal_forces(e, L0 - h, EA, EI, tangent=False).Q.reshape(len(L0), -1)
    KL_fd = (qp - qm) / (2 * h)
    assert np.abs(KL_fd - res.KL).max() < FD_DERIVATIVE_REL * np.abs(res.KL).max()


def test_tangent_is_symmetric():
    rng = np.random.default_rng(3)
    e, L0 = _elements(3, rng)
    K = ancf.internal_forces(e, L0, 1e7, 150.0).K
    np.testing.assert_allclose(K, np.transpose(K, (0, 2, 1)), atol=1e-9 * np.abs(K).max())


def test_mass_matrix_carries_the_element_mass():
    """A rigid translation of the consistent mass matrix gives the element's total mass."""
    L0 = np.array([0.5, 2.0])
    M = ancf.mass_matrices(L0, 1.35, 2)
    u = np.zeros(8)
    u[[0, 4]] = 1.0  # unit x translation: positions move, slopes do not
    np.testing.assert_allclose(u @ M @ u.T if M.ndim == 2 else np.einsum("i,eij,j->e", u, M, u),
                               1.35 * L0, rtol=1e-12)
    W, dW = ancf.weight_coefficients(L0, 1.35)
    np.testing.assert_allclose(W[:, 0] + W[:, 2], 1.35 * L0, rtol=1e-12)
    h = 1e-6
    np.testing.assert_allclose(dW, (ancf.weight_coefficients(L0 + h, 1.35)[0]
                                    - ancf.weight_coefficients(L0 - h, 1.35)[0]) / (2 * h),
                               rtol=1e-8)


@pytest.mark.parametrize("law", ["EA", "stiffness"])
def test_dropper_derivatives_and_slackening(law):
    rng = np.random.default_rng(4)
    top = rng.normal(size=(5, 3)) * 0.05 + [0, 0, 1.0]
    bot = rng.normal(size=(5, 3)) * 0.05
    L0 = np.array([0.9, 0.95, 1.2, 0.97, 1.3])  # the 1.2 and 1.3 m droppers are slack
    kw = dict(EA=2e5, stiffness=None) if law == "EA" else dict(EA=None, stiffness=1e5)
    out = dropper_forces(top, bot, L0, **kw)
    length = np.linalg.norm(top - bot, axis=1)
    assert np.array_equal(out.taut, length > L0)
    assert np.all(out.N[~out.taut] == 0.0) and np.all(out.K[~out.taut] == 0.0)
    h = 1e-7
    for k in range(3):
        dt = np.zeros(3)
        dt[k] = h
        fd = (dropper_forces(top + dt, bot, L0, **kw).f_top
              - dropper_forces(top - dt, bot, L0, **kw).f_top) / (2 * h)
        np.testing.assert_allclose(out.K[:, :, k], fd, rtol=1e-6, atol=1e-6)
    fdL = (dropper_forces(top, bot, L0 + h, **kw).N - dropper_forces(top, bot, L0 - h, **kw).N)
    np.testing.assert_allclose(out.dN_dL0, fdL / (2 * h), rtol=1e-6, atol=1e-6)

"""Tension-only cable element for the droppers (seed Sec. 2.1).

A straight two-node bar between the messenger clamp (top) and the contact-wire clamp (bottom).
Axial force N = EA (l - L0) / L0 (EA given) or N = k (l - L0) (a length-independent stiffness, as
the seed's and EN 50318's "dropper stiffness" in N/m), and N = 0 when the dropper is shorter than
its unstrained length: "if the dropper works in compression, the stiffness of the dropper is
removed" (seed Sec. 2.1). `bilateral=True` keeps the compressive branch (used by form-finding,
which then checks that every dropper ended up in tension).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DropperResponse:
    """N (D,) axial force; n (D, d) unit vector bottom -> top; f_top (D, d) internal force on the
    top node (the bottom node gets -f_top); K (D, d, d) = d f_top / d r_top; dN_dL0 (D,);
    taut (D,) bool."""

    N: np.ndarray
    n: np.ndarray
    f_top: np.ndarray
    K: np.ndarray
    dN_dL0: np.ndarray
    taut: np.ndarray


def dropper_forces(r_top: np.ndarray, r_bottom: np.ndarray, L0: np.ndarray, EA: float | None,
                   stiffness: float | None, bilateral: bool = False) -> DropperResponse:
    delta = np.asarray(r_top, float) - np.asarray(r_bottom, float)
    length = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    n = delta / length[:, None]
    L0 = np.asarray(L0, float)
    if EA is not None:
        k = EA / L0  # dN/dl
        N = EA * (length - L0) / L0
        dN_dL0 = -EA * length / (L0 * L0)
    else:
        k = np.full_like(L0, float(stiffness))
        N = k * (length - L0)
        dN_dL0 = -k
    taut = N > 0.0 if not bilateral else np.ones(L0.shape, bool)
    N = np.where(taut, N, 0.0)
    k = np.where(taut, k, 0.0)
    dN_dL0 = np.where(taut, dN_dL0, 0.0)
    nn = np.einsum("ij,ik->ijk", n, n)
    eye = np.eye(delta.shape[1])
    K = k[:, None, None] * nn + (N / length)[:, None, None] * (eye - nn)
    return DropperResponse(N=N, n=n, f_top=N[:, None] * n, K=K, dN_dL0=dN_dL0, taut=taut)

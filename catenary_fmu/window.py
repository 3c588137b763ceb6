"""The full finite-element catenary with its fine mesh in a window that moves with the
pantographs (issue 12; docs/fast_catenary.md "The moving window").

The full model's 1 m mesh is needed only around the pantographs; the rest of the line enters the
contact force through the waves the pantographs leave (0-20 Hz, carried by 2 m elements) and,
farther, its low-frequency response (the wires' axial waves, the spans' sag, the span-passing
band that travels the whole line and back from its ends), which an element per dropper
interval carries. So the model's coordinates are, in zones around the loads:

1. fine: every DOF of the mesh on the whole spans within `behind_m` of the last load and
   `ahead_m` of the first;
2. middle: every `mid_stride`-th node of each wire within `mid_m` beyond the fine zone;
3. coarse, everywhere else: the "key" nodes only (supports, dropper ends, anchors, springs:
   every node anything but a wire element is attached to); optionally (`far_m`, off by
   default: measured too coarse) the dropper ends only within far_m of the middle zone.

Each wire's other nodes follow the cubic Hermite interpolation of the kept nodes on either side
(u_free = T xi: a Ritz reduction of the fine system, K_w = T^T K T, M_w = T^T M T, the droppers'
vectors T^T b_d), around the same static state and with the same step, dropper slackening and
outputs as the full model. The whole line stays in the model: nothing is cut off.

When a load would leave the fine zone, the window moves by whole spans: the state goes over
through the fine DOFs (u_fine = T_old xi_old; the new coordinates are the fine DOFs they name:
exact for spans that become finer, an injection for those that become coarser). Each window's
operator is made when first needed and kept (four windows) for the next visits and roll-backs.
"""

from __future__ import annotations

import bisect
from collections import OrderedDict
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from .catenary import CW
from .dynamics import (Basis, CatenaryDynamics, CatenaryState, DynamicsError, DynamicsOptions,
                       DynamicSetup, FineSystem, Prediction)
from .statics import CatenaryStatics


MID_STRIDE = 2  # the middle zone keeps every second node of the fine mesh (2 m elements for 1 m)


def key_nodes(setup: DynamicSetup) -> tuple[np.ndarray, np.ndarray]:
    """(nodes that stay coordinates everywhere: fixed DOFs, springs, the reported supports, each
    wire's ends; the droppers' end nodes, coordinates near the window)."""
    s = setup.structure
    n = s.ndpn
    dofs = [np.asarray(s.fixed_dofs, int), np.asarray(setup.support_dofs, int)]
    if s.springs is not None and np.size(s.springs.dof):
        dofs.append(np.asarray(s.springs.dof, int).ravel())
    nodes = [d // n for d in dofs] + [np.asarray(w.nodes)[[0, -1]] for w in s.wires]
    return (np.unique(np.concatenate(nodes)),
            np.unique(np.concatenate([s.droppers.top, s.droppers.bottom])))


def window_basis(setup: DynamicSetup, fine: FineSystem, fine_node: np.ndarray,
                 dropper_node: np.ndarray | None = None, mid_node: np.ndarray | None = None,
                 mid_stride: int = MID_STRIDE) -> Basis:
    """The coordinates of a model that keeps the nodes `fine_node` (bool per node), the key nodes,
    the dropper ends (all, or those with `dropper_node`) and every mid_stride-th wire node with
    `mid_node`; every other wire node is interpolated from the kept ones on either side of it
    along its wire (cubic Hermite in the wire's unstressed arc length, the ANCF elements' own
    interpolation)."""
    s = setup.structure
    d, n = s.dim, s.ndpn
    kept = np.asarray(fine_node, bool).copy()
    always, drop_ends = key_nodes(setup)
    kept[always] = True
    if dropper_node is None:
        kept[drop_ends] = True
    else:
        kept[drop_ends[np.asarray(dropper_node, bool)[drop_ends]]] = True
    if mid_node is not None:  # every mid_stride-th node of each wire there
        for w in s.wires:
            nodes = np.asarray(w.nodes)
            sel = nodes[::mid_stride]
            kept[sel[np.asarray(mid_node, bool)[sel]]] = True
    rows, cols, vals = [], [], []
    kept_nodes = np.nonzero(kept)[0]
    kept_dofs = (kept_nodes[:, None] * n + np.arange(n)).ravel()
    kept_free = kept_dofs[fine.red[kept_dofs] >= 0]
    col_of = np.full(s.n_dofs, -1)
    col_of[kept_free] = np.arange(kept_free.size)
    rows.append(fine.red[kept_free])
    cols.append(np.arange(kept_free.size))
    vals.append(np.ones(kept_free.size))
    slices = s.length_slices()
    for w in s.wires:  # every wire's interpolated nodes at once
        nodes = np.asarray(w.nodes)
        s_cum = np.concatenate([[0.0], np.cumsum(setup.L0[slices[w.name]])])
        k = np.nonzero(kept[nodes])[0]  # positions along the wire of its kept nodes
        inner = np.setdiff1d(np.arange(nodes.size), k)
        if not inner.size:
            continue
        j = np.searchsorted(k, inner)  # the kept nodes on either side: k[j - 1] < i < k[j]
        a, b = k[j - 1], k[j]
        Lc = s_cum[b] - s_cum[a]
        xi = (s_cum[inner] - s_cum[a]) / Lc
        x2, x3 = xi * xi, xi * xi * xi
        H = np.stack([1 - 3 * x2 + 2 * x3, Lc * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3,
                      Lc * (x3 - x2)], axis=1)  # position
        dH = np.stack([-6 * xi + 6 * x2, Lc * (1 - 4 * xi + 3 * x2), 6 * xi - 6 * x2,
                       Lc * (3 * x2 - 2 * xi)], axis=1) / Lc[:, None]  # slope d/ds
        na, nb = nodes[a], nodes[b]
        for c in range(d):
            src = np.stack([na * n + c, na * n + d + c, nb * n + c, nb * n + d + c], axis=1)
            src_col = col_of[src]  # (I, 4); -1: a fixed DOF (zero)
            for tgt_off, W in ((c, H), (d + c, dH)):
                tgt = fine.red[nodes[inner] * n + tgt_off]
                ok = (tgt[:, None] >= 0) & (src_col >= 0)
                rows.append(np.broadcast_to(tgt[:, None], ok.shape)[ok])
                cols.append(src_col[ok])
                vals.append(W[ok])
    T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(fine.free.size, kept_free.size))
    return Basis(dofs=kept_free, T=T)


class WindowedCatenaryDynamics:
    """The full catenary with the fine mesh in a window of spans around the loads (module
    docstring). Same protocol as CatenaryDynamics."""

    def __init__(self, setup: DynamicSetup, support_x: np.ndarray,
                 options: DynamicsOptions = DynamicsOptions(), behind_m: float = 60.0,
                 ahead_m: float = 60.0, mid_m: float = 600.0, far_m: float | None = None,
                 mid_stride: int = MID_STRIDE, cache: int = 4):
        for name, value in (("behind_m", behind_m), ("ahead_m", ahead_m), ("mid_m", mid_m),
                            ("far_m", 0.0 if far_m is None else far_m)):
            if not value >= 0:
                raise DynamicsError(f"window {name}: expected a length >= 0 m, got {value!r}")
        if not (isinstance(mid_stride, int) and mid_stride >= 1):
            raise DynamicsError(f"window mid_stride: expected a whole number >= 1, got "
                                f"{mid_stride!r}")
        self.setup, self.options = setup, options
        self.fine = FineSystem.of(setup)
        self._sx = np.asarray(support_x, float)
        self._sxl = self._sx.tolist()
        self.behind_m, self.ahead_m = float(behind_m), float(ahead_m)
        self.mid_m, self.mid_stride = float(mid_m), int(mid_stride)
        self.far_m = None if far_m is None else float(far_m)
        self._x = np.asarray(setup.node_x, float)
        s = setup.structure
        # each node's x (the wires share the line's stations: node_x per station)
        self._node_x = np.empty(s.n_nodes)
        for w in s.wires:
            self._node_x[np.asarray(w.nodes)] = self._x[:len(w.nodes)]
        self._parts: OrderedDict[tuple[int, int], CatenaryDynamics] = OrderedDict()
        self._cache = max(2, int(cache))
        self._inner: CatenaryDynamics | None = None
        self._window: tuple[int, int] | None = None
        # what the run did, updated in place (create_catenary puts it in the model's info)
        self.stats = {"behind_m": self.behind_m, "ahead_m": self.ahead_m, "mid_m": self.mid_m,
                      "far_m": self.far_m, "fe_dofs": int(self.fine.free.size),
                      "coordinates": 0, "windows_made": 0, "moves": 0}

    @classmethod
    def from_statics(cls, statics: CatenaryStatics, options: DynamicsOptions = DynamicsOptions(),
                     **kwargs) -> "WindowedCatenaryDynamics":
        m = statics.model  # the same set-up as the full model's (CatenaryDynamics.from_statics)
        setup = DynamicSetup(structure=statics.structure, q=statics.q, L0=statics.L0,
                             alpha_per_s=statics.line.damping.alpha_per_s,
                             beta_s=statics.line.damping.beta_s, load_wire=CW,
                             node_x=m.x, support_dofs=m.dof(CW, m.support_index, m.z))
        return cls(setup, np.asarray(m.x)[m.support_index], options, **kwargs)

    # --- windows -------------------------------------------------------------------------------
    def _span_of(self, x: float) -> int:
        return min(max(bisect.bisect_right(self._sxl, x) - 1, 0), len(self._sxl) - 2)

    def _needed(self, xs: list[float]) -> tuple[float, float]:
        """The stretch the fine mesh must cover, rounded to 1 um: a master's own arithmetic of
        the positions (round-off, 1e-12 m) must not choose another window when an edge falls on
        a support (60 m behind and ahead on 60 m spans do, at every move)."""
        return round(min(xs) - self.behind_m, 6), round(max(xs) + self.ahead_m, 6)

    def _covers(self, window, xs: list[float]) -> bool:
        lo, hi = self._needed(xs)
        a, b = window
        sx = self._sxl
        return sx[a] <= max(lo, sx[0]) + 1e-9 and min(hi, sx[-1]) <= sx[b + 1] + 1e-9

    def _window_for(self, xs: list[float]) -> tuple[int, int]:
        lo, hi = self._needed(xs)
        return self._span_of(lo), self._span_of(hi)

    def _part(self, window) -> CatenaryDynamics:
        part = self._parts.get(window)
        if part is None:
            a, b = window
            lo, hi = self._sx[a], self._sx[b + 1]

            def within(reach):
                return (self._node_x >= lo - reach - 1e-9) & (self._node_x <= hi + reach + 1e-9)

            basis = window_basis(self.setup, self.fine, within(0.0),
                                 None if self.far_m is None else within(self.mid_m + self.far_m),
                                 within(self.mid_m) if self.mid_m > 0 else None,
                                 self.mid_stride)
            part = CatenaryDynamics(self.setup, self.options, fine=self.fine, basis=basis,
                                    lazy=True)
            self.stats["windows_made"] += 1
            self.stats["coordinates"] = max(self.stats["coordinates"], int(basis.dofs.size))
            if len(self._parts) >= self._cache:
                self._parts.popitem(last=False)
            self._parts[window] = part
        else:
            self._parts.move_to_end(window)
        return part

    def _move_to(self, window) -> None:
        """Carry the state into another window through the fine DOFs."""
        old, st = self._inner, self._inner._require()
        new = self._part(window)
        T_old, rows_new = old.basis.T, self.fine.red[new.basis.dofs]
        X = T_old @ np.vstack([st.u, st.v, st.a]).T  # (free DOFs, 3)
        Y = np.ascontiguousarray(X[rows_new].T)
        new._state = CatenaryState(time=st.time, u=Y[0], v=Y[1], a=Y[2], slack=st.slack.copy())
        new._last = old._last
        new._base = None
        self._inner, self._window = new, window
        self.stats["moves"] += 1

    def _follow(self, on, *xs) -> None:
        """Move the window if the loads at xs (arrays of positions; None: none) need it; `on`
        (bool per load, None: all) marks the loads followed (the others carry no force)."""
        pts = []
        for x in xs:
            if x is not None:
                pts += x.tolist() if on is None else x[on].tolist()
        if pts and not self._covers(self._window, pts):
            self._move_to(self._window_for(pts))

    def _fine_at(self, x) -> np.ndarray:
        """Whether each position is inside the current window's fine mesh."""
        a, b = self._window
        x = np.atleast_1d(np.asarray(x, float))
        return (x >= self._sx[a] - 1e-9) & (x <= self._sx[b + 1] + 1e-9)

    def _read(self, x, which: str) -> np.ndarray:
        """wire_height / wire_velocity at any x: inside the window by the inner model, outside
        through the interpolation (T xi on the element's DOFs)."""
        inner = self._require()
        x = np.atleast_1d(np.asarray(x, float))
        fine = self._fine_at(x)
        if fine.all():
            return getattr(inner, which)(x)
        out = np.empty(x.size)
        if fine.any():
            out[fine] = getattr(inner, which)(x[fine])
        st = inner._require()
        vec = st.u if which == "wire_height" else st.v
        e, coef = inner._locate(x[~fine])
        dofs = inner._cw_full[e]  # (P, 4) full DOFs of each element's vertical values
        rows = self.fine.red[dofs]
        vals = np.zeros(dofs.shape)
        ok = rows >= 0
        vals[ok] = inner.basis.T[rows[ok]] @ vec
        w = np.einsum("pa,pa->p", coef, vals)
        if which == "wire_height":
            w += np.einsum("pa,pa->p", coef, self.setup.q[dofs])
        out[~fine] = w
        return out

    @property
    def moves(self) -> int:
        return self.stats["moves"]

    # --- protocol ------------------------------------------------------------------------------
    @property
    def n_dofs(self) -> int:
        return self.fine.free.size

    def initialize(self, x=(), f=()) -> None:
        xs = np.atleast_1d(np.asarray(x, float))
        fs = np.broadcast_to(np.atleast_1d(np.asarray(f, float)), xs.shape)
        held = xs[fs != 0.0] if (fs != 0.0).any() else xs  # loads without force: not followed
        window = (self._window_for(held.tolist()) if held.size
                  else (0, min(1, len(self._sxl) - 2)))
        self._inner, self._window = self._part(window), window
        self._inner.initialize(x, f)

    def get_state(self) -> CatenaryState:
        """The state in the current window's coordinates, with the window (CatenaryState.window)."""
        return replace(self._require().get_state(), window=np.array(self._window, int))

    def set_state(self, state: CatenaryState) -> None:
        w = np.asarray(state.window, int)
        if w.shape != (2,) or not 0 <= w[0] <= w[1] < len(self._sxl) - 1:
            raise DynamicsError(f"set_state: expected a state of the windowed model (its window "
                                f"of spans), got window {w.tolist()!r}")
        window = (int(w[0]), int(w[1]))
        part = self._part(window)
        part.set_state(state)
        if part is not self._inner and self._inner is not None:
            part._last = self._inner._last  # as the full model: set_state keeps the last loads
        self._inner, self._window = part, window

    def _require(self) -> CatenaryDynamics:
        if self._inner is None:
            raise DynamicsError("initialize() must be called before stepping or reading outputs")
        return self._inner

    @property
    def time(self) -> float:
        return self._require().time

    @property
    def slack(self) -> np.ndarray:
        return self._require().slack

    def dropper_forces(self) -> np.ndarray:
        return self._require().dropper_forces()

    def wire_height(self, x) -> np.ndarray:
        return self._read(x, "wire_height")

    def wire_velocity(self, x) -> np.ndarray:
        return self._read(x, "wire_velocity")

    def support_uplift(self) -> np.ndarray:
        return self._require().support_uplift()

    def predict(self, dt: float, x1, f0, x0=None, loaded=None) -> Prediction:
        inner = self._require()
        x1 = np.atleast_1d(np.asarray(x1, float))
        x0 = inner._last[0] if x0 is None else np.atleast_1d(np.asarray(x0, float))
        on = None  # the loads followed (None: all): those that may carry force over the step
        if loaded is not None:
            on = np.asarray(loaded, bool) | (
                np.broadcast_to(np.atleast_1d(np.asarray(f0, float)), x1.shape) != 0.0)
        self._follow(on, x1, x0 if x0.shape == x1.shape else None)
        return self._inner.predict(dt, x1, f0, x0, loaded)

    def commit(self, pred: Prediction, f1, force: bool = False) -> bool:
        return self._require().commit(pred, f1, force)

    def refine(self, pred: Prediction, f1) -> bool:
        return self._require().refine(pred, f1)

    def step(self, dt: float, x0, x1, f0, f1) -> None:
        self._require()
        x0, x1 = np.atleast_1d(np.asarray(x0, float)), np.atleast_1d(np.asarray(x1, float))
        on = ((np.broadcast_to(np.atleast_1d(np.asarray(f0, float)), x1.shape) != 0.0)
              | (np.broadcast_to(np.atleast_1d(np.asarray(f1, float)), x1.shape) != 0.0))
        self._follow(on, x0, x1)
        self._inner.step(dt, x0, x1, f0, f1)

"""The modal catenary's step as it was before the step was rewritten for speed (issue 12): kept
as the reference that the fast step (modal.py) is tested against to round-off
(tests/test_modal_step.py) and benchmarked against in the same process
(benchmarks/modal_step.py). Not for production use: `ModalCatenaryDynamics` is the model.

The methods below are the stepping methods of `ModalCatenaryDynamics` at commit 7d74f80,
unchanged; everything else (modes, residual flexibility, outputs, the position cache `_at`) is
inherited, so the two differ only in how one step is computed."""

from __future__ import annotations

import numpy as np

from .dynamics import CatenaryDynamics, CatenaryState, DynamicsError, Prediction
from .modal import STEP_REACH, ModalCatenaryDynamics


class ReferenceModalCatenaryDynamics(ModalCatenaryDynamics):
    """`ModalCatenaryDynamics` stepped with the algorithm before the fast step (same numbers to
    round-off, about ten times the Python and numpy overhead per step)."""

    refine = CatenaryDynamics.refine
    _slack_after = CatenaryDynamics._slack_after

    def support_uplift(self) -> np.ndarray:
        st = self._require()
        out = self._sup_Phi @ st.u
        if st.load_x.size and np.any(st.load_f):
            out = out + self._residual_at(st.load_x)[2] @ st.load_f
        return out


    def predict(self, dt: float, x1, f0, x0=None, loaded=None) -> Prediction:
        """As `CatenaryDynamics.predict`. The state is handled as one (3, m) array [u; v; a]:
        the predictors, the free end state and the committed state are a few operations on it."""
        st, x1, f0, x0 = self._step_inputs(dt, x1, f0, x0)
        op = self.operator(dt)
        loaded = np.ones(x1.size, bool) if loaded is None else np.asarray(loaded, bool)
        Hx, Xf, at1, unit = self._base_solve(st, op, x0, x1, f0, loaded)
        Za, G, H, btZa = unit
        slack = st.slack
        if slack.any():
            Zs, W, BmTs, N0s, kds, BtZs = self._slack_operator(op, slack)
            u_c = Hx[0] + self.af * (st.u - Hx[0])  # (1 - a_f) u_hat + a_f u
            c0 = N0s + kds * (BmTs @ u_c)  # the slack droppers' forces at u_c, removed
            Y = np.empty((Za.shape[0], 1 + Za.shape[1]))
            Y[:, 0] = Xf[2] + Zs @ c0
            Y[:, 1:] = Za
            corr = W @ (BmTs @ Y)
            Y += Zs @ corr  # Woodbury: the slack droppers' stiffness removed
            bt_free = self.BmT @ Xf[0]  # all taut, then the slack corrections (B^T Z_s known)
            Za = Y[:, 1:]
            Xf = Hx + op.cvec * Y[:, 0]
            bt_free = bt_free + op.bdt2 * (BtZs @ (c0 + corr[:, 0]))
            btZa = btZa + op.bdt2 * (BtZs @ corr[:, 1:])
            phiZa = (at1.phi @ Za) * self._unit(op, at1, loaded)[5]  # loads far apart: 0
            G, H = op.bdt2 * phiZa + at1.R * loaded, op.gdt * phiZa
        else:
            bt_free = self.BmT @ Xf[0]
        wv = at1.phi @ Xf[:2].T  # (P, 2): heights and velocities of the free end state
        return Prediction(dt=dt, x1=x1, w_free=at1.static + wv[:, 0], v_free=wv[:, 1], G=G,
                          H=H, _parts=(st, Xf, None, None, Za, x1, bt_free, btZa))

    def _stacked(self, st) -> np.ndarray:
        """The state as one (3, m) array (a view when the state was made by commit)."""
        X = st.u.base
        if X is not None and X.shape == (3, self.n_dofs) and st.v.base is X and st.a.base is X:
            return X
        return np.stack([st.u, st.v, st.a])

    def _slack_operator(self, op, slack):
        """(Z_s, (diag(1/w_s) - B_s^T Z_s)^-1, B_s^T, N0_s, k_s, B^T Z_s) of a set of slack droppers,
        cached per step length: a set usually lasts many steps."""
        key = slack.tobytes()
        hit = op.slack_sets.get(key)
        if hit is None:
            idx = np.nonzero(slack)[0]
            Zs = np.ascontiguousarray(op.Z[:, idx])
            small = np.diag(1.0 / op.d_slack[idx]) - op.BtZ[np.ix_(idx, idx)]
            hit = (Zs, np.linalg.inv(small), np.ascontiguousarray(self.BmT[idx]),
                   self.N0[idx], self.k_d[idx], np.ascontiguousarray(op.BtZ[:, idx]))
            if len(op.slack_sets) > 64:
                op.slack_sets.clear()
            op.slack_sets[key] = hit
        return hit

    def commit(self, pred: Prediction, f1, force: bool = False) -> bool:
        """As `CatenaryDynamics.commit` (one slack test instead of two)."""
        st = pred._parts[0]
        if st is not self._state:
            raise DynamicsError("commit() of a prediction made from another state")
        f1 = np.atleast_1d(np.asarray(f1, float))
        _, Xf, _, _, Za, x1, bt_free, btZa = pred._parts
        slack = self.N0 + self.k_d * (bt_free + btZa @ f1) < 0.0
        if not force and not np.array_equal(slack, st.slack):
            self._state = CatenaryState(time=st.time, u=st.u, v=st.v, a=st.a, slack=slack,
                                        load_x=st.load_x, load_f=st.load_f)
            return False
        X1 = Xf + self.operator(pred.dt).cvec * (Za @ f1)
        self._state = CatenaryState(time=st.time + pred.dt, u=X1[0], v=X1[1], a=X1[2],
                                    slack=slack, load_x=x1, load_f=f1)
        self._last = (x1, f1)
        return True

    def _base_solve(self, st, op, x0, x1, f0, loaded):
        """The slack-independent part of a step (cached for the active-set iterations): the
        predictors Hx = [u_hat; v_hat; 0], the free end state Xf = [u_free; v_free; a0] (all
        taut, no end load) and the responses to unit end loads (these depend on the positions
        only: cached with them)."""
        key = (op.dt, x0.tobytes(), x1.tobytes(), f0.tobytes(), loaded.tobytes())
        cached = self._base
        if cached is not None and cached[1] == key and (
                cached[0] is st or (np.array_equal(cached[0].u, st.u)
                                    and np.array_equal(cached[0].v, st.v)
                                    and np.array_equal(cached[0].a, st.a))):
            return cached[2]
        X = self._stacked(st)
        Hx = op.A3 @ X
        a0 = np.einsum("km,km->m", op.PX, X)
        if self.af != 0.0 and np.any(f0):
            a0 += f0 @ self._unit(op, self._at(x0), loaded)[4]
        Xf = Hx + op.cvec * a0
        at1 = self._at(x1)
        out = (Hx, Xf, at1, self._unit(op, at1, loaded)[:4])
        self._base = (st, key, out)
        return out

    def _unit(self, op, at, loaded):
        """Per step length at load positions: (Za (m, P) end-load accelerations, G, H, the
        droppers' elongations per unit end load, a_f S^-1 phi (P, m) for the start loads,
        which loads are near enough to couple within a step (P, P))."""
        lkey = (op.dt, loaded.tobytes())
        unit = at.per_dt.get(lkey)
        if unit is None:
            Za = np.zeros((self.n_dofs, at.e.size))
            Za[:, loaded] = op.s_inv_1af[:, None] * at.phi[loaded].T
            phiZa = at.phi @ Za
            cols = self._el_cols[at.e]  # B^T of the unit responses from the per-DOF table
            btZa = (np.matmul(at.coef[:, None, :], op.bt_unit[cols])[:, 0, :].T
                    + at.Rb) * loaded
            # One step's compliance between loads far apart is zero: in the full model S^-1
            # decays along the wire over l = c sqrt(c_k / c_m) (7 cm at 1 ms), so loads more
            # than STEP_REACH l (and one element) apart do not couple within a step; the
            # truncated modal sum leaves ~1e-10 m/N there, a spurious coupling that the
            # contact solve's brackets do not tolerate.
            reach = STEP_REACH * op.reach_per_c * self._wave_speed + 1.0
            near = np.abs(at.x[:, None] - at.x[None, :]) <= reach
            phiZa = phiZa * near
            unit = (Za, op.bdt2 * phiZa + at.R * loaded, op.gdt * phiZa, btZa,
                    at.phi * op.s_inv_af, near)
            at.per_dt[lkey] = unit
        return unit

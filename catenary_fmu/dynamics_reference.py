"""The full catenary's step as it was before it was rewritten for speed (issue 12): kept as the
reference that the step of dynamics.py is tested against to round-off (tests/test_dynamics.py)
and benchmarked against in the same process (benchmarks/full_step.py). Not for production use:
`CatenaryDynamics` is the model.

The methods below are the stepping methods of `CatenaryDynamics` at commit cd6d264, unchanged
(two sparse products and a banded solve with one column per load every step, the Woodbury
correction of the slack droppers built anew every step); everything else is inherited, so the
two differ only in how one step is computed."""

from __future__ import annotations

import numpy as np

from .dynamics import CatenaryDynamics, Prediction, _same_motion


class ReferenceCatenaryDynamics(CatenaryDynamics):
    """`CatenaryDynamics` stepped with the algorithm of commit cd6d264."""

    def _kernels_loaded(self) -> bool:
        """Never: the reference steps with numpy and LAPACK only (no compiled kernels)."""
        return False

    def predict(self, dt: float, x1, f0, x0=None, loaded=None) -> Prediction:
        """One integration step's response to its end forces, with the loads going from x0 (the
        last positions if None) with forces f0 to x1 with forces f1 still unknown. `loaded`
        (bool per load, default all) marks the loads that may carry an end force: the others
        get no compliance column (saves a solve each) and must end the step with zero force."""
        st, x1, f0, x0 = self._step_inputs(dt, x1, f0, x0)
        op = self.operator(dt)
        g, b = self.gamma, self.nb
        loaded = np.ones(x1.size, bool) if loaded is None else np.asarray(loaded, bool)
        u_hat, v_hat, u_c, Y0 = self._base_solve(st, op, dt, x0, x1, f0, loaded)
        slack = st.slack
        Y = Y0.copy()
        if slack.any():
            # the slack droppers' static forces and removed stiffness on the right-hand side:
            # S^-1 of sum_d w_d b_d is Z w (Z = S^-1 B precomputed), no new solve
            idx = np.nonzero(slack)[0]
            Y[:, 0] += op.Z[:, idx] @ (self.N0[idx] + self.k_d[idx] * self._bt(u_c, idx))
        Y = self._woodbury(Y, op.Z, op.BtZ, op.d_slack, slack)
        a0 = Y[:, 0]
        Za = np.zeros((self.n_dofs, x1.size))
        Za[:, loaded] = Y[:, 1:]
        e, coef = self._locate(x1)
        idx = self._cw_red[e]

        def at(vec):  # values of reduced vectors at the load points: (P,) or (P, K)
            safe = np.maximum(idx, 0)
            vals = np.where((idx >= 0)[..., None] if vec.ndim == 2 else idx >= 0,
                            vec[safe], 0.0)
            return np.einsum("pa,pa...->p...", coef, vals)

        static = np.einsum("pa,pa->p", coef, self.setup.q[self._cw_full[e]])
        u_free = u_hat + b * dt * dt * a0
        v_free = v_hat + g * dt * a0
        # the droppers' elongations at the step end, as an affine map of f1 (cheap slack checks)
        bt_free = self._bt(u_free)
        bt_Za = b * dt * dt * self._bt(Za)
        return Prediction(dt=dt, x1=x1, w_free=static + at(u_free), v_free=at(v_free),
                          G=b * dt * dt * at(Za), H=g * dt * at(Za),
                          _parts=(st, u_hat, v_hat, a0, Za, x1, bt_free, bt_Za))

    def _base_solve(self, st, op, dt, x0, x1, f0, loaded):
        """The slack-independent part of a step: predictors and S^-1 [F_alpha - M (a_m a) -
        C v_c - K u_c, unit loads at x1], cached so that trying another set of slack droppers
        (active-set iteration) costs no solve."""
        key = (dt, x0.tobytes(), x1.tobytes(), f0.tobytes(), loaded.tobytes())
        cached = self._base
        if cached is not None and cached[1] == key and (
                cached[0] is st or _same_motion(cached[0], st)):
            return cached[2]
        am, af, g, b = self.am, self.af, self.gamma, self.nb
        u, v, a = st.u, st.v, st.a
        u_hat = u + dt * v + dt * dt * (0.5 - b) * a
        v_hat = v + dt * (1 - g) * a
        u_c = (1 - af) * u_hat + af * u
        v_c = (1 - af) * v_hat + af * v
        cols = np.empty((self.n_dofs, 1 + int(loaded.sum())), order="F")
        cols[:, 0] = (af * self.load_vector(x0, f0)
                      - self.M @ (am * a + self.alpha * v_c)
                      - self.K @ (u_c + self.beta * v_c))
        for k, xk in enumerate(x1[loaded]):
            cols[:, k + 1] = self.load_vector([xk], [1.0 - af])
        out = (u_hat, v_hat, u_c, op.lu.solve(cols))
        # keyed by the state (identity, or equal motion after a rollback: a master's trial steps
        # of one step from a restored state then cost no new solve)
        self._base = (st, key, out)
        return out

    def _end_motion(self, pred: Prediction, f1: np.ndarray):
        # (named _end_state at cd6d264, where it also returned the slack test commit had made)
        _, u_hat, v_hat, a0, Za = pred._parts[:5]
        a1 = a0 + Za @ f1
        dt, b, g = pred.dt, self.nb, self.gamma
        u1 = u_hat + b * dt * dt * a1
        v1 = v_hat + g * dt * a1
        return u1, v1, a1


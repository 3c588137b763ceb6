"""Catenary dynamics (seed Eq. 9-10): wave speed, energy, dropper slackening, moving loads."""

import math

import numpy as np
import pytest

from catenary_fmu import modal_kernels
from catenary_fmu.catenary import MeshOptions
from catenary_fmu.dynamics import (CatenaryDynamics, DynamicsError, DynamicsOptions,
                                   DynamicSetup)
from catenary_fmu.line import load_line
from catenary_fmu.statics import form_find, solve_equilibrium
from catenary_fmu.structure import DropperSet, Springs, Structure, Wire


def tensioned_wire(length=200.0, h=0.25, T=20000.0, mass=1.35, EI=195.0, EA=1.8e7):
    """A straight wire, pinned at both ends, tension T, no gravity: the textbook string."""
    n = int(round(length / h)) + 1
    x = np.linspace(0.0, length, n)
    no = np.zeros(0, int)
    s = Structure(dim=2, n_nodes=n, wires=(Wire("w", np.arange(n), EA, EI, mass),),
                  droppers=DropperSet(no, no, None, 1.0, 0.0, 0.0, 0.0),
                  springs=Springs(no, np.zeros(0), np.zeros(0)), mass_nodes=no,
                  masses=np.zeros(0), fixed_dofs=np.array([0, 1, 4 * (n - 1), 4 * (n - 1) + 1]),
                  applied=np.zeros(4 * n), gravity=0.0)
    stretch = 1 + T / EA
    q = np.zeros(s.n_dofs)
    q[0::4], q[2::4] = x, stretch
    L0 = np.diff(x) / stretch
    return DynamicSetup(structure=s, q=q, L0=L0, alpha_per_s=0.0, beta_s=0.0, load_wire=0,
                        node_x=x, support_dofs=np.zeros(0, int))


def test_transverse_waves_travel_at_sqrt_T_over_m():
    """A short force pulse at x = 50 m reaches x = 150 m after 100 m / c, c = sqrt(T / m'): on a
    string the velocity there is c / 2T times the force 100 m / c earlier. 2 %: the wire's EI
    makes short waves slightly faster (EI k^2 / 2T ~ 0.3 % for this pulse) and the arrival is read
    as the peak on a 0.2 ms grid."""
    T, m = 20000.0, 1.35
    dyn = CatenaryDynamics(tensioned_wire(T=T, mass=m), DynamicsOptions(time_step_s=2e-4))
    dyn.initialize()
    dt, tau, t0 = 2e-4, 4e-3, 12e-3
    c = math.sqrt(T / m)
    times = np.arange(1, int(1.05 * 100.0 / c / dt) + 1) * dt
    pulse = lambda t: 100.0 * math.exp(-(((t - t0) / tau) ** 2))  # noqa: E731
    w = []
    for t in times:
        dyn.step(dt, [50.0], [50.0], [pulse(t - dt)], [pulse(t)])
        w.append(dyn.wire_velocity([150.0])[0])
    arrival = times[int(np.argmax(w))] - t0
    assert 100.0 / arrival == pytest.approx(c, rel=0.02)


@pytest.mark.parametrize("rho_inf", [1.0, 0.8])
def test_undamped_free_vibration_keeps_its_energy_as_the_integrator_promises(rho_inf):
    """rho_inf = 1 (trapezoidal rule) keeps the energy of a linear undamped system exactly;
    rho_inf < 1 only dissipates: energy never grows, and the low modes lose almost nothing."""
    setup = tensioned_wire(length=50.0, h=0.5)
    dyn = CatenaryDynamics(setup, DynamicsOptions(time_step_s=1e-3, rho_inf=rho_inf))
    dyn.initialize([20.0], [200.0])  # released from the static shape under a point load
    energy = []
    for _ in range(2000):  # 2 s: about 5 periods of the fundamental (2.43 Hz)
        st = dyn.get_state()
        energy.append(0.5 * st.v @ (dyn.M @ st.v) + 0.5 * st.u @ (dyn.K @ st.u))
        dyn.step(1e-3, [20.0], [20.0], [0.0], [0.0])
    energy = np.array(energy[1:])  # from the first step on the load is gone
    if rho_inf == 1.0:
        assert np.ptp(energy) < 1e-9 * energy[0]
    else:
        # the alpha-level scheme exchanges a little energy within a period; over periods the
        # envelope only decays, and the resolved modes keep almost all of it
        period = 411  # steps of the fundamental
        assert energy[-period:].max() <= energy[:period].max()
        assert energy[-period:].max() > 0.95 * energy[:period].max()


@pytest.fixture(scope="module")
def en50318():
    return form_find(load_line("en50318-2002"), MeshOptions(element_length_m=1.0, dim=2))


def test_static_deflection_matches_the_nonlinear_statics_with_slack_droppers(en50318):
    """Under a 300 N uplift at a dropper the linearised model with piecewise-linear droppers
    agrees with the full nonlinear static solve (tension-only droppers) within 1 % of the uplift:
    the wires' geometric nonlinearity is that small."""
    st = en50318
    dyn = CatenaryDynamics.from_statics(st)
    x = np.array([270.0])  # the mid-span dropper of span 5
    dyn.initialize(x, [300.0])
    assert dyn.slack.any()  # the load compresses the dropper under it
    uplift_lin = dyn.wire_height(x)[0] - dyn.wire_height(x)[0] * 0 - st.q[0] * 0
    load = st.point_load_vectors(x).toarray()[:, 0] * 300.0
    q, _, _ = solve_equilibrium(st.structure, st.q, st.L0, extra_force=load)
    z_nl = load @ q / 300.0
    z0 = load @ st.q / 300.0
    assert uplift_lin - z0 == pytest.approx(z_nl - z0, rel=1e-2)
    del uplift_lin


def test_droppers_slacken_and_tension_again(en50318):
    """A large upward force pulse at a dropper compresses it (slack, zero force); once the pulse
    is gone the dropper carries its static force again."""
    dyn = CatenaryDynamics.from_statics(en50318, DynamicsOptions(time_step_s=1e-3))
    dyn.initialize()
    j = int(np.argmin(np.abs(dyn.setup.node_x[en50318.model.dropper_index] - 270.0)))
    static = dyn.dropper_forces()[j]
    assert static > 0
    slack, force = [], []
    for i in range(1500):
        f = 400.0 if i < 300 else 0.0
        dyn.step(1e-3, [270.0], [270.0], [f], [f])
        slack.append(dyn.slack[j])
        force.append(dyn.dropper_forces()[j])
    slack, force = np.array(slack), np.array(force)
    assert slack[:300].any() and np.all(force[slack] == 0.0)
    # released: the dropper is taut again and its force vibrates about the static value
    late = slice(1000, 1500)
    assert not slack[late].all() and np.mean(~slack[late]) > 0.5
    assert np.mean(force[late]) == pytest.approx(static, rel=0.25)


def test_moving_load_reciprocity_and_interpolation(en50318):
    """Maxwell-Betti: the wire height change at b under a unit load at a equals that at a under a
    unit load at b (same spreading and interpolation functions), including between nodes."""
    dyn = CatenaryDynamics.from_statics(en50318)
    a, b = 263.37, 281.9
    dyn.initialize()
    w0a, w0b = dyn.wire_height([a])[0], dyn.wire_height([b])[0]
    dyn.initialize([a], [1.0])
    wab = dyn.wire_height([b])[0] - w0b
    dyn.initialize([b], [1.0])
    wba = dyn.wire_height([a])[0] - w0a
    assert wab == pytest.approx(wba, rel=1e-9)
    # the static wire height is the form-found one, continuous across element boundaries
    xs = np.linspace(259.5, 260.5, 11)
    dyn.initialize()
    h = dyn.wire_height(xs)
    assert np.max(np.abs(np.diff(h))) < 1e-4


def test_state_rollback_is_bit_identical(en50318):
    dyn = CatenaryDynamics.from_statics(en50318)
    dyn.initialize([30.0], [120.0])
    for i in range(5):
        dyn.step(1e-3, [30.0 + i * 0.08], [30.0 + (i + 1) * 0.08], [120.0], [125.0])
    saved = dyn.get_state()
    runs = []
    for _ in range(2):
        dyn.set_state(saved)
        for i in range(20):
            dyn.step(2e-3, [30.4 + i * 0.16], [30.56 + i * 0.16], [125.0], [110.0 + i])
        runs.append((dyn.wire_height([33.6]).copy(), dyn.get_state().u.copy()))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    saved.u[:] = 0.0  # the saved state is a copy, not a view of the model
    dyn.set_state(dyn.get_state())
    assert np.any(dyn.get_state().u != 0.0)


def test_predict_is_the_affine_response_of_step(en50318):
    """predict/commit (implicit coupling) and step (forces given) take the same step."""
    a = CatenaryDynamics.from_statics(en50318)
    b = CatenaryDynamics.from_statics(en50318)
    for d in (a, b):
        d.initialize([30.0], [120.0])
    pred = a.predict(1e-3, [30.08], [120.0], [30.0])
    w_pred = pred.w_free + pred.G @ [150.0]
    assert a.commit(pred, [150.0])
    b.step(1e-3, [30.0], [30.08], [120.0], [150.0])
    assert a.wire_height([30.08])[0] == pytest.approx(w_pred[0], abs=1e-12)
    np.testing.assert_allclose(a.get_state().u, b.get_state().u, rtol=1e-12, atol=1e-15)


KERNELS = [False, True] if modal_kernels.INSTALLED else [False]


@pytest.mark.parametrize("kernels", KERNELS)
@pytest.mark.parametrize("budget_mb", [0.0, 512.0])
def test_a_step_satisfies_the_generalised_alpha_balance(en50318, budget_mb, kernels):
    """One step, from a moving state with two loads, against the generalised-alpha equations as
    written (Chung & Hulbert 1993): (1-a_m) M a1 + a_m M a0 + C [(1-a_f) v1 + a_f v0] +
    K [(1-a_f) u1 + a_f u0] = (1-a_f) F1 + a_f F0 with Newmark's u1, v1. The step itself uses
    one sparse product (M written through S) and, within the memory budget, the precomputed
    responses to unit loads instead of a solve per load; with numba, the free solve and the end
    motion as compiled kernels (the unit loads' budget is their condition): every path must
    satisfy it."""
    dyn = CatenaryDynamics.from_statics(en50318, DynamicsOptions(rho_inf=0.8,
                                                                 load_response_budget_mb=budget_mb))
    dyn.use_kernels = kernels
    assert (dyn.operator(1e-3).W is None) == (budget_mb == 0.0)
    x = np.array([30.0, 95.5])
    dyn.initialize(x, [110.0, 100.0])
    for i in range(30):
        dyn.step(1e-3, x + i * 0.08, x + (i + 1) * 0.08, [110.0 + i, 100.0], [111.0 + i, 99.0])
    s0 = dyn.get_state()
    assert not s0.slack.any()
    x0, x1 = x + 2.4, x + 2.48
    f0, f1 = np.array([140.0, 99.0]), np.array([150.0, 80.0])
    dyn.step(1e-3, x0, x1, f0, f1)
    s1 = dyn.get_state()
    am, af, g, b, dt = dyn.am, dyn.af, dyn.gamma, dyn.nb, 1e-3
    np.testing.assert_allclose(s1.u, s0.u + dt * s0.v + dt * dt * ((0.5 - b) * s0.a + b * s1.a),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(s1.v, s0.v + dt * ((1 - g) * s0.a + g * s1.a), rtol=0, atol=1e-14)
    M, K = dyn.M, dyn.K
    C = dyn.alpha * M + dyn.beta * K
    lhs = (M @ ((1 - am) * s1.a + am * s0.a) + C @ ((1 - af) * s1.v + af * s0.v)
           + K @ ((1 - af) * s1.u + af * s0.u))
    rhs = (1 - af) * dyn.load_vector(x1, f1) + af * dyn.load_vector(x0, f0)
    scale = np.abs(M @ s1.a).max() + np.abs(K @ s1.u).max()
    assert np.abs(lhs - rhs).max() < 1e-9 * scale
    # the path asked for is the path taken: the compiled free solve needs the unit loads'
    # responses (K's band is made at its first use), the numpy one never makes it
    assert (dyn._Kr is not None) == (kernels and budget_mb > 0.0)


@pytest.mark.parametrize("kernels", KERNELS)
def test_the_step_is_the_reference_step_to_round_off(en50318, kernels):
    """The step of dynamics.py (one sparse product, precomputed unit-load responses, slack
    tables cached per set, the state as one block; with numba the free solve and the end motion
    compiled) against the step it replaced (dynamics_reference.py, commit cd6d264): two
    pantograph loads with a varying force that slackens droppers, 400 steps of the active-set
    loop a driver runs, with a rollback."""
    from catenary_fmu.dynamics_reference import ReferenceCatenaryDynamics

    cores = [CatenaryDynamics.from_statics(en50318),
             ReferenceCatenaryDynamics.from_statics(en50318,
                                                    DynamicsOptions(load_response_budget_mb=0.0))]
    cores[0].use_kernels = kernels
    out = []
    for cat in cores:
        x = np.array([100.0, 140.0])
        f = np.array([120.0, 120.0])
        cat.initialize(x, f)
        slack, heights = 0, []
        for i in range(400):
            if i == 200:
                saved = cat.get_state()
            if i == 250:
                cat.set_state(saved)  # a master's rollback: the state comes back as a copy
            x1 = x + 300 / 3.6 * 1e-3
            f1 = np.array([150.0 + 120.0 * math.sin(2 * math.pi * 4.0 * i * 1e-3), 110.0])
            for k in range(8):
                if cat.commit(cat.predict(1e-3, x1, f, x), f1, force=k == 7):
                    break
            slack += int(cat.slack.sum())
            heights.append(cat.wire_height(x1))
            x, f = x1, f1
        out.append((np.array(heights), cat.get_state(), slack, cat.support_uplift()))
    (h_new, s_new, n_new, up_new), (h_ref, s_ref, n_ref, up_ref) = out
    assert n_ref > 50 and n_new == n_ref  # droppers slackened, the same ones at the same steps
    np.testing.assert_allclose(h_new, h_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_new.u, s_ref.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_new.a, s_ref.a, rtol=0, atol=1e-7 * np.abs(s_ref.a).max())
    np.testing.assert_allclose(up_new, up_ref, rtol=0, atol=1e-12)


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed")
def test_one_loads_compiled_step_is_the_numpy_step_to_round_off(en50318):
    """One load (every one-pantograph run): with the kernels its prediction and commit are one
    compiled call each (dynamics.py _fe_predict_one / _fe_commit_one, the slack droppers'
    Woodbury correction inside); against the numpy step through a force that slackens droppers,
    the active-set retries, a rollback and a step of a load that carries no force."""
    cores = [CatenaryDynamics.from_statics(en50318) for _ in range(2)]
    cores[1].use_kernels = False
    out = []
    for cat in cores:
        x, f = np.array([100.0]), np.array([120.0])
        cat.initialize(x, f)
        slack, retries, heights, G = 0, 0, [], []
        for i in range(400):
            if i == 200:
                saved = cat.get_state()
            if i == 250:
                cat.set_state(saved)
            x1 = x + 300 / 3.6 * 1e-3
            f1 = np.array([150.0 + 120.0 * math.sin(2 * math.pi * 4.0 * i * 1e-3)])
            for k in range(8):
                pred = cat.predict(1e-3, x1, f, x)
                if cat.commit(pred, f1, force=k == 7):
                    break
                retries += 1
            slack += int(cat.slack.sum())
            heights.append(cat.wire_height(x1))
            G.append(pred.G[0, 0])
            x, f = x1, f1
        with pytest.raises(DynamicsError, match="end force"):  # one per load, on either path
            cat.commit(cat.predict(1e-3, x + 0.08, f, x), [120.0, 120.0])
        free = cat.predict(1e-3, x + 0.08, [0.0], x, loaded=[False])  # no compliance column
        assert free.G.shape == (1, 1) and free.G[0, 0] == 0.0
        assert cat.commit(free, [0.0])
        out.append((np.array(heights), np.array(G), cat.get_state(), slack, retries,
                    cat.support_uplift()))
    (h_k, G_k, s_k, n_k, r_k, up_k), (h_n, G_n, s_n, n_n, r_n, up_n) = out
    assert cores[0]._Kr is not None and cores[1]._Kr is None  # each took the path asked for
    assert n_n > 50 and r_n > 5 and (n_k, r_k) == (n_n, r_n)  # the same slack droppers
    np.testing.assert_allclose(h_k, h_n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(G_k, G_n, rtol=1e-12)
    np.testing.assert_allclose(s_k.u, s_n.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_k.a, s_n.a, rtol=0, atol=1e-7 * np.abs(s_n.a).max())
    np.testing.assert_array_equal(s_k.slack, s_n.slack)
    np.testing.assert_allclose(up_k, up_n, rtol=0, atol=1e-12)


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed")
def test_the_compiled_fe_step_compiles_nothing_while_stepping(en50318):
    """The set-up warms every kernel of the finite-element step (fe_numba.warm) in the layouts
    the step passes: one load, then two, through slack droppers (one, then several at once),
    need no further compiled signature (one compiled inside a run costs it a second or more)."""
    dyn = CatenaryDynamics.from_statics(en50318)
    assert dyn._kernels_loaded()
    count = {k: len(getattr(modal_kernels, k).signatures) for k in modal_kernels.FE_KERNELS}
    most = 0
    for x0 in ((100.0,), (100.0, 140.0)):
        x = np.array(x0)
        f = np.full(x.size, 120.0)
        dyn.initialize(x, f)
        for i in range(300):
            f1 = np.full(x.size, 150.0 + 140.0 * math.sin(2 * math.pi * 4.0 * i * 1e-3))
            dyn.step(1e-3, x, x + 0.0833, f, f1)
            most = max(most, int(dyn.slack.sum()))
            x, f = x + 0.0833, f1
    assert most >= 2  # several droppers slack at once: the Woodbury columns in F order
    assert {k: len(getattr(modal_kernels, k).signatures)
            for k in modal_kernels.FE_KERNELS} == count


def test_a_process_keeps_form_found_lines_as_copies():
    """create_catenary keeps a line's form-finding for the process's later models (a sweep
    worker's runs): each model gets its own copy, equal to a fresh form-finding, so changing
    one model's statics cannot reach another's."""
    from catenary_fmu import core

    config = {"line": "en50318-2002", "element_length_m": 2.0, "presag_per_mille": 0.3}
    a = core.create_catenary(config)
    b = core.create_catenary(config)
    fresh = form_find(load_line("en50318-2002").with_presag(0.3),
                      MeshOptions(element_length_m=2.0, dim=2))
    assert a.setup.q is not b.setup.q and a.setup.structure is not b.setup.structure
    np.testing.assert_array_equal(a.setup.q, fresh.q)
    np.testing.assert_array_equal(b.setup.L0, fresh.L0)
    a.setup.q[:] = 0.0
    assert np.array_equal(core.create_catenary(config).setup.q, fresh.q)
    other = core.create_catenary({**config, "presag_per_mille": 0.6})  # another line
    assert not np.array_equal(other.setup.q, fresh.q)

"""The co-simulation view of the cores: the catenary's step prediction and the pantograph's
implicit contact against it reproduce the direct driver's monolithic coupling."""

import numpy as np
import pytest

from catenary_fmu.core import CatenaryStepper, create_catenary
from drive import direct_run
from pantograph_fmu.core import create_pantograph

V = 300 / 3.6
DT = 1e-3


def test_predicted_implicit_stepping_equals_the_direct_driver():
    """What the FMU master does (catenary predicts w_end = w_free + g f_end; the pantograph
    solves its contact against that; the catenary takes the step with f_end as a force rate)
    gives the direct driver's forces to round-off."""
    ref = direct_run({"line": "en50318-2002", "element_length_m": 1.0},
                     [{"preset": "en50318-2002"}], speed_m_s=V, start_m=30.0,
                     end_m=30.0 + V * 0.6, time_step_s=DT)

    stepper = CatenaryStepper(create_catenary({"line": "en50318-2002", "element_length_m": 1.0,
                                               "time_step_s": DT}), 1)
    pan = create_pantograph({"preset": "en50318-2002"})
    x = np.array([30.0])
    # the same static start as the direct driver
    f = ref.contact_force_N[0].copy()
    stepper.initialize(x, f, [V])
    pan.initialize(float(stepper.wire_height[0]), V,
                   working_height=stepper.dyn.info["contact_wire_height_m"])
    assert pan.contact_force == pytest.approx(f[0], abs=1e-6)
    forces = [pan.contact_force]
    for i in range(1, ref.time_s.size):
        pan.step_against(DT, float(stepper.wire_height[0]), float(stepper.wire_velocity[0]), V,
                         float(stepper.w_free[0]), float(stepper.G[0, 0]))
        f1 = np.array([pan.contact_force])
        stepper.do_step(DT, x, [V], f, (f1 - f) / DT)
        x, f = x + V * DT, f1
        forces.append(f1[0])
    np.testing.assert_allclose(forces, ref.contact_force_N[:, 0], atol=1e-5)


def test_stepper_state_restores_the_prediction():
    stepper = CatenaryStepper(create_catenary({"line": "en50318-2002", "element_length_m": 2.0}), 2)
    stepper.initialize([30.0, 10.0], [120.0, 110.0], [V, V])
    stepper.do_step(DT, [30.0, 10.0], [V, V], [120.0, 110.0], [1000.0, -500.0])
    saved = stepper.get_state()
    w_free, G = stepper.w_free.copy(), stepper.G.copy()
    stepper.do_step(DT, [30.0 + V * DT, 10.0 + V * DT], [V, V], [121.0, 109.5], [0.0, 0.0])
    stepper.set_state(saved)
    assert np.array_equal(stepper.w_free, w_free) and np.array_equal(stepper.G, G)
    assert G[0, 0] > 0 and abs(G[0, 1]) < 1e-3 * G[0, 0]  # 20 m apart: barely coupled in 1 ms


@pytest.mark.parametrize("case", range(40))
def test_one_pantographs_contact_solve_is_the_general_solve(case):
    """The plain-float contact solve of one pantograph gives the general (array) solve's
    numbers exactly, through Newton steps, brackets and bisections: trials with a contact
    switch (force 0 below a height), steep and flat slopes, a start at zero force."""
    from orchestrator.master.coupling import _solve_many, _solve_one

    rng = np.random.default_rng(case)
    G = np.array([[rng.uniform(1e-6, 5e-4)]])
    k = rng.uniform(1e3, 3e5)  # the pantograph's stiffness against the wire (N/m)
    w0 = rng.uniform(-2e-3, 2e-3)
    p0 = rng.uniform(0.0, 300.0)

    def trial(f):  # force falls as the wire rises, clipped at zero (loss of contact)
        w = float(G[0, 0] * f[0])
        return np.array([max(p0 - k * (w - w0) - 0.3 * k * max(w - w0, 0.0), 0.0)])

    f0 = np.array([rng.choice([0.0, rng.uniform(0.0, 400.0)])])
    slope = np.array([rng.choice([0.0, -rng.uniform(0.0, 2 * k)])])
    a = _solve_one(trial, float(f0[0]), float(G[0, 0]), float(slope[0]), 1e-7, 40)
    b = _solve_many(trial, f0, G, slope, 1e-7, 40)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def test_direct_drivers_one_pantograph_solve_is_the_trial_steps_solve(monkeypatch):
    """One pantograph: the direct driver lets the pantograph core solve the contact in its own
    step (step_against) instead of trial steps; both find the same end forces (to the trial
    solve's tolerance, 1e-7 relative) through losses of contact and slack droppers."""
    from orchestrator.master.monolithic import Monolithic

    v = 360 / 3.6  # with 30 N of static force: in contact about half the time
    run = dict(speed_m_s=v, start_m=30.0, end_m=30.0 + v * 0.8, time_step_s=DT)
    cat, pans = {"line": "en50318-2002", "element_length_m": 2.0}, [
        {"preset": "en50318-2002", "static_force_N": 30.0}]
    calls = []
    start = Monolithic.start

    def counting(self, tick):
        start(self, tick)
        calls.append(self._against is not None)

    monkeypatch.setattr(Monolithic, "start", counting)
    own = direct_run(cat, pans, **run)

    def trials_only(self, tick):
        start(self, tick)
        self._against = None

    monkeypatch.setattr(Monolithic, "start", trials_only)
    trials = direct_run(cat, pans, **run)
    assert calls == [True]
    f_own, f_trials = own.contact_force_N[:, 0], trials.contact_force_N[:, 0]
    lost = f_trials <= 1e-5
    assert 100 < lost.sum() < 700 and np.count_nonzero(np.diff(lost)) > 10  # losses, landings
    np.testing.assert_allclose(f_own, f_trials, rtol=0, atol=1e-7 * 300.0)
    np.testing.assert_allclose(own.wire_height_m, trials.wire_height_m, rtol=0, atol=1e-9)

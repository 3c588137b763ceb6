"""The FMU master's algorithms against mock slaves: call order, exact tick times, values passed.

The mocks are linear stand-ins: the 'catenary' answers its force input with a wire height
(w = 5.3 + c * force at the step end), the 'pantograph' its wire input with a force
(f = 100 - k (w_end - 5.3)); both record every call.
"""

import numpy as np
import pytest

from orchestrator.master.execution import Execution
from orchestrator.master.fmu_system import FmuSystem
from orchestrator.scenario import scenario_in_code
from orchestrator.slaves.base import Variable

H = 1e-3
V = 10.0
C, K = 1e-4, 1000.0


class Mock:
    can_get_set_state = True

    def __init__(self, name, inputs, outputs, extra=()):
        self.name = name
        self.values = {n: 0.0 for n in (*inputs, *outputs, *extra)}
        self.variables = {n: Variable(n, i, "Real", "input" if n in inputs else "output",
                                      "continuous", None, None, 0.0)
                          for i, n in enumerate(self.values)}
        self.calls = []

    # FmuSlave's surface used by the master
    def set_parameters(self, values):
        self.calls.append(("parameters", dict(values)))

    def enter_initialization(self, t):
        self.calls.append(("enter", t))

    def exit_initialization(self):
        self.calls.append(("exit",))

    def set_real(self, names, values):
        self.values.update(zip(names, map(float, values)))
        self.update()

    def get_real(self, names):
        return [self.values[n] for n in names]

    def get_integer(self, names):
        return [int(self.values[n]) for n in names]

    def fast(self, names):
        return (lambda vals: self.set_real(names, vals)), (lambda: self.get_real(names))

    def do_step(self, t, dt):
        self.calls.append(("step", t, dt, dict(self.values)))
        self.step(dt)

    raw_step = do_step

    def get_state(self):
        return dict(self.values)

    def set_state(self, state):
        self.calls.append(("rollback",))
        self.values = dict(state)

    def free_state(self, state):
        pass

    def last_log_lines(self):
        return []

    def error(self, what, exc):
        return RuntimeError(what)

    def update(self):
        pass


class MockCatenary(Mock):
    def __init__(self):
        super().__init__("catenary", ["pantograph_1.x", "pantograph_1.speed", "pantograph_1.force",
                                      "pantograph_1.force_rate"],
                         ["pantograph_1.wire_height", "pantograph_1.wire_velocity",
                          "pantograph_1.wire_height_free", "pantograph_1.compliance_1",
                          "nominal_contact_wire_height", "n_supports", "support_1.x",
                          "support_1.uplift"])
        self.values.update({"n_supports": 1, "nominal_contact_wire_height": 5.3,
                            "pantograph_1.compliance_1": C, "pantograph_1.wire_height_free": 5.3})
        self.update()

    def update(self):  # in initialisation: the static answer to the force input
        if not any(c[0] == "step" for c in self.calls):
            self.values["pantograph_1.wire_height"] = 5.3 + C * self.values["pantograph_1.force"]

    def step(self, dt):
        """The wire answers the end force about its published prediction, which then moves
        up by 1 mm per step (a wire the pantograph has to follow)."""
        f_end = self.values["pantograph_1.force"] + self.values["pantograph_1.force_rate"] * dt
        w_free = self.values["pantograph_1.wire_height_free"]
        self.values["pantograph_1.wire_height"] = w_free + C * f_end
        self.values["pantograph_1.wire_height_free"] = w_free + 1e-3


class MockPantograph(Mock):
    def __init__(self):
        super().__init__("pantograph_1", ["wire_height", "wire_velocity", "speed",
                                          "wire_height_rate"],
                         ["contact_force", "head_height"], extra=["working_height"])
        self.update()

    def update(self):
        if not any(c[0] == "step" for c in self.calls):
            self.values["contact_force"] = 100.0 - K * (self.values["wire_height"] - 5.3)

    def step(self, dt):
        w_end = self.values["wire_height"] + self.values["wire_height_rate"] * dt
        self.values["contact_force"] = 100.0 - K * (w_end - 5.3)


class Run:
    """One run of the master's execution over the mocks."""

    def __init__(self, cat, pan, algorithm="auto", end_m=1.1, **run):
        self.system = FmuSystem(cat, [pan], {}, [{}])
        self.execution = Execution(scenario_in_code(
            catenary={}, pantographs=[{}], speed_m_s=V, start_m=1.0, end_m=end_m,
            time_step_s=H, algorithm=algorithm, **run), self.system)
        self.algorithm = self.execution.algorithm.name
        self.algorithm_reason = self.execution.algorithm.reason

    def run(self):
        return self.execution.run()


def run(algorithm, n=5):
    cat, pan = MockCatenary(), MockPantograph()
    r = Run(cat, pan, algorithm, end_m=1.0 + V * H * n)
    ts = r.run()
    return ts, cat, pan, r


def steps(mock):
    return [c for c in mock.calls if c[0] == "step"]


# the exact coupled answer: f = 100 - K C f  ->  f = 100 / (1 + K C)
F_EXACT = 100.0 / (1 + K * C)


def test_static_start_is_the_fixed_point_and_ticks_are_exact():
    ts, cat, pan, r = run("jacobi")
    assert ts.contact_force_N[0, 0] == pytest.approx(F_EXACT, abs=1e-8)
    times = [c[1] for c in steps(cat)]
    assert times == [i * H for i in range(5)]  # integer clock, no accumulated drift
    assert all(c[2] == H for c in steps(cat) + steps(pan))
    np.testing.assert_allclose(ts.x_m[:, 0], 1.0 + V * H * np.arange(6))
    assert r.algorithm == "jacobi" and r.algorithm_reason == "asked for"


def test_jacobi_passes_start_of_step_values_held():
    ts, cat, pan, _ = run("jacobi")
    order = [c[0] + ":" + m.name for m in (cat, pan) for c in m.calls if c[0] == "step"]
    assert len(order) == 10
    for i, (cs, ps) in enumerate(zip(steps(cat), steps(pan))):
        assert ps[3]["wire_height_rate"] == 0.0 and cs[3]["pantograph_1.force_rate"] == 0.0
        # both get what the other had at the start of the step
        assert cs[3]["pantograph_1.force"] == pytest.approx(ts.contact_force_N[i, 0])
        assert ps[3]["wire_height"] == pytest.approx(ts.wire_height_m[i, 0])


def test_gauss_seidel_gives_the_pantograph_the_wire_after_the_catenary_step():
    ts, cat, pan, _ = run("gauss-seidel")
    for i, ps in enumerate(steps(pan)):
        assert ps[3]["wire_height"] == pytest.approx(ts.wire_height_m[i + 1, 0])
        assert ps[3]["wire_height_rate"] == 0.0


def test_extrapolation_passes_the_last_step_slopes():
    ts, cat, pan, _ = run("extrapolation")
    for i, (cs, ps) in enumerate(zip(steps(cat), steps(pan))):
        if i == 0:
            assert cs[3]["pantograph_1.force_rate"] == 0.0
            continue
        f = ts.contact_force_N[:, 0]
        w = ts.wire_height_m[:, 0]
        assert cs[3]["pantograph_1.force_rate"] == pytest.approx((f[i] - f[i - 1]) / H)
        assert ps[3]["wire_height_rate"] == pytest.approx((w[i] - w[i - 1]) / H)


def test_predicted_implicit_rolls_back_trials_and_hands_over_the_solved_force():
    ts, cat, pan, r = run("predicted-implicit")
    assert r.algorithm == "predicted-implicit"
    assert any(c[0] == "rollback" for c in pan.calls)  # trial steps were rolled back
    # the mocks are linear: the solved end force is the exact coupled one of every step,
    # f = 100 - K (w_free + C f - 5.3) with the prediction w_free published before the step
    for i, cs in enumerate(steps(cat)):
        w_free = cs[3]["pantograph_1.wire_height_free"]
        assert ts.contact_force_N[i + 1, 0] == pytest.approx(
            (100.0 - K * (w_free - 5.3)) / (1 + K * C), abs=1e-6)
        f0 = ts.contact_force_N[i, 0]
        f1 = ts.contact_force_N[i + 1, 0]
        assert cs[3]["pantograph_1.force"] + cs[3]["pantograph_1.force_rate"] * H == \
            pytest.approx(f1)
        assert cs[3]["pantograph_1.force"] == pytest.approx(f0)


def test_auto_takes_the_most_accurate_algorithm_the_slaves_support():
    _, _, _, r = run("auto", n=1)
    assert r.algorithm == "predicted-implicit" and "rollback" in r.algorithm_reason
    cat, pan = MockCatenary(), MockPantograph()
    pan.can_get_set_state = False
    r = Run(cat, pan)  # the catenary predicts: the pantograph steps once on its prediction
    assert r.algorithm == "predicted-explicit" and "cannot roll back" in r.algorithm_reason
    with pytest.raises(ValueError, match="algorithm"):
        Run(MockCatenary(), MockPantograph(), "newton")


class MockCatenaryWithoutPrediction(MockCatenary):
    """The same wire without the prediction outputs (a catenary FMU that is not ours)."""

    def __init__(self):
        super().__init__()
        self._free = 5.3
        for name in ("pantograph_1.wire_height_free", "pantograph_1.compliance_1"):
            del self.variables[name]

    def step(self, dt):
        f_end = self.values["pantograph_1.force"] + self.values["pantograph_1.force_rate"] * dt
        self.values["pantograph_1.wire_height"] = self.values["_free"] + C * f_end
        self.values["_free"] += 1e-3

    def update(self):
        self.values.setdefault("_free", 5.3)
        super().update()


def run_with(cat, pan, algorithm="auto", n=5, **config):
    r = Run(cat, pan, algorithm, end_m=config.pop("end_m", 1.0 + V * H * n), **config)
    return r.run(), r


def test_implicit_rolls_every_fmu_back_and_converges_to_the_coupled_answer():
    cat, pan = MockCatenaryWithoutPrediction(), MockPantograph()
    ts, r = run_with(cat, pan)
    assert r.algorithm == "implicit" and "finite-difference" in r.algorithm_reason
    assert any(c[0] == "rollback" for c in cat.calls)
    assert any(c[0] == "rollback" for c in pan.calls)
    cat_steps, pan_steps = steps(cat), steps(pan)
    assert len(cat_steps) == len(pan_steps) > 5  # trial evaluations, each of both FMUs
    # every evaluation of step i is at t = i H, h = H (rolled back, never advanced twice)
    assert sorted({c[1] for c in cat_steps}) == [i * H for i in range(5)]
    assert all(c[2] == H for c in cat_steps + pan_steps)
    for i in range(5):
        last_cat = [c for c in cat_steps if c[1] == i * H][-1]
        last_pan = [c for c in pan_steps if c[1] == i * H][-1]
        f0, f1 = ts.contact_force_N[i, 0], ts.contact_force_N[i + 1, 0]
        # exact coupled answer of the linear mocks: f = 100 - K (w_free_i + C f - 5.3)
        w_free = 5.3 + i * 1e-3
        assert f1 == pytest.approx((100.0 - K * (w_free - 5.3)) / (1 + K * C), abs=1e-6)
        # inputs interpolated over the step: the force from f0 to f1, the wire from w0 to w1
        assert last_cat[3]["pantograph_1.force"] == pytest.approx(f0)
        assert last_cat[3]["pantograph_1.force_rate"] == pytest.approx((f1 - f0) / H, rel=1e-6)
        w0, w1 = ts.wire_height_m[i, 0], ts.wire_height_m[i + 1, 0]
        assert last_pan[3]["wire_height"] == pytest.approx(w0)
        assert last_pan[3]["wire_height_rate"] == pytest.approx((w1 - w0) / H, rel=1e-6)
    assert ts.info["implicit_evaluations_per_step"] >= 1


def test_implicit_holds_the_end_value_for_a_pantograph_without_a_rate_input():
    cat, pan = MockCatenaryWithoutPrediction(), MockPantograph()
    del pan.variables["wire_height_rate"]
    ts, r = run_with(cat, pan)
    assert r.algorithm == "implicit"
    last = [c for c in steps(pan) if c[1] == 2 * H][-1]
    assert last[3]["wire_height"] == pytest.approx(ts.wire_height_m[3, 0])


def test_without_rollback_or_prediction_auto_falls_back_to_extrapolation_and_says_why():
    cat, pan = MockCatenaryWithoutPrediction(), MockPantograph()
    cat.can_get_set_state = False
    _, r = run_with(cat, pan, n=1)
    assert r.algorithm == "extrapolation" and "catenary cannot roll back" in r.algorithm_reason
    with pytest.raises(Exception, match="implicit coupling rolls every FMU back"):
        run_with(MockCatenaryWithoutPrediction(), _no_rollback(MockPantograph()), "implicit")


def _no_rollback(mock):
    mock.can_get_set_state = False
    return mock


def test_a_speed_event_changes_the_kinematics_on_the_integer_clock():
    from orchestrator.master.schedule import SpeedEvent

    cat, pan = MockCatenary(), MockPantograph()
    # 10 m/s, then 20 m/s from t = 2 ms reached over 2 ms (ramp), to x = 1.2 m
    ts, r = run_with(cat, pan, "jacobi", end_m=1.2, events=(SpeedEvent(2 * H, 20.0, 2 * H),))
    v_tick = np.array([10, 10, 10, 15] + [20] * 12)
    v_step = 0.5 * (v_tick[1:] + v_tick[:-1])
    x = 1.0 + np.concatenate(([0], np.cumsum(v_step * H)))
    n = ts.x_m.shape[0]
    np.testing.assert_allclose(ts.x_m[:, 0], x[:n], atol=1e-12)
    assert ts.x_m[-1, 0] >= 1.2 - 1e-9 > ts.x_m[-2, 0]
    for i, (cs, ps) in enumerate(zip(steps(cat), steps(pan))):
        assert cs[3]["pantograph_1.speed"] == pytest.approx(v_step[i])
        assert cs[3]["pantograph_1.x"] == pytest.approx(x[i])
        assert ps[3]["speed"] == pytest.approx(v_step[i])
    assert ts.info["events"][0]["speed_km_h"] == pytest.approx(72.0)


def test_an_uplift_event_reaches_the_pantograph_from_its_time_on():
    from orchestrator.master.schedule import UpliftEvent

    cat, pan = MockCatenary(), MockPantograph()
    pan.variables["uplift_change"] = Variable("uplift_change", 99, "Real", "input",
                                              "continuous", "N", None, 0.0)
    pan.values["uplift_change"] = 0.0
    ts, r = run_with(cat, pan, "jacobi", n=6, events=(UpliftEvent(3 * H, 25.0),))
    assert [c[3]["uplift_change"] for c in steps(pan)] == [0, 0, 0, 25, 25, 25]
    # a pantograph without the input: refused before anything runs, naming it
    with pytest.raises(Exception, match="pantograph_1 has no input uplift_change"):
        run_with(MockCatenary(), MockPantograph(), events=(UpliftEvent(3 * H, 25.0),))


def test_the_observer_records_further_variables_at_every_tick():
    cat, pan = MockCatenary(), MockPantograph()
    ts, _ = run_with(cat, pan, "jacobi", record=("pantograph_1.contact_force",
                                                 "catenary.pantograph_1.wire_height"))
    np.testing.assert_allclose(ts.extra["pantograph_1.contact_force"], ts.contact_force_N[:, 0])
    np.testing.assert_allclose(ts.extra["catenary.pantograph_1.wire_height"],
                               ts.wire_height_m[:, 0])
    with pytest.raises(Exception) as err:
        run_with(MockCatenary(), MockPantograph(), record=("pantograph_1.nope", "roof.x",
                                                           "catenary.n_supports"))
    text = str(err.value)
    assert "no variable 'nope'" in text and "no instance 'roof'" in text


def test_a_non_finite_output_names_the_fmu_and_the_variable():
    from orchestrator.master.execution import CouplingError

    class NanPantograph(MockPantograph):
        def step(self, dt):
            super().step(dt)
            if len([c for c in self.calls if c[0] == "step"]) >= 3:
                self.values["contact_force"] = float("nan")

    with pytest.raises(CouplingError) as err:
        run_with(MockCatenary(), NanPantograph(), "jacobi")
    assert "pantograph_1.contact_force = nan" in str(err.value)
    assert err.value.partial.time_s.size == 3  # what was recorded before is kept


def test_predicted_explicit_steps_the_pantograph_on_the_predicted_wire_once():
    """No rollback: the pantograph gets the wire the catenary predicts at the step end under
    the extrapolated force (ramped, since this mock takes a rate), the catenary then the force
    ramped to the pantograph's own end force."""
    cat, pan = MockCatenary(), MockPantograph()
    pan.can_get_set_state = False
    ts, r = run_with(cat, pan)
    assert r.algorithm == "predicted-explicit"
    assert not any(c[0] == "rollback" for c in pan.calls)
    f = ts.contact_force_N[:, 0]
    for i, (cs, ps) in enumerate(zip(steps(cat), steps(pan))):
        guess = 2 * f[i] - (f[i - 1] if i else f[0])
        w_end = cs[3]["pantograph_1.wire_height_free"] + C * guess
        w0 = ts.wire_height_m[i, 0]
        assert ps[3]["wire_height"] == pytest.approx(w0)
        assert ps[3]["wire_height_rate"] == pytest.approx((w_end - w0) / H, rel=1e-9)
        assert cs[3]["pantograph_1.force"] + cs[3]["pantograph_1.force_rate"] * H == \
            pytest.approx(f[i + 1])


"""The FMU master's algorithms against mock slaves: call order, exact tick times, values passed.

The mocks are linear stand-ins: the 'catenary' answers its force input with a wire height
(w = 5.3 + c * force at the step end), the 'pantograph' its wire input with a force
(f = 100 - k (w_end - 5.3)); both record every call.
"""

import numpy as np
import pytest

from orchestrator.fmi_master import FmuPantograph, FmuRun, FmuRunConfig
from orchestrator.fmi_slave import Variable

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


def run(algorithm, n=5):
    cat, pan = MockCatenary(), MockPantograph()
    cfg = FmuRunConfig(catenary_fmu=None, catenary_parameters={}, speed_m_s=V,
                       pantographs=(FmuPantograph(None, {}),), start_m=1.0,
                       end_m=1.0 + V * H * n, time_step_s=H, algorithm=algorithm)
    r = FmuRun(cfg, slaves=(cat, [pan]))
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
    cfg = FmuRunConfig(catenary_fmu=None, catenary_parameters={}, speed_m_s=V,
                       pantographs=(FmuPantograph(None, {}),), start_m=1.0, end_m=1.1,
                       time_step_s=H)
    r = FmuRun(cfg, slaves=(cat, [pan]))
    assert r.algorithm == "extrapolation" and "do not support implicit" in r.algorithm_reason
    with pytest.raises(ValueError, match="algorithm"):
        FmuRun(FmuRunConfig(catenary_fmu=None, catenary_parameters={}, speed_m_s=V,
                            pantographs=(FmuPantograph(None, {}),), start_m=1.0, end_m=1.1,
                            algorithm="newton"), slaves=(MockCatenary(), [MockPantograph()]))

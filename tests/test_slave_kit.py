"""The slave kit's get_real / set_real (orchestrator/build/slave_kit.py): the plans that gather
array-backed variables a slice at a time must give exactly what pythonfmu's own per-variable
path gives, in any order, with repeats, across row views of a matrix, with refreshes and in
every mode; what the plans do not cover (parameters, calculated values, unknown references,
outputs set from outside) takes pythonfmu's path and fails as it does."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial

from orchestrator.build import slave_kit as kit


class Demo(kit.Slave):
    """Inputs (3), outputs (2), a 2 x 2 matrix output held in row views with a refresh, an
    Integer output and a calculated Real behind a plain getter."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.inputs = np.array([1.5, -2.25, 3.0])
        self.outputs = np.array([10.0, 20.0])
        self.matrix = np.zeros((2, 2))
        self.count = np.zeros(1, dtype=np.int64)
        self.refreshed = 0
        self.started = 0
        for i, name in enumerate(("a", "b", "c")):
            self._input(name, self.inputs, i, "m", f"input {name}")
        for i, name in enumerate(("y0", "y1")):
            self._output(name, self.outputs, i, f"output {name}", unit="N")
        for k in range(2):
            for j in range(2):
                self._output(f"m{k}{j}", self.matrix[k], j, "matrix", unit="m/N",
                             refresh=self._refresh)
        self._output("count", self.count, 0, "an Integer", kind=kit.Integer)
        self.register_variable(kit.Real("calc", causality=Fmi2Causality.calculatedParameter,
                                        variability=Fmi2Variability.fixed,
                                        initial=Fmi2Initial.calculated, getter=lambda: 42.0))
        self._parameter(kit.Real, "p", "a parameter")
        self._params["p"] = 7.0

    def _refresh(self):
        self.refreshed += 1
        self.matrix[:] = self.inputs[0] * np.array([[1.0, 2.0], [3.0, 4.0]])

    def _static_start(self):
        self.started += 1
        self.outputs[:] = self.inputs[:2] * 2.0


def make():
    slave = Demo(instance_name="demo")
    names = {v.name: vr for vr, v in slave.vars.items()}
    return slave, names


def test_reads_equal_pythonfmus_path_in_any_order():
    slave, names = make()
    real = [names[n] for n in ("a", "b", "c", "y0", "y1", "m00", "m01", "m10", "m11")]
    rng = random.Random(12)
    for mode in (kit.INSTANTIATED, kit.STEPPING):
        slave._mode = mode
        for _ in range(200):
            vrs = [rng.choice(real) for _ in range(rng.randint(1, 12))]  # repeats, any order
            slave.inputs[:] = [rng.uniform(-5, 5) for _ in range(3)]
            slave.outputs[:] = [rng.uniform(-5, 5) for _ in range(2)]
            got = slave.get_real(vrs)
            want = Fmi2Slave.get_real(slave, vrs)
            assert type(got) is list and all(type(v) is float for v in got)
            assert [v.hex() for v in got] == [v.hex() for v in want]


def test_the_matrix_rows_are_one_run_and_the_refresh_runs_once_per_read():
    slave, names = make()
    slave._mode = kit.STEPPING
    vrs = [names[n] for n in ("y0", "y1", "m00", "m01", "m10", "m11")]
    before = slave.refreshed
    assert slave.get_real(vrs) == [10.0, 20.0, 1.5, 3.0, 4.5, 6.0]
    assert slave.refreshed == before + 1
    refreshes, runs = slave._get_plans[tuple(vrs)]
    assert len(refreshes) == 1 and len(runs) == 2  # the outputs, then the whole matrix


def test_reads_in_initialisation_bring_the_static_start_up_to_date():
    slave, names = make()
    slave.enter_initialization_mode()
    assert slave.get_real([names["y0"], names["y1"]]) == [3.0, -4.5]
    assert slave.started == 2  # per read, as pythonfmu's getters do it


def test_writes_equal_pythonfmus_path():
    rng = random.Random(3)
    for _ in range(100):
        a, names = make()
        b, _ = make()
        vrs = [names[n] for n in rng.sample(["a", "b", "c"], rng.randint(1, 3))]
        values = [rng.uniform(-1e3, 1e3) for _ in vrs]
        a.set_real(vrs, values)
        Fmi2Slave.set_real(b, vrs, values)
        assert a.inputs.tobytes() == b.inputs.tobytes()


def test_what_the_plans_do_not_cover_takes_pythonfmus_path():
    slave, names = make()
    slave._mode = kit.STEPPING
    assert slave.get_real([names["calc"], names["a"]]) == [42.0, 1.5]
    assert slave.get_real([names["p"]]) == [7.0]
    # an unknown reference and an Integer read as Real fail as pythonfmu's path does (NaN,
    # logged), never an exception into the C wrapper
    assert all(math.isnan(v) for v in slave.get_real([names["a"], 999]))
    assert all(math.isnan(v) for v in slave.get_real([names["count"]]))
    assert slave.get_real([names["y0"]]) == [10.0]  # and the slave still answers
    # an output has no setter: setting it fails and changes nothing
    slave.set_real([names["y0"]], [5.0])
    assert slave.outputs[0] == 10.0
    assert any("set_real failed" in str(getattr(m, "msg", m)) for m in slave.log_queue)


@pytest.mark.parametrize("count", [0, 2, 4])
def test_a_value_list_of_the_wrong_length_is_refused(count):
    slave, names = make()
    vrs = [names["a"], names["b"], names["c"]]
    slave.set_real(vrs, [9.0] * count)  # pythonfmu's path: zip sets what pairs up
    want = np.array([1.5, -2.25, 3.0])
    want[:min(count, 3)] = 9.0
    assert slave.inputs.tolist() == want.tolist()

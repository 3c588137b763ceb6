"""A vendor pantograph FMU (its own variable names, mm, mm/s, km/h) run through a scenario's
`map`: `MappedSlave` converts at the FMU boundary, the run checks the FMU against the pantograph
role first and lists every problem, the scenario accepts `fmu`/`map`/`parameters`.

The vendor FMU is a pythonfmu slave written here: two lumped masses (head on a spring-damper over
a frame pushed up by the static force), penalty contact, all in mm. It has no rollback and no
prediction inputs, so the master couples it by extrapolation with the wire held over each step.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from orchestrator.build import fmus as fmu_build  # noqa: E402
from orchestrator.runs.systems import PantographFmu  # noqa: E402
from orchestrator.slaves.base import SlaveError, Variable  # noqa: E402
from orchestrator.slaves.mapped import MappedSlave, MappingError, check_mappings  # noqa: E402
from vendor_fmu import VENDOR_UNITS, build_vendor, rewrite, with_units  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "en50318-2002-300.toml"
STATIC_FORCE_N = 120.0  # the vendor FMU's default static force
MEAN_FORCE_REL = 0.20  # brief: the mean within 20 % of the static force (no aerodynamics)

VENDOR_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class OclVendorTwoMassPantograph(Fmi2Slave):
    author = "vendor"
    description = "two-mass pantograph with penalty contact, mm units"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.z_wire = 5300.0   # mm
        self.v_wire = 0.0      # mm/s
        self.v_train = 0.0     # km/h (unused: no aerodynamics)
        self.F_static = 120.0  # N, on the frame
        self.k_contact = 50.0  # N/mm
        self.m_head, self.m_frame = 7.0, 15.0       # kg
        self.k_head, self.c_head = 10000.0, 20.0     # N/m, Ns/m (head on frame)
        self.c_frame = 70.0                          # Ns/m (frame to ground)
        self._started = False
        self._x = [0.0, 0.0]  # head, frame positions [m]
        self._v = [0.0, 0.0]
        for name in ("z_wire", "v_wire", "v_train"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("F_static", "k_contact"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("F_contact", causality=Fmi2Causality.output,
                                    getter=self._force))
        self.register_variable(Real("z_head", causality=Fmi2Causality.output,
                                    getter=self._head_mm))

    def _kc(self):
        return self.k_contact * 1e3  # N/m

    def _force(self, wire_mm=None):
        if not self._started:
            return self.F_static
        wire = (self.z_wire if wire_mm is None else wire_mm) * 1e-3
        return max(0.0, self._kc() * (self._x[0] - wire))

    def _head_mm(self):
        if not self._started:
            return self.z_wire + self.F_static / self._kc() * 1e3
        return self._x[0] * 1e3

    def exit_initialization_mode(self):
        head = self.z_wire * 1e-3 + self.F_static / self._kc()
        self._x = [head, head + self.F_static / self.k_head]
        self._v = [0.0, 0.0]
        self._started = True

    def do_step(self, current_time, step_size):
        n = max(1, int(round(step_size / 1e-4)))
        h = step_size / n
        (x1, x2), (v1, v2) = self._x, self._v
        for i in range(n):
            wire = self.z_wire + self.v_wire * (i + 1) * h  # mm, the vendor's own extrapolation
            fc = max(0.0, self._kc() * (x1 - wire * 1e-3))
            spring = self.k_head * (x2 - x1) + self.c_head * (v2 - v1)
            v1 += h * (spring - fc) / self.m_head
            v2 += h * (self.F_static - spring - self.c_frame * v2) / self.m_frame
            x1 += h * v1
            x2 += h * v2
        self._x, self._v = [x1, x2], [v1, v2]
        self.z_wire += self.v_wire * step_size  # outputs at the end of the step
        return True
'''
VENDOR_MAP = {"wire_height": "z_wire", "wire_velocity": "v_wire", "speed": "v_train",
              "contact_force": "F_contact", "head_height": "z_head"}


# -- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Our FMUs and the vendor's (with units): {"Catenary", "Pantograph", "Vendor", "dir"}."""
    tmp = tmp_path_factory.mktemp("vendor_run")
    ours = fmu_build.build_fmus(tmp / "fmus")
    raw = build_vendor(tmp / "vendor", VENDOR_SLAVE, "ocl_vendor_two_mass_pantograph",
                       canGetAndSetFMUstate=False, canSerializeFMUstate=False)
    vendor = rewrite(raw, tmp / "Vendor.fmu", with_units(VENDOR_UNITS))
    bad_unit = rewrite(raw, tmp / "BadUnit.fmu", with_units({**VENDOR_UNITS, "v_train": "s"}))
    return {**ours, "Vendor": vendor, "BadUnit": bad_unit, "dir": tmp / "fmus", "tmp": tmp}


def scenario_file(folder: Path, name: str, pantograph: str) -> Path:
    """The EN 50318 300 km/h scenario, short (x = 55..121 m, span 2 evaluated), with the given
    [[pantograph]] table body (TOML) instead of the preset one."""
    text = SCENARIO.read_text(encoding="utf-8")
    for old, new in (('name = "en50318-2002-300"', f'name = "{name}"'),
                     ("start_m = 30.0", "start_m = 55.0"), ("end_m = 570.0", "end_m = 121.0"),
                     ("spans = [5, 6]", "spans = [2, 2]"),
                     ('[[pantograph]]\npreset = "en50318-2002"\noffset_m = 0.0',
                      f"[[pantograph]]\n{pantograph}")):
        assert old in text, old
        text = text.replace(old, new)
    text = text[:text.index("[sources]")]  # the sources talk of the preset pantograph
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def map_toml(mapping) -> str:
    return "map = { " + ", ".join(f'{k} = "{v}"' for k, v in mapping.items()) + " }"


def ocl(*argv) -> tuple[int, str, str]:
    from orchestrator.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([*map(str, argv)])
    return code, out.getvalue(), err.getvalue()


# -- MappedSlave on its own ---------------------------------------------------------------------
class FakeSlave:
    name = "pantograph_1"
    can_get_set_state = True

    def __init__(self):
        self.values = {"z_wire": 0.0, "v_wire": 0.0, "v_train": 0.0, "F_contact": 120.0,
                       "z_head": 5300.0}
        self.variables = {n: Variable(n, i, "Real", "input", "continuous", None, None, None)
                          for i, n in enumerate(self.values)}
        self.steps = []

    def set_real(self, names, values):
        self.values.update(zip(names, values))

    def get_real(self, names):
        return [self.values[n] for n in names]

    def fast(self, names):
        return (lambda vals: self.set_real(names, vals)), (lambda: self.get_real(names))

    def do_step(self, t, dt):
        self.steps.append((t, dt))


def test_mapped_slave_converts_skips_optional_inputs_and_delegates():
    fake = FakeSlave()
    conv = {"wire_height": (1e-3, 0.0), "wire_velocity": (1e-3, 0.0), "speed": (1 / 3.6, 0.0),
            "contact_force": (1.0, 0.0), "head_height": (1e-3, 0.0)}
    p = MappedSlave(fake, VENDOR_MAP, conv)
    assert set(p.variables) == set(VENDOR_MAP)
    assert "wire_height_free" not in p.variables and "working_height" not in p.variables
    p.set_real(["wire_height", "wire_velocity", "speed", "wire_height_rate"],
               [5.3, 0.01, 300 / 3.6, 0.5])
    assert fake.values["z_wire"] == pytest.approx(5300.0)
    assert fake.values["v_wire"] == pytest.approx(10.0)
    assert fake.values["v_train"] == pytest.approx(300.0)
    assert p.get_real(["contact_force", "head_height"]) == pytest.approx([120.0, 5.3])
    setter, getter = p.fast(["wire_height", "wire_velocity", "speed", "wire_height_free",
                             "wire_compliance"])
    setter([5.2, 0.0, 10.0, 5.21, 1e-6])
    assert fake.values["z_wire"] == pytest.approx(5200.0)
    with pytest.raises(SlaveError, match="wire_height_free"):
        getter()
    assert p.fast(["contact_force", "head_height"])[1]() == pytest.approx([120.0, 5.3])
    p.do_step(0.0, 1e-3)
    assert fake.steps == [(0.0, 1e-3)] and p.name == "pantograph_1"
    # rollback is reported as the FMU has it; without the wire-height rate the master does no
    # trial steps against the prediction (master/choice.py looks for the role)
    assert p.can_get_set_state and "wire_height_rate" not in p.variables
    # an optional output the vendor lacks reads as NaN; any other unmapped one is an error
    assert np.isnan(p.get_real(["head_velocity"])[0])
    with pytest.raises(SlaveError, match="maps no variable to wire_compliance"):
        p.get_real(["wire_compliance"])
    with pytest.raises(SlaveError, match="no variable named nope"):
        MappedSlave(fake, {"wire_height": "nope"}, {})


# -- a run --------------------------------------------------------------------------------------
def test_vendor_pantograph_runs_through_the_scenario_map(fmus):
    tmp = fmus["tmp"]
    path = scenario_file(tmp, "vendor-300", f'fmu = "Vendor.fmu"\n{map_toml(VENDOR_MAP)}\n'
                                            "parameters = { k_contact = 50.0 }\noffset_m = 0.0")
    out = tmp / "out"
    code, stdout, err = ocl("run", path, "--out", out, "--fmu-dir", fmus["dir"])
    assert code == 0, err
    # no rollback: one step on the catenary's prediction (predicted-explicit)
    assert "master predicted-explicit" in stdout
    frame = pd.read_parquet(out / "timeseries.parquet")
    force = frame["contact_force_1_N"].to_numpy()
    assert np.all(np.isfinite(force)) and len(force) == 793
    assert abs(force.mean() - STATIC_FORCE_N) < MEAN_FORCE_REL * STATIC_FORCE_N
    assert force.std() > 0.0  # it responds to the wire
    head = frame["head_height_1_m"].to_numpy()
    assert np.all(np.abs(head - 5.3) < 0.2)  # mm converted to m
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "done" and record["master"] == "predicted-explicit"
    assert record["vendor_pantographs"]["1"]["map"] == VENDOR_MAP
    assert record["scenario"]["pantograph"][0]["map"] == VENDOR_MAP
    assert record["fmu_parameters"]["pantographs"] == [{"k_contact": 50.0}]
    metrics = json.loads((out / "metrics.json").read_text())["pantographs"][0]
    assert math.isfinite(metrics["std"])


# -- bad input ----------------------------------------------------------------------------------
def test_every_mapping_problem_is_listed_before_the_run(fmus, tmp_path):
    bad = {**VENDOR_MAP, "wire_height": "z_nope", "wire_velocity": "F_contact"}
    path = scenario_file(fmus["tmp"], "vendor-bad", f'fmu = "BadUnit.fmu"\n{map_toml(bad)}')
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmus["dir"])
    assert code == 2, err
    assert "Traceback" not in err
    assert "5 problems" in err  # F_contact: an output, in N, and contact_force's variable too
    assert "contact_force and wire_velocity are mapped to one variable, 'F_contact'" in err
    assert "wire_height (mapped to z_nope): the FMU has no variable named 'z_nope'" in err
    assert "wire_velocity (mapped to F_contact): causality output, expected input" in err
    assert "speed (mapped to v_train): unit" in err and "cannot be converted" in err
    assert not (tmp_path / "out" / "run.json").exists()  # nothing ran


def test_fmu_run_raises_with_all_problems_of_all_pantographs(fmus):
    pans = (PantographFmu(fmus["Vendor"], mapping={**VENDOR_MAP, "head_height": "nope"}),
            PantographFmu(fmus["BadUnit"], mapping=VENDOR_MAP))
    with pytest.raises(MappingError) as info:
        check_mappings(pans)
    assert len(info.value.problems) == 2
    assert "pantograph_1" in info.value.problems[0] and "nope" in info.value.problems[0]
    assert "pantograph_2" in info.value.problems[1] and "v_train" in info.value.problems[1]


def test_scenario_validation_of_a_vendor_pantograph(fmus, tmp_path):
    path = scenario_file(tmp_path, "vendor-invalid",
                         'fmu = "Missing.fmu"\npreset = "en50318-2002"\n'
                         'map = { wire_height = 5, pressure = "p" }\nparameters = [1]')
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmus["dir"])
    assert code == 2 and "Traceback" not in err
    assert str(path) in err
    assert "pantograph[1].fmu: 'Missing.fmu' does not exist" in err
    # the FMU is missing, so the rest is checked only once it exists
    path.write_text(path.read_text().replace("Missing.fmu", str(fmus["Vendor"])))
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmus["dir"])
    assert code == 2 and "Traceback" not in err and str(path) in err
    for text in ("pantograph[1].preset: unknown key", "pantograph[1].map.wire_height: expected "
                 "the FMU's variable name", "pantograph[1].map.pressure: not a pantograph role",
                 "pantograph[1].parameters: expected a table"):
        assert text in err, text


def test_direct_driver_refuses_a_vendor_fmu(fmus, tmp_path):
    path = scenario_file(tmp_path, "vendor-direct",
                         f'fmu = "{fmus["Vendor"]}"\n{map_toml(VENDOR_MAP)}')
    code, _, err = ocl("run", path, "--driver", "direct", "--out", tmp_path / "out")
    assert code == 2 and "Traceback" not in err
    assert "use --driver fmu" in err


# -- a vendor FMU with rollback, a wire-rate input, heights with a unit offset, uplift input ------
ROLLBACK_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

ZERO_MM = 5000.0  # heights are exchanged in mm above 5 m (unit "mm_above_5m": offset 5 m)


class OclVendorRollbackPantograph(Fmi2Slave):
    author = "vendor"
    description = "two-mass pantograph, heights in mm above 5 m, with rollback"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.z_wire = 300.0     # mm above 5 m
        self.z_wire_rate = 0.0  # mm/s, the wire's motion over the coming step
        self.v_wire = 0.0       # mm/s
        self.v_train = 0.0      # km/h
        self.dF = 0.0           # N, change of the static force (an event)
        self.F_static = 120.0   # N
        self.k_contact = 50.0   # N/mm
        self.m_head, self.m_frame = 7.0, 15.0
        self.k_head, self.c_head, self.c_frame = 10000.0, 20.0, 70.0
        self._started = False
        self._x = [0.0, 0.0]
        self._v = [0.0, 0.0]
        for name in ("z_wire", "z_wire_rate", "v_wire", "v_train", "dF"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("F_static", "k_contact"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("F_contact", causality=Fmi2Causality.output,
                                    getter=self._force))
        self.register_variable(Real("z_head", causality=Fmi2Causality.output,
                                    getter=self._head))

    def _kc(self):
        return self.k_contact * 1e3

    def _wire_m(self, z_mm):
        return (z_mm + ZERO_MM) * 1e-3

    def _force(self):
        if not self._started:
            return self.F_static
        return max(0.0, self._kc() * (self._x[0] - self._wire_m(self.z_wire)))

    def _head(self):
        if not self._started:
            return self.z_wire + self.F_static / self._kc() * 1e3
        return self._x[0] * 1e3 - ZERO_MM

    def exit_initialization_mode(self):
        head = self._wire_m(self.z_wire) + self.F_static / self._kc()
        self._x = [head, head + self.F_static / self.k_head]
        self._v = [0.0, 0.0]
        self._started = True

    def do_step(self, current_time, step_size):
        n = max(1, int(round(step_size / 1e-4)))
        h = step_size / n
        (x1, x2), (v1, v2) = self._x, self._v
        lift = self.F_static + self.dF
        for i in range(n):
            wire = self._wire_m(self.z_wire + self.z_wire_rate * (i + 1) * h)
            fc = max(0.0, self._kc() * (x1 - wire))
            spring = self.k_head * (x2 - x1) + self.c_head * (v2 - v1)
            v1 += h * (spring - fc) / self.m_head
            v2 += h * (lift - spring - self.c_frame * v2) / self.m_frame
            x1 += h * v1
            x2 += h * v2
        self._x, self._v = [x1, x2], [v1, v2]
        self.z_wire += self.z_wire_rate * step_size
        return True

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state.update(_x=list(self._x), _v=list(self._v), _started=self._started)
        return state
'''
ROLLBACK_MAP = {"wire_height": "z_wire", "wire_height_rate": "z_wire_rate",
                "wire_velocity": "v_wire", "speed": "v_train", "contact_force": "F_contact",
                "head_height": "z_head", "uplift_change": "dF"}
ROLLBACK_UNITS = {"z_wire": "mm_above_5m", "z_head": "mm_above_5m", "z_wire_rate": "mm/s",
                  "v_wire": "mm/s", "v_train": "km/h", "F_contact": "N", "dF": "N"}
ROLLBACK_BASE = {**__import__("vendor_fmu").BASE_UNITS,
                 "mm_above_5m": {"m": "1", "factor": "0.001", "offset": "5.0"}}
# Both implicit schemes solve the same coupled steps; they differ only where a dropper changes
# state inside a step: the catenary's prediction assumes the droppers of the step start, the
# general implicit scheme re-steps the catenary itself (seen: 0.085 N at most, std 1e-4).
SAME_COUPLED_STEP_N = 0.5
SAME_COUPLED_STD_REL = 1e-3


@pytest.fixture(scope="module")
def rollback_vendor(fmus):
    raw = build_vendor(fmus["tmp"] / "vendor-rollback", ROLLBACK_SLAVE,
                       "ocl_vendor_rollback_pantograph")
    return rewrite(raw, fmus["tmp"] / "VendorRollback.fmu",
                   with_units(ROLLBACK_UNITS, ROLLBACK_BASE))


def test_vendor_fmu_with_rollback_and_unit_offsets_couples_implicitly(fmus, rollback_vendor):
    """The rollback vendor FMU (heights in mm above 5 m) runs by trial steps of the catenary's
    prediction (auto) and by the general implicit scheme (asked for): both solve the same coupled
    steps, so they agree; an uplift event reaches it through its mapped input."""
    tmp = fmus["tmp"]
    table = (f'fmu = "{rollback_vendor}"\n{map_toml(ROLLBACK_MAP)}\n'
             "parameters = { k_contact = 50.0 }\noffset_m = 0.0")
    path = scenario_file(tmp, "vendor-rollback", table)
    results = {}
    for algorithm in ("auto", "implicit"):
        out = tmp / f"out-rollback-{algorithm}"
        code, stdout, err = ocl("run", path, "--out", out, "--fmu-dir", fmus["dir"],
                                "--set", f"run.algorithm={algorithm}")
        assert code == 0, err
        record = json.loads((out / "run.json").read_text())
        results[algorithm] = (pd.read_parquet(out / "timeseries.parquet"), record)
    (auto, rec_auto), (implicit, rec_implicit) = results["auto"], results["implicit"]
    assert rec_auto["master"] == "predicted-implicit"
    assert "trial steps" in rec_auto["driver_info"]["master_reason"]
    assert rec_implicit["master"] == "implicit"
    assert rec_implicit["driver_info"]["implicit_evaluations_per_step"] > 1
    f_a, f_i = auto["contact_force_1_N"].to_numpy(), implicit["contact_force_1_N"].to_numpy()
    assert abs(f_a.mean() - STATIC_FORCE_N) < MEAN_FORCE_REL * STATIC_FORCE_N
    assert np.max(np.abs(f_a[:200] - f_i[:200])) < 1e-4  # Newton tolerances, no dropper change
    assert np.max(np.abs(f_a - f_i)) < SAME_COUPLED_STEP_N
    assert f_i.std() == pytest.approx(f_a.std(), rel=SAME_COUPLED_STD_REL)
    # the offset unit: heads near 5.3 m in metres, not 0.3 m or 300
    head = auto["head_height_1_m"].to_numpy()
    assert np.all(np.abs(head - 5.3) < 0.2)
    # an uplift event through the mapped input dF: the mean force rises by about the change
    text = path.read_text() + "\n[[event]]\ntime_s = 0.0\nuplift_change_N = 30.0\n"
    lifted = tmp / "vendor-rollback-lifted.toml"
    lifted.write_text(text)
    out = tmp / "out-rollback-lifted"
    code, stdout, err = ocl("run", lifted, "--out", out, "--fmu-dir", fmus["dir"])
    assert code == 0, err
    f_l = pd.read_parquet(out / "timeseries.parquet")["contact_force_1_N"].to_numpy()
    assert f_l.mean() - f_a.mean() == pytest.approx(30.0, rel=0.25)


def test_uplift_event_for_a_vendor_fmu_without_the_input_is_refused(fmus, tmp_path):
    path = scenario_file(tmp_path, "vendor-no-uplift",
                         f'fmu = "{fmus["Vendor"]}"\n{map_toml(VENDOR_MAP)}')
    path.write_text(path.read_text() + "\n[[event]]\ntime_s = 0.1\nuplift_change_N = 10.0\n")
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmus["dir"])
    assert code == 2 and "Traceback" not in err
    assert "pantograph_1 has no input uplift_change" in err

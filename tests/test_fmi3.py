"""A vendor pantograph FMU in FMI 3.0 (co-simulation), not built by us: `fmi3_pantograph.c` and
`fmi3_pantograph.xml` compiled with the system C compiler and zipped here. It is the two-mass
model of test_vendor.py's VENDOR_SLAVE (mm, mm/s, km/h, N), with canGetAndSetFMUState.

What is checked: fmpy validates it; `slaves.opening.open_slave` gives an `Fmu3Slave` with FmuSlave's
interface (types normalised to Real, units from the variable or its declared type, rollback,
errors with the FMU's log lines); `ocl-cosim inspect` lists it and the pantograph role passes
with the map; a short EN 50318 300 km/h scenario runs end to end through `ocl-cosim run` with the
general implicit scheme (rollback, no wire_height_rate); bad maps and a model-exchange-only FMI
3.0 FMU are refused before the run with every problem listed.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")  # our catenary FMU

from orchestrator.build import fmus as fmu_build  # noqa: E402
from orchestrator.slaves.fmi3 import Fmu3Slave  # noqa: E402
from orchestrator.slaves.base import SlaveError  # noqa: E402
from orchestrator.slaves.fmi2 import FmuSlave  # noqa: E402
from orchestrator.slaves.opening import open_slave  # noqa: E402
from orchestrator.slaves.interface import read_interface  # noqa: E402
from orchestrator.slaves.roles import check_role  # noqa: E402
from vendor_min_fmu import compiler, zip_fmu  # noqa: E402
from test_vendor import (MEAN_FORCE_REL, STATIC_FORCE_N, VENDOR_MAP, map_toml,  # noqa: E402
                         ocl, scenario_file)

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fmi3_pantograph.c"
DESCRIPTION = HERE / "fmi3_pantograph.xml"
MODEL_IDENTIFIER = "vendor3_pantograph"
C_CODE = Path(fmpy.__file__).parent / "c-code"  # fmi3Functions.h and friends
STEP_S = 1e-3


@pytest.fixture(scope="module")
def fmu3(tmp_path_factory):
    """{"Vendor3": the FMI 3.0 FMU, "MeOnly": its model-exchange-only twin, "dir": our FMUs,
    "Catenary": ours, "tmp": the folder}."""
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH: the FMI 3.0 test FMU is C source")
    tmp = tmp_path_factory.mktemp("fmi3")
    build = tmp / "build"
    binaries = build / "binaries" / fmpy.platform_tuple  # FMI 3.0: x86_64-linux, not linux64
    binaries.mkdir(parents=True)
    lib = binaries / f"{MODEL_IDENTIFIER}{fmpy.sharedLibraryExtension}"
    done = subprocess.run([cc, "-shared", "-fPIC", "-O2", f"-I{C_CODE}", str(SOURCE), "-o",
                           str(lib), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, f"{cc} could not compile {SOURCE.name}:\n{done.stderr}"
    shutil.copy(DESCRIPTION, build / "modelDescription.xml")
    vendor = zip_fmu(build, tmp / "Vendor3.fmu")
    text = DESCRIPTION.read_text(encoding="utf-8")
    start, end = text.index("<CoSimulation"), text.index("/>", text.index("<CoSimulation")) + 2
    (build / "modelDescription.xml").write_text(
        text[:start] + f'<ModelExchange modelIdentifier="{MODEL_IDENTIFIER}"/>' + text[end:],
        encoding="utf-8")
    me_only = zip_fmu(build, tmp / "MeOnly3.fmu")
    ours = fmu_build.build_fmus(tmp / "fmus")
    return {"Vendor3": vendor, "MeOnly": me_only, "Catenary": ours["Catenary"],
            "dir": tmp / "fmus", "tmp": tmp}


# -- the FMU and its slave ----------------------------------------------------------------------
def test_fmpy_validates_the_fmi3_fmu(fmu3):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu3["Vendor3"])) == []
    md = read_model_description(str(fmu3["Vendor3"]))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    assert {u.name for u in md.unitDefinitions} >= {"mm", "mm/s", "km/h", "N"}


def test_open_slave_gives_an_fmi3_slave_with_fmu_slave_interface(fmu3):
    public = {n for n in dir(FmuSlave) if not n.startswith("_")}
    assert public <= {n for n in dir(Fmu3Slave) if not n.startswith("_")}
    s = open_slave(fmu3["Vendor3"], "pantograph_1")
    try:
        assert isinstance(s, Fmu3Slave) and s.name == "pantograph_1" and s.can_get_set_state
        v = s.variables
        assert {v[n].type for n in v} == {"Real"}  # Float64 normalised
        assert (v["z_wire"].unit, v["z_head"].unit) == ("mm", "mm")  # from the declared type
        assert (v["v_wire"].unit, v["v_train"].unit, v["F_contact"].unit) == ("mm/s", "km/h",
                                                                              "N")
        assert (v["z_wire"].causality, v["F_contact"].causality) == ("input", "output")
        s.set_parameters({"k_contact": 50.0, "F_static": 120.0})
        s.enter_initialization(0.0)
        s.set_real(["z_wire", "v_wire", "v_train"], [5300.0, 0.0, 300.0])
        assert s.get_real(["F_contact", "z_head"]) == pytest.approx([120.0, 5302.4])
        s.exit_initialization()
        set_in, get_out = s.fast(["z_wire", "v_wire"])
        state = s.get_state()
        outs = []
        for run in range(2):  # a rollback repeats the steps exactly
            if run:
                s.set_state(state)
            for i in range(20):
                set_in([5300.0 + 0.1 * i, 100.0])
                s.raw_step(i * STEP_S, STEP_S)
            outs.append(get_out() + s.get_real(["F_contact", "z_head"]))
        s.free_state(state)
        assert outs[0] == outs[1] and outs[0][2] != pytest.approx(120.0, abs=1e-6)
        with pytest.raises(SlaveError) as info:
            s.do_step(20 * STEP_S, -STEP_S)
        assert "doStep at t = 0.020000 s failed" in str(info.value)
        assert any("communicationStepSize must be > 0" in line for line in info.value.log_lines)
        with pytest.raises(SlaveError, match="no variable named nope"):
            s.get_real(["nope"])
        s.reset()  # back to instantiated: initialise again
        s.initialize(0.0, {"z_wire": 5000.0})
        assert s.get_real(["z_head"]) == pytest.approx([5002.4])
    finally:
        s.terminate()


def test_a_parameter_the_fmu_refuses_is_a_slave_error_with_its_log(fmu3):
    s = open_slave(fmu3["Vendor3"], "pantograph_1")
    try:
        with pytest.raises(SlaveError) as info:
            s.set_parameters({"k_contact": -1.0})
        assert "setFloat64 of k_contact = -1.0 failed" in str(info.value)  # names what was set
        assert "k_contact must be > 0 N/mm, got -1" in str(info.value)
    finally:
        s.terminate()


# -- inspect ------------------------------------------------------------------------------------
def test_inspect_lists_the_fmi3_fmu_with_units_and_the_map_passes(fmu3):
    maps = [f"--map={k}={v}" for k, v in VENDOR_MAP.items()]
    code, out, err = ocl("inspect", fmu3["Vendor3"], "--role", "pantograph", *maps)
    assert code == 0, out + err
    assert "FMI 3.0" in out and "model identifiers: coSimulation vendor3_pantograph" in out
    assert "canGetAndSetFMUstate = true" in out
    for name, unit in (("z_wire", "mm"), ("v_wire", "mm/s"), ("v_train", "km/h"),
                       ("F_contact", "N"), ("z_head", "mm")):
        assert any(line.split()[:1] == [name] and unit in line.split() for line in
                   out.splitlines()), (name, unit, out)
    assert "role pantograph: OK" in out and "speed <- v_train   [km/h -> m/s: x 0.277778]" in out
    check = check_role(read_interface(fmu3["Vendor3"]), "pantograph", VENDOR_MAP)
    assert check.ok and check.mapping == VENDOR_MAP
    assert check.conversions["wire_height"] == pytest.approx((1e-3, 0.0))
    assert check.conversions["speed"] == pytest.approx((1 / 3.6, 0.0))
    assert check.conversions["contact_force"] == pytest.approx((1.0, 0.0))


def test_a_model_exchange_only_fmi3_fmu_is_refused(fmu3, tmp_path):
    check = check_role(read_interface(fmu3["MeOnly"]), "pantograph", VENDOR_MAP)
    assert check.problems == ["no co-simulation interface (model exchange only)"]
    path = scenario_file(fmu3["tmp"], "vendor3-me-only",
                         f'fmu = "MeOnly3.fmu"\n{map_toml(VENDOR_MAP)}')
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmu3["dir"])
    assert code == 2 and "Traceback" not in err
    assert "no co-simulation interface (model exchange only)" in err


# -- a run --------------------------------------------------------------------------------------
def test_fmi3_vendor_pantograph_runs_through_the_scenario_map(fmu3):
    tmp = fmu3["tmp"]
    path = scenario_file(tmp, "vendor3-300", f'fmu = "Vendor3.fmu"\n{map_toml(VENDOR_MAP)}\n'
                                             "parameters = { k_contact = 50.0 }\noffset_m = 0.0")
    out = tmp / "out-vendor3"
    code, stdout, err = ocl("run", path, "--out", out, "--fmu-dir", fmu3["dir"])
    assert code == 0, err
    # rollback on both sides, no wire_height_rate: no trial steps against the prediction, the
    # general implicit scheme (master/choice.py)
    assert "master implicit" in stdout
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "done" and record["master"] == "implicit"
    assert "every FMU can roll back" in record["driver_info"]["master_reason"]
    vendor = record["vendor_pantographs"]["1"]
    assert vendor["map"] == VENDOR_MAP
    assert vendor["sha256"] == hashlib.sha256(fmu3["Vendor3"].read_bytes()).hexdigest()
    frame = pd.read_parquet(out / "timeseries.parquet")
    force = frame["contact_force_1_N"].to_numpy()
    assert np.all(np.isfinite(force)) and len(force) == 793
    assert abs(force.mean() - STATIC_FORCE_N) < MEAN_FORCE_REL * STATIC_FORCE_N
    assert force.std() > 0.0
    head = frame["head_height_1_m"].to_numpy()
    assert np.all(np.abs(head - 5.3) < 0.2)  # mm converted to m


def test_every_problem_of_a_bad_map_is_listed_before_the_run(fmu3, tmp_path):
    bad = {**VENDOR_MAP, "wire_height": "z_nope", "wire_velocity": "F_contact"}
    path = scenario_file(fmu3["tmp"], "vendor3-bad", f'fmu = "Vendor3.fmu"\n{map_toml(bad)}')
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmu3["dir"])
    assert code == 2, err
    assert "Traceback" not in err
    assert "4 problems" in err  # F_contact: an output, in N, and contact_force's variable too
    assert "contact_force and wire_velocity are mapped to one variable, 'F_contact'" in err
    assert "wire_height (mapped to z_nope): the FMU has no variable named 'z_nope'" in err
    assert "wire_velocity (mapped to F_contact): causality output, expected input" in err
    assert "wire_velocity (mapped to F_contact): unit" in err and "cannot be converted" in err
    assert not (tmp_path / "out" / "run.json").exists()  # nothing ran


def test_an_fmu_error_at_start_is_reported_with_its_log_and_no_traceback(fmu3, tmp_path):
    path = scenario_file(fmu3["tmp"], "vendor3-negative",
                         f'fmu = "Vendor3.fmu"\n{map_toml(VENDOR_MAP)}\n'
                         "parameters = { k_contact = -1.0 }")
    code, _, err = ocl("run", path, "--out", tmp_path / "out", "--fmu-dir", fmu3["dir"])
    assert code == 2 and "Traceback" not in err
    assert "pantograph_1: setFloat64 of k_contact = -1.0 failed" in err
    assert "k_contact must be > 0 N/mm, got -1" in err  # the FMU's own log line


def test_the_in_process_driver_refuses_an_fmu_that_is_not_pythonfmu(fmu3, tmp_path):
    path = scenario_file(fmu3["tmp"], "vendor3-inprocess",
                         f'fmu = "Vendor3.fmu"\n{map_toml(VENDOR_MAP)}')
    code, _, err = ocl("run", path, "--driver", "in-process", "--out", tmp_path / "out",
                       "--fmu-dir", fmu3["dir"])
    assert code == 2 and "Traceback" not in err
    assert "not a pythonfmu FMU" in err and "use --driver fmu" in err

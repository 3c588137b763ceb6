"""The minimal vendor pantograph FMU (tests/vendor_min_pantograph.c, FMI 2.0 co-simulation, one
input z_wire [mm], no FMU state), on its own: it compiles and fmpy validates it, and
`fmpy.simulate_fmu` runs it alone against a constant wire: 0 N at t = 0 (nothing is computed in
initialisation mode), F_static + F_aero at the end of a 2 s run. Skipped without a C compiler.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from tolerances import (VENDOR_MIN_FIRST_SPAN_ABS_N, VENDOR_MIN_MEAN_ABS_N,
                        VENDOR_MIN_SEED_STEP_S, VENDOR_MIN_STATIC_ABS_N, VENDOR_MIN_STD_REL)

fmpy = pytest.importorskip("fmpy")

from vendor_min_fmu import NO_COMPILER, VARIABLES, build_min_vendor_fmu  # noqa: E402


@pytest.fixture(scope="module")
def vendor_min(tmp_path_factory):
    fmu = build_min_vendor_fmu(tmp_path_factory.mktemp("vendor_min"))
    if fmu is None:
        pytest.skip(NO_COMPILER)
    return fmu


def test_it_compiles_and_fmpy_validates_it(vendor_min):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(vendor_min)) == []
    md = read_model_description(str(vendor_min))
    cs = md.coSimulation
    assert md.fmiVersion == "2.0" and cs.modelIdentifier == "vendor_min_pantograph"
    assert not cs.canGetAndSetFMUstate and not cs.canSerializeFMUstate
    assert md.modelExchange is None
    found = {v.name: (v.causality, v.unit, v.valueReference) for v in md.modelVariables}
    assert found == VARIABLES
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["z_wire"]
    assert {u.name for u in md.unitDefinitions} == {u for _, u, _ in VARIABLES.values()}


@pytest.mark.parametrize("aero", [
    {},  # the EN 50318:2002 defaults: F_static 120 N, no aerodynamic force
    {"v_train": 300.0, "c_aero2": 0.00095, "c_aero1": 0.0017, "c_aero0": -0.2},  # DSA380's law
])
def test_alone_against_a_constant_wire_it_settles_to_static_plus_aero(vendor_min, aero):
    wire_mm = 5300.0  # z_working: the frame spring is unstrained in the static contact
    signal = np.array([(0.0, wire_mm), (2.0, wire_mm)],
                      dtype=[("time", np.float64), ("z_wire", np.float64)])
    result = fmpy.simulate_fmu(str(vendor_min), stop_time=2.0, output_interval=1e-3,
                               start_values=aero, input=signal,
                               output=["F_contact", "z_head"])
    v = aero.get("v_train", 0.0)
    expected = 120.0 + aero.get("c_aero2", 0.0) * v**2 + aero.get("c_aero1", 0.0) * v \
        + aero.get("c_aero0", 0.0)
    assert result["time"][0] == 0.0 and result["time"][-1] == pytest.approx(2.0)
    assert result["F_contact"][0] == 0.0  # reported during initialisation: nothing computed yet
    assert result["F_contact"][-1] == pytest.approx(expected, rel=1e-6)
    # the head stands above the wire by the contact's penetration F / k_contact (50 N/mm)
    assert result["z_head"][-1] == pytest.approx(wire_mm + expected / 50.0, rel=1e-9)


# -- against our catenary, through the scenario's map alone ---------------------------------------
EN50318_300 = Path(__file__).resolve().parents[1] / "scenarios" / "en50318-2002-300.toml"
VENDOR_TABLE = ('fmu = "VendorMinPantograph.fmu"\n'
                'map = { wire_height = "z_wire", contact_force = "F_contact", '
                'head_height = "z_head", speed = "v_train" }\n'
                'parameters = { F_static = 120.0 }\n')


def _scenario(folder: Path, name: str, pantograph: str, end_m: float) -> Path:
    text = EN50318_300.read_text(encoding="utf-8")
    text = text.replace('name = "en50318-2002-300"', f'name = "{name}"')
    text = text.replace("end_m = 570.0", f"end_m = {end_m}")
    text = text.replace('[[pantograph]]\npreset = "en50318-2002"\noffset_m = 0.0',
                        f"[[pantograph]]\n{pantograph}")
    text = text[:text.index("[sources]")]
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _run(path: Path, out: Path, fmu_dir: Path):
    import json

    import pandas as pd

    from orchestrator.cli import main

    code = main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmu_dir)])
    assert code == 0
    record = json.loads((out / "run.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())["pantographs"][0]
    return record, metrics, pd.read_csv(out / "timeseries.csv")


def test_the_wire_height_only_fmu_runs_the_en50318_case_through_map_alone(vendor_min, tmp_path):
    """Issue 11: an FMU with one input (the wire height, mm), the train speed as a parameter and
    0 N reported during initialisation runs the EN 50318 300 km/h case from the scenario's map
    alone; it starts in static equilibrium (settled before t = 0: no start-up transient) and its
    statistics are those of our pantograph with the same parameters."""
    from orchestrator.build.fmus import build_fmus

    fmus = tmp_path / "fmus"
    build_fmus(fmus)
    shutil.copy(vendor_min, tmp_path / "VendorMinPantograph.fmu")
    end = 400.0  # spans 5-6 (240-360 m) covered
    vendor = _run(_scenario(tmp_path, "vendor", VENDOR_TABLE, end), tmp_path / "v", fmus)
    ours = _run(_scenario(tmp_path, "ours", 'preset = "en50318-2002"', end), tmp_path / "o",
                fmus)
    (rv, mv, tv), (_, mo, to) = vendor, ours
    start = rv["driver_info"]["static_start"]
    assert start["settled"] and start["initial_force_N"] == [0.0]
    assert tv.contact_force_1_N[0] == pytest.approx(to.contact_force_1_N[0],
                                                    abs=VENDOR_MIN_STATIC_ABS_N)
    supports = rv["support_x_m"]
    first = [(t.x_1_m >= supports[0]) & (t.x_1_m < supports[1]) for t in (tv, to)]
    assert tv.contact_force_1_N[first[0]].mean() == pytest.approx(
        to.contact_force_1_N[first[1]].mean(), abs=VENDOR_MIN_FIRST_SPAN_ABS_N)
    assert mv["std"] == pytest.approx(mo["std"], rel=VENDOR_MIN_STD_REL)
    assert mv["mean"] == pytest.approx(mo["mean"], abs=VENDOR_MIN_MEAN_ABS_N)
    # no rollback, no wire rate: predicted-explicit, and the reason says what the FMU lacks
    assert rv["master"] == "predicted-explicit"
    assert "takes neither the catenary's prediction" in rv["driver_info"]["master_reason"]


SEED_330 = Path(__file__).resolve().parents[1] / "scenarios" / "seed-base-330.toml"


def _seed_scenario(folder: Path, name: str, pantograph: str) -> Path:
    """scenarios/seed-base-330.toml with another pantograph, at VENDOR_MIN_SEED_STEP_S, ending
    at 520 m (the evaluation section, spans 6-10, is x 250..500 m; what comes after it cannot
    change it)."""
    text = SEED_330.read_text(encoding="utf-8")
    text = text.replace('name = "seed-base-330"', f'name = "{name}"')
    text = text.replace('[[pantograph]]\npreset = "dsa380"\n', f"[[pantograph]]\n{pantograph}")
    text = text.replace("end_m = 725.0", "end_m = 520.0")
    text = text.replace("time_step_s = 1.0e-3", f"time_step_s = {VENDOR_MIN_SEED_STEP_S!r}")
    text = text[:text.index("[sources]")]
    assert text.count(name) == 1 and pantograph in text and "end_m = 520.0" in text
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_wire_height_only_fmu_runs_the_seed_line_at_330_through_map_alone(vendor_min,
                                                                              tmp_path):
    """Issue 11's second case: the same FMU on the seed line (base tension class, 0.5 per mille
    pre-sag) at 330 km/h through the scenario's map alone: std within 1 % of our pantograph
    with the same parameters (at 0.5 ms: VENDOR_MIN_SEED_STEP_S says why), the same mean, and no
    start-up transient."""
    from orchestrator.build.fmus import build_fmus

    fmus = tmp_path / "fmus"
    build_fmus(fmus)
    shutil.copy(vendor_min, tmp_path / "VendorMinPantograph.fmu")
    rv, mv, tv = _run(_seed_scenario(tmp_path, "vendor-seed", VENDOR_TABLE), tmp_path / "v",
                      fmus)
    _, mo, to = _run(_seed_scenario(tmp_path, "ours-seed", 'preset = "en50318-2002"\n'),
                     tmp_path / "o", fmus)
    assert rv["driver_info"]["static_start"]["settled"]
    assert tv.contact_force_1_N[0] == pytest.approx(to.contact_force_1_N[0],
                                                    abs=VENDOR_MIN_STATIC_ABS_N)
    assert mv["std"] == pytest.approx(mo["std"], rel=VENDOR_MIN_STD_REL)
    assert mv["mean"] == pytest.approx(mo["mean"], abs=VENDOR_MIN_MEAN_ABS_N)
    supports = rv["support_x_m"]
    first = [(t.x_1_m >= supports[0]) & (t.x_1_m < supports[1]) for t in (tv, to)]
    assert tv.contact_force_1_N[first[0]].mean() == pytest.approx(
        to.contact_force_1_N[first[1]].mean(), abs=VENDOR_MIN_FIRST_SPAN_ABS_N)


def test_speed_as_a_parameter_cannot_follow_speed_events(vendor_min, tmp_path, capsys):
    from orchestrator.cli import main

    shutil.copy(vendor_min, tmp_path / "VendorMinPantograph.fmu")
    path = _scenario(tmp_path, "vendor-ev", VENDOR_TABLE, 400.0)
    path.write_text(path.read_text() + "\n[[event]]\ntime_s = 0.2\nspeed_km_h = 250.0\n")
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "takes the train speed as a parameter" in err and "v_train" in err

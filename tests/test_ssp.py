"""Issue 14: Train.fmu and `ocl-cosim export SCENARIO.toml --ssp OUT.ssp`.

The exported archives run in libcosimpy (`CosimExecution.from_ssp_file`, libcosim's fixed-step
master with the step size the archive's OSP annotation gives) and are compared with our master on
the same scenario. The archive's default wiring (`--coupling held`, the plain interface) is
held over each step by libcosim exactly as by our jacobi algorithm: contact-force standard
deviation within SSP_JACOBI_STD_REL of `--set run.algorithm=jacobi`. Against `ocl-cosim run`
(predicted-implicit) the held inputs cost the Jacobi coupling's error, 2.5 % on EN 50318 at
300 km/h over span 2 (within SSP_RUN_STD_REL, the issue's 3 %) but 3 to 5 % in the shorter
windows of the other cases, where our own jacobi master is just as far off; there the archive
with `--coupling predicted` (our pantographs take the catenary's step prediction) is compared
with `ocl-cosim run` within SSP_RUN_STD_REL. Runs are shortened (0.3 to 0.84 s); libcosim's
force after its step k is our time series' row k + 1.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from tolerances import (SSP_JACOBI_STD_REL, SSP_REPEAT_ABS_N, SSP_RUN_STD_REL,
                        SSP_SAME_SCHEME_ABS_N)

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from orchestrator.build import fmus as fmu_build  # noqa: E402
from orchestrator.cli import main  # noqa: E402
from orchestrator.runs import ssp  # noqa: E402
from orchestrator.runs.drivers import run_scenario  # noqa: E402
from orchestrator.scenario import apply_overrides, parse_scenario, read_scenario_data  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
EN50318_300 = SCENARIOS / "en50318-2002-300.toml"
SHORT = ["run.start_m=55.0", "run.end_m=125.0", "evaluation.spans=[2, 2]"]  # span 2, 0.84 s


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return fmu_build.build_fmus(tmp_path_factory.mktemp("fmus"))


def libcosim_forces(archive: Path, pantographs: list[str], variable: str = "contact_force",
                    n_steps: int | None = None):
    """The archive in libcosim's fixed-step master to its stop time (or for n_steps): (steps, P)
    contact forces after each step (the force variable of each pantograph component)."""
    lc = pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy is not installed")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ssd = ET.fromstring(zipfile.ZipFile(archive).read("SystemStructure.ssd"))
    experiment = ssd.find("ssd:DefaultExperiment", ssp.NS)
    step = float(experiment.find(".//osp:FixedStepAlgorithm", ssp.NS).get("baseStepSize"))
    if n_steps is None:
        n_steps = int(round(float(experiment.get("stopTime")) / step))
    ex = lc.CosimExecution.from_ssp_file(str(archive))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    seen = CosimObserver.create_last_value()
    ex.add_observer(seen)
    refs = [{v.name.decode(): v.reference for v in ex.slave_variables(index[p])}[variable]
            for p in pantographs]
    forces = np.empty((n_steps, len(pantographs)))
    for k in range(n_steps):
        assert ex.step()
        forces[k] = [seen.last_real_values(index[p], [r])[0] for p, r in zip(pantographs, refs)]
    return forces


def scenario_of(path: Path, overrides=(), text: str | None = None, folder: Path | None = None):
    """A scenario as `ocl-cosim run` parses it (without the evaluation-section check, so that
    runs can be shorter than a span): from a file with --set overrides, or from text."""
    if text is not None:
        path = folder / "scenario.toml"
        path.write_text(text, encoding="utf-8")
    data = apply_overrides(read_scenario_data(path), list(overrides))
    return parse_scenario(data, origin=str(path), base_dir=path.resolve().parent)


def our_forces(scenario, fmus, algorithm: str) -> np.ndarray:
    import dataclasses

    outcome = run_scenario(dataclasses.replace(scenario, algorithm=algorithm), "fmu", fmus)
    assert outcome.status == "done", outcome.error
    return outcome.ts.contact_force_N[1:]  # after each step


def assert_std(theirs, ours, rel):
    """Each pantograph's contact-force standard deviation within rel."""
    assert theirs.shape == ours.shape
    for k in range(theirs.shape[1]):
        s_lc, s_ours = float(np.std(theirs[:, k])), float(np.std(ours[:, k]))
        assert s_lc == pytest.approx(s_ours, rel=rel), (k, s_lc, s_ours)


# -- Train.fmu ------------------------------------------------------------------------------------
def test_train_fmu_moves_the_pantographs_as_the_orchestrators_schedule(fmus):
    """One implementation of the kinematics: the FMU's positions and speeds equal the schedule's
    bit for bit, with a ramp and a step change, for a train of two pantographs."""
    import fmpy

    from orchestrator.master.schedule import build_schedule
    from orchestrator.scenario.events import SpeedEvent

    events = [SpeedEvent(0.3, 300 / 3.6, 0.4), SpeedEvent(0.9, 200 / 3.6, 0.0)]
    result = fmpy.simulate_fmu(
        str(fmus["Train"]), stop_time=1.2, step_size=1e-3, output_interval=1e-3,
        start_values={"start_x": 130.0, "start_speed": 250 / 3.6, "n_events": 2,
                      "event_1.time": 0.9, "event_1.speed": 200 / 3.6, "event_1.ramp": 0.0,
                      "event_2.time": 0.3, "event_2.speed": 300 / 3.6, "event_2.ramp": 0.4,
                      "pantograph_2.offset": 100.0},
        output=["pantograph_1.x", "pantograph_2.x", "speed"])
    schedule = build_schedule(130.0, None, 250 / 3.6, 1e-3, 2, events, end_time_s=1.2)
    x = schedule.positions([0.0, 100.0])
    assert len(result) == schedule.n_ticks
    np.testing.assert_array_equal(result["pantograph_1.x"], x[:, 0])
    np.testing.assert_array_equal(result["pantograph_2.x"], x[:, 1])
    np.testing.assert_array_equal(result["speed"][:-1], schedule.step_speed_m_s)
    record = fmu_build.read_build_record(fmus["Train"])
    assert "orchestrator/master/kinematics.py" in record["sources"]
    assert record["slots"] == 2 and record["events"] == fmu_build.DEFAULT_EVENTS


def test_a_changed_kinematics_makes_train_fmu_stale(fmus, tmp_path, monkeypatch):
    import dataclasses

    train = fmus["Train"]
    assert not fmu_build.fmu_is_stale(train, min_slots=2, min_events=4)
    assert fmu_build.fmu_is_stale(train, min_slots=3)
    assert fmu_build.fmu_is_stale(train, min_events=5)
    assert not fmu_build.fmu_is_stale(fmus["Catenary"], min_events=5)  # it has no such count
    copy = tmp_path / "kinematics.py"
    copy.write_bytes(fmu_build.KINEMATICS_SOURCE.read_bytes())
    spec = fmu_build.SPECS["Train"]
    (name, _, key), = spec.modules
    monkeypatch.setitem(fmu_build.SPECS, "Train",
                        dataclasses.replace(spec, modules=((name, copy, key),)))
    assert not fmu_build.fmu_is_stale(train)  # the same text
    copy.write_text(copy.read_text() + "\n# edited\n")
    assert fmu_build.fmu_is_stale(train)
    with zipfile.ZipFile(train) as zf:  # the FMU runs the orchestrator's file, verbatim
        assert zf.read("resources/ocl_train_kinematics.py") == \
            fmu_build.KINEMATICS_SOURCE.read_bytes()


# -- the archive --------------------------------------------------------------------------------
def test_en50318_300_archive_in_libcosim_matches_run_and_jacobi(fmus, tmp_path):
    """The Must-show case through the command line: `ocl-cosim export` and `ocl-cosim run` (auto
    and jacobi) of the EN 50318 300 km/h scenario shortened to span 2."""
    fmu_dir = Path(fmus["Catenary"]).parent
    sets = [a for s in SHORT for a in ("--set", s)]
    archive, predicted = tmp_path / "en50318.ssp", tmp_path / "en50318-predicted.ssp"
    for path, coupling in ((archive, "held"), (predicted, "predicted")):
        assert main(["export", str(EN50318_300), "--ssp", str(path), "--fmu-dir", str(fmu_dir),
                     "--coupling", coupling, *sets]) == 0
        assert ssp.check_archive(path) == []
    ours = {}
    for algorithm in ("auto", "jacobi"):
        out = tmp_path / algorithm
        assert main(["run", str(EN50318_300), "--out", str(out), "--fmu-dir", str(fmu_dir),
                     *sets, "--set", f'run.algorithm="{algorithm}"']) == 0
        import pandas as pd
        ours[algorithm] = pd.read_csv(out / "timeseries.csv")[["contact_force_1_N"]].to_numpy()[1:]
        assert json.loads((out / "run.json").read_text())["master"] == (
            "predicted-implicit" if algorithm == "auto" else "jacobi")
    theirs = libcosim_forces(archive, ["Pantograph_1"])
    assert theirs.shape == ours["auto"].shape == (840, 1)
    assert theirs[0, 0] == pytest.approx(ours["jacobi"][0, 0], abs=1e-6)  # the same static start
    assert_std(theirs, ours["jacobi"], SSP_JACOBI_STD_REL)
    n = 420  # the first half suffices for the prediction's wiring (0.26 % at either length)
    assert_std(libcosim_forces(predicted, ["Pantograph_1"], n_steps=n), ours["auto"][:n],
               SSP_RUN_STD_REL)


def test_two_pantograph_archive_in_libcosim_matches_run_and_jacobi(fmus, tmp_path):
    text = (SCENARIOS / "en50318-2002-two-pantographs.toml").read_text()
    scenario = scenario_of(None, text=text.replace("end_m = 570.0", "end_time_s = 0.3"),
                           folder=tmp_path)
    folder, names = Path(fmus["Catenary"]).parent, ["Pantograph_1", "Pantograph_2"]
    held, predicted = tmp_path / "two.ssp", tmp_path / "two-predicted.ssp"
    export = ssp.export_scenario(scenario, folder, held)
    assert export.components == ["Catenary", "Train", "Pantograph_1", "Pantograph_2"]
    assert ssp.export_scenario(scenario, folder, predicted, coupling="predicted").connections \
        == export.connections + 3 * 2
    theirs = libcosim_forces(held, names)
    assert theirs.shape == (300, 2)
    assert_std(theirs, our_forces(scenario, fmus, "jacobi"), SSP_JACOBI_STD_REL)
    assert_std(libcosim_forces(predicted, names), our_forces(scenario, fmus, "auto"),
               SSP_RUN_STD_REL)


def _without_end(text: str) -> str:
    return text.replace("end_m = 570.0\n", "")


def test_speed_event_archive_runs_the_same_and_a_copy_elsewhere_runs_the_same(fmus, tmp_path):
    """A speed ramp (250 -> 300 km/h) travels as Train.fmu's parameters; the archive copied into
    another folder, with the FMU folder it was made from gone, gives the same forces."""
    text = _without_end(EN50318_300.read_text()).replace(
        "speed_km_h = 300.0", "speed_km_h = 250.0\nend_time_s = 0.3")
    text = text[:text.index("[sources]")] + (
        "[[event]]\ntime_s = 0.05\nspeed_km_h = 300.0\nramp_s = 0.2\n")
    scenario = scenario_of(None, text=text, folder=tmp_path)
    fmu_dir = tmp_path / "fmus"
    shutil.copytree(Path(fmus["Catenary"]).parent, fmu_dir)
    archive = tmp_path / "made" / "events.ssp"
    ssp.export_scenario(scenario, fmu_dir, archive)
    train = zipfile.ZipFile(archive).read("resources/Train.ssv").decode()
    assert 'name="n_events"' in train and 'value="83.33333333333333"' in train
    theirs = libcosim_forces(archive, ["Pantograph_1"])
    jacobi = our_forces(scenario, fmus, "jacobi")
    assert_std(theirs, jacobi, SSP_JACOBI_STD_REL)
    # the same kinematics: libcosim's forces follow our jacobi master's step for step
    print(f"\nlargest step difference libcosim - jacobi: {np.max(np.abs(theirs - jacobi)):.2e} N")
    np.testing.assert_allclose(theirs, jacobi, rtol=0, atol=SSP_SAME_SCHEME_ABS_N)
    elsewhere = tmp_path / "elsewhere" / "deeper"
    elsewhere.mkdir(parents=True)
    moved = Path(shutil.copy(archive, elsewhere / "copy.ssp"))
    shutil.rmtree(fmu_dir)
    shutil.rmtree(archive.parent)
    again = libcosim_forces(moved, ["Pantograph_1"])
    np.testing.assert_allclose(again, theirs, rtol=0, atol=SSP_REPEAT_ABS_N)


def test_vendor_pantograph_in_millimetres_through_linear_transformations(fmus, tmp_path):
    """The minimal vendor FMU (z_wire and z_head in mm, v_train in km/h as a parameter): the
    archive converts with ssc:LinearTransformation and a parameter value in km/h; libcosim's run
    matches our jacobi master on the same scenario, from the same settled start (the vendor
    takes no prediction, so held inputs are all an archive can give it; against `ocl-cosim run`
    docs/fmus.md gives the measured cost)."""
    from vendor_min_fmu import NO_COMPILER, build_min_vendor_fmu

    if build_min_vendor_fmu(tmp_path) is None:
        pytest.skip(NO_COMPILER)
    text = EN50318_300.read_text()
    text = text[:text.index("[sources]")].replace(
        'end_m = 570.0', 'end_time_s = 0.5').replace("start_m = 30.0", "start_m = 55.0").replace(
        '[[pantograph]]\npreset = "en50318-2002"\n',
        '[[pantograph]]\nfmu = "VendorMinPantograph.fmu"\n'
        'map = { wire_height = "z_wire", contact_force = "F_contact", head_height = "z_head", '
        'speed = "v_train" }\nparameters = { F_static = 120.0 }\n')
    scenario = scenario_of(None, text=text, folder=tmp_path)
    archive = tmp_path / "vendor.ssp"
    export = ssp.export_scenario(scenario, Path(fmus["Catenary"]).parent, archive)
    assert any("vendor FMU" in n for n in export.notes)
    ssd = ET.fromstring(zipfile.ZipFile(archive).read("SystemStructure.ssd"))
    by_end = {c.get("endConnector"): c for c in ssd.iter(f"{{{ssp.NS['ssd']}}}Connection")}
    lt = by_end["z_wire"].find("ssc:LinearTransformation", ssp.NS)
    assert float(lt.get("factor")) == 1000.0 and float(lt.get("offset")) == 0.0  # m -> mm
    assert by_end["pantograph_1.force"].find("ssc:LinearTransformation", ssp.NS) is None  # N
    values = zipfile.ZipFile(archive).read("resources/Pantograph_1.ssv").decode()
    assert '<ssv:Parameter name="v_train">\n      <ssv:Real value="300.0" unit="km/h"' in values
    theirs = libcosim_forces(archive, ["Pantograph_1"], "F_contact")
    jacobi = our_forces(scenario, fmus, "jacobi")
    assert theirs[0, 0] == pytest.approx(jacobi[0, 0], abs=1e-6)  # settled start, as ours
    assert np.mean(theirs) == pytest.approx(np.mean(jacobi), abs=1.0)
    assert_std(theirs, jacobi, SSP_JACOBI_STD_REL)


def test_a_line_definition_file_travels_inside_the_archive(fmus, tmp_path, monkeypatch):
    """The line file (and the file it extends) go into the archive's Catenary.fmu; the `line`
    parameter names it relative to the FMU's resources, and the FMU taken out of the archive
    finds it from any working directory."""
    from orchestrator.slaves.opening import open_slave

    lines = tmp_path / "lines"
    lines.mkdir()
    (lines / "base.toml").write_text('[line]\nextends = "en50318-2002"\n'
                                     '[contact_wire]\ntension_N = 21000.0\n')
    (lines / "mine.toml").write_text('[line]\nextends = "base.toml"\n[presag]\nper_mille = 0.5\n')
    text = EN50318_300.read_text().replace('preset = "en50318-2002"\n\n[[pantograph]]',
                                           'file = "lines/mine.toml"\n\n[[pantograph]]', 1)
    text = text[:text.index("[sources]")].replace("end_m = 570.0", "end_time_s = 0.01")
    scenario = scenario_of(None, text=text, folder=tmp_path)
    assert Path(scenario.catenary["line"]).is_absolute()
    archive = tmp_path / "line.ssp"
    ssp.export_scenario(scenario, Path(fmus["Catenary"]).parent, archive)
    assert ssp.check_archive(archive) == []
    with zipfile.ZipFile(archive) as zf:
        assert b'<ssv:String value="lines/mine.toml"' in zf.read("resources/Catenary.ssv")
        inner = tmp_path / "inner" / "Catenary.fmu"
        inner.parent.mkdir()
        inner.write_bytes(zf.read("resources/Catenary.fmu"))
    assert {"resources/lines/mine.toml", "resources/lines/base.toml"} <= set(
        zipfile.ZipFile(inner).namelist())
    shutil.rmtree(lines)
    monkeypatch.chdir(tmp_path / "inner")
    slave = open_slave(inner, "catenary")
    try:
        slave.set_parameters({"line": "lines/mine.toml"})
        slave.enter_initialization(0.0)
        assert slave.get_real(["contact_wire_wave_speed"])[0] == pytest.approx(
            (21000.0 / 1.35) ** 0.5, rel=1e-3)
    finally:
        slave.terminate()


def test_what_ssp_cannot_carry_is_refused_with_a_message(fmus, tmp_path, capsys):
    """Uplift events: exit 2, the reason named, no archive, no traceback."""
    out = tmp_path / "events.ssp"
    code = main(["export", str(SCENARIOS / "en50318-2002-events.toml"), "--ssp", str(out),
                 "--fmu-dir", str(Path(fmus["Catenary"]).parent)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists() and "Traceback" not in err
    assert "uplift events (at 4 s)" in err and "uplift_change" in err
    code = main(["export", str(EN50318_300), "--ssp", str(tmp_path / "x.zip")])
    assert code == 2 and "expected a file name ending in .ssp" in capsys.readouterr().err


def test_check_archive_finds_absolute_paths_and_schema_errors(fmus, tmp_path):
    scenario = scenario_of(None, text=EN50318_300.read_text().replace(
        "end_m = 570.0", "end_time_s = 0.01"), folder=tmp_path)
    archive = tmp_path / "a.ssp"
    ssp.export_scenario(scenario, Path(fmus["Catenary"]).parent, archive)
    with zipfile.ZipFile(archive) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    assert not any(str(tmp_path).encode() in data for data in files.values()
                   if not data.startswith(b"PK"))
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        for name, data in files.items():
            if name == "SystemStructure.ssd":
                data = data.replace(b'source="resources/Train.fmu"',
                                    b'source="/abs/Train.fmu"').replace(
                    b'kind="output"', b'kind="sideways"', 1)
            zf.writestr(name, data)
    problems = ssp.check_archive(bad)
    assert any("an absolute path" in p and "/abs/Train.fmu" in p for p in problems)
    assert any("sideways" in p for p in problems)  # the schema's enumeration of kinds
    assert any("is not in the archive" in p for p in problems)

"""`ocl-cosim run`: a short EN 50318 300 km/h scenario through both drivers, the result files, the
run record, --set, and bad input that ends with a message and exit code 2 (no traceback).

The short scenario runs the leading pantograph from x = 55 m to 121 m (0.79 s), so that the
evaluation span 2 (60-120 m) is covered. The FMUs are built once into a temporary folder.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis.quantities import QUANTITIES
from orchestrator.build import fmus as fmu_build
from orchestrator.cli import run as cli_run
from orchestrator.master.monolithic import Monolithic
from orchestrator.runs import fmus as fmu_folder
from orchestrator.runs.parameters import fmu_pantograph_parameters
from orchestrator.scenario import apply_overrides
from orchestrator.scenario.pantographs import pantograph_problems

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "en50318-2002-300.toml"
DT = 1e-3  # s, the scenario's time step

# The fmu and direct drivers carry out the same monolithic coupling per step (docs/fmus.md):
# from the same static start they agree to ~1e-10 N; 1e-3 N leaves room for round-off only.
DRIVER_FORCE_ABS_N = 1e-3
# What tests/test_fmus.py accepts for the statistics of the two drivers (issue 4).
DRIVER_STATISTICS_REL = 5e-3
# x = start + v * i * dt from the integer step count: exact to round-off.
POSITION_ABS_M = 1e-9


def short_scenario(folder: Path) -> Path:
    text = SCENARIO.read_text(encoding="utf-8")
    for old, new in (('name = "en50318-2002-300"', 'name = "short-300"'),
                     ("start_m = 30.0", "start_m = 55.0"), ("end_m = 570.0", "end_m = 121.0"),
                     ("spans = [5, 6]", "spans = [2, 2]")):
        assert old in text, old
        text = text.replace(old, new)
    path = folder / "short-300.toml"
    path.write_text(text, encoding="utf-8")
    return path


def ocl_run(*argv) -> tuple[int, str, str]:
    """`ocl-cosim run ARGV...` through cli_run.register's parser: (exit code, stdout, stderr)."""
    parser = argparse.ArgumentParser(prog="ocl-cosim")
    cli_run.register(parser.add_subparsers())
    args = parser.parse_args(["run", *map(str, argv)])
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = args.handler(args)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The short scenario through both drivers (FMUs built on the way): {driver: (dir, result)}."""
    tmp = tmp_path_factory.mktemp("run")
    scenario = short_scenario(tmp)
    fmu_dir = tmp / "fmus"
    done = {"scenario": scenario, "fmu_dir": fmu_dir}
    for driver in ("fmu", "direct", "in-process"):
        out = tmp / driver
        done[driver] = (out, ocl_run(scenario, "--driver", driver, "--out", out,
                                     "--fmu-dir", fmu_dir))
    return done


def frame(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "timeseries.parquet")


@pytest.mark.parametrize("driver", ["fmu", "direct"])
def test_a_run_writes_every_result_and_prints_the_table(runs, driver):
    out, (code, stdout, stderr) = runs[driver]
    assert code == 0, stderr
    for name in ("timeseries.csv", "timeseries.parquet", "metrics.json", "run.json",
                 "contact_force.png", "heights.png"):
        assert (out / name).stat().st_size > 0, name
    for q in QUANTITIES:
        assert q in stdout
    assert f"results in {out}" in stdout
    assert "100 %" in stderr  # progress
    df = frame(out)
    assert list(df.columns[:5]) == ["time_s", "x_1_m", "contact_force_1_N", "head_height_1_m",
                                    "wire_height_1_m"]
    assert "support_1_uplift_m" in df.columns
    csv = pd.read_csv(out / "timeseries.csv")
    np.testing.assert_allclose(csv.to_numpy(), df.to_numpy(), rtol=1e-9, atol=1e-12)
    metrics = json.loads((out / "metrics.json").read_text())
    (m,) = metrics["pantographs"]
    for q in QUANTITIES:
        assert np.isfinite(m[q]), q
    assert m["section_m"] == [60.0, 120.0] and 80.0 < m["mean"] < 160.0


def test_the_fmus_were_built_once_with_the_reason_and_are_current(runs):
    fmu_stderr, direct_stderr = runs["fmu"][1][2], runs["direct"][1][2]
    assert "building FMUs into" in fmu_stderr and "Catenary.fmu is missing" in fmu_stderr
    assert "building" not in direct_stderr
    assert fmu_folder.stale_reasons(runs["fmu_dir"], 1) == []


def test_the_catenary_fmu_has_one_load_slot_per_pantograph(tmp_path):
    """An unused slot is stepped as a load position of its own (it costs 5-12 % per step), so
    a run's Catenary.fmu has exactly its pantographs' slots: rebuilt when it has more or
    fewer, both ways (FMUs built elsewhere with more slots still run: test_fmus)."""
    said = []
    one = fmu_folder.prepare_fmus(tmp_path, 1, say=said.append)
    assert fmu_build.read_build_record(one["Catenary"])["slots"] == 1
    assert fmu_folder.prepare_fmus(tmp_path, 1, say=said.append) and len(said) == 1  # current
    fmu_folder.prepare_fmus(tmp_path, 2, say=said.append)
    assert "Catenary.fmu is stale" in said[-1] or "too few slots" in said[-1]
    assert fmu_build.read_build_record(tmp_path / "Catenary.fmu")["slots"] == 2
    assert fmu_folder.stale_reasons(tmp_path, 1) == [
        "Catenary.fmu has 2 pantograph slots, the run 1 pantograph(s)"]
    fmu_folder.prepare_fmus(tmp_path, 1, say=said.append)
    assert fmu_build.read_build_record(tmp_path / "Catenary.fmu")["slots"] == 1
    assert fmu_folder.stale_reasons(tmp_path, 1) == []


def test_run_json_records_the_scenario_versions_and_fmu_checksums(runs):
    record = json.loads((runs["fmu"][0] / "run.json").read_text())
    assert record["status"] == "done" and record["driver"] == "fmu"
    assert record["master"] == "predicted-implicit"
    assert record["scenario_file"] == str(runs["scenario"].resolve())
    assert record["scenario"]["run"]["end_m"] == 121.0
    for name in ("ocl_cosim", "python", "numpy", "scipy", "fmpy"):
        assert record["versions"][name], name
    for model in ("Catenary", "Pantograph"):
        fmu = record["fmus"][model]
        assert fmu["sha256"] == hashlib.sha256(Path(fmu["path"]).read_bytes()).hexdigest()
        assert fmu["build_record"]["model"] == model
    assert record["fmu_parameters"]["catenary"] == {"line": "en50318-2002", "time_step": DT,
                                                    "element_length": 1.0}
    assert record["simulated_time_s"] == pytest.approx(0.792)
    assert record["wall_time_s"] > 0
    # the whole command's time and what it went to (called in-process: from the command's call)
    times = record["times_s"]
    assert set(times) == {"start", "fmus", "set_up", "stepping", "outputs"}
    assert min(times.values()) >= 0 and times["stepping"] == record["stepping_wall_time_s"]
    assert times["set_up"] + times["stepping"] == pytest.approx(record["wall_time_s"])
    assert sum(times.values()) == pytest.approx(record["command_wall_time_s"], abs=1e-9)
    direct = json.loads((runs["direct"][0] / "run.json").read_text())
    assert direct["fmus"] == {} and direct["master"] == "monolithic, in-process"


def test_the_executable_counts_the_command_from_its_process_start(runs, tmp_path):
    """`ocl-cosim` (python -m orchestrator.cli) reports the whole command: from the process's
    start (interpreter and imports included) to run.json, never more than the process took."""
    import subprocess
    import sys
    import time

    out = tmp_path / "direct"
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run",
                           str(runs["scenario"]), "--driver", "direct", "--out", str(out)],
                          capture_output=True, text=True, timeout=600,
                          cwd=Path(__file__).resolve().parents[1])
    waited = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "run.json").read_text())
    assert 0 < record["command_wall_time_s"] <= waited
    assert record["times_s"]["start"] > 0  # the interpreter's start and the imports
    assert "whole command" in done.stdout and "start-up" in done.stdout
    probe = ("import time; time.sleep(0.3)\nfrom orchestrator.runs.clock import process_age_s"
             "\nprint(process_age_s())")
    age = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=60).stdout.strip()
    if age != "None":  # /proc is there (Linux)
        assert float(age) >= 0.3 - 0.011  # /proc's start time has 10 ms ticks


def test_the_command_clock_falls_back_to_its_import_without_a_plausible_process_start(
        monkeypatch):
    """Where /proc cannot say when the process started (not Linux), or says something
    implausible (another time namespace's clock), the command counts from the clock module's
    import, which the executable does first; a command called from Python counts from its
    call."""
    import time

    from orchestrator.runs import clock

    for age in (None, 1e7):
        monkeypatch.setattr(clock, "process_age_s", lambda age=age: age)
        assert clock.process_started() == clock._IMPORTED
    monkeypatch.setattr(clock, "process_age_s", lambda: 0.25)
    assert clock.process_started() == pytest.approx(time.perf_counter() - 0.25, abs=0.05)
    monkeypatch.setattr(clock, "_COMMAND", {})
    before = time.perf_counter()
    assert before <= clock.command_started() <= time.perf_counter()
    clock.mark_command_start(123.0)
    assert clock.command_started() == 123.0


def test_the_drivers_agree_on_the_statistics(runs):
    a, b = (json.loads((runs[d][0] / "metrics.json").read_text())["pantographs"][0]
            for d in ("fmu", "direct"))
    for q in ("mean", "std", "statistical_max", "actual_max", "max_uplift_at_support_mm"):
        assert a[q] == pytest.approx(b[q], rel=DRIVER_STATISTICS_REL), q


def test_the_drivers_agree_on_the_contact_force_series(runs):
    """Both drivers start from the converged static fixed point and couple without splitting
    error, so their force series are the same to round-off."""
    a, b = (frame(runs[d][0])["contact_force_1_N"].to_numpy() for d in ("fmu", "direct"))
    np.testing.assert_allclose(a, b, rtol=0, atol=DRIVER_FORCE_ABS_N)


def test_in_process_slaves_give_what_the_fmus_give(runs):
    """--driver in-process runs the FMUs' own Python slaves without the FMI layer: the same
    arithmetic, so the same numbers."""
    code, stdout, err = runs["in-process"][1]
    assert code == 0, err
    assert "driver in-process (master predicted-implicit)" in stdout
    ours, fmu = frame(runs["in-process"][0]), frame(runs["fmu"][0])
    np.testing.assert_allclose(ours["contact_force_1_N"], fmu["contact_force_1_N"], rtol=0,
                               atol=1e-9)
    record = json.loads((runs["in-process"][0] / "run.json").read_text())
    assert record["driver"] == "in-process" and record["fmus"]["Catenary"]["sha256"]


def test_set_changes_the_speed(runs, tmp_path):
    code, _, stderr = ocl_run(runs["scenario"], "--driver", "direct", "--out", tmp_path,
                              "--set", "run.speed_km_h=250")
    assert code == 0, stderr
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["scenario"]["run"]["speed_km_h"] == 250
    assert record["overrides"] == ["run.speed_km_h=250"]
    x = frame(tmp_path)["x_1_m"].to_numpy()
    np.testing.assert_allclose(np.diff(x), 250 / 3.6 * DT, atol=POSITION_ABS_M)


def test_overrides_edit_nested_keys_arrays_and_fall_back_to_strings():
    data = {"line": {"preset": "en50318-2002"}, "pantograph": [{"preset": "a"}, {"preset": "b"}],
            "evaluation": {"spans": [5, 6]}}
    new = apply_overrides(data, ["line.presag_per_mille=0.2", "line.preset=seed-base",
                                     "pantograph.2.static_force_N=110",
                                     "evaluation.spans.2=7", "run.speed_km_h = 250.5"])
    assert new["line"] == {"preset": "seed-base", "presag_per_mille": 0.2}
    assert new["pantograph"][1] == {"preset": "b", "static_force_N": 110}
    assert new["evaluation"]["spans"] == [5, 7] and new["run"]["speed_km_h"] == 250.5
    assert data["line"] == {"preset": "en50318-2002"}  # the input is left alone


def test_scenario_pantographs_map_to_fmu_parameters():
    table = {"preset": "dsa380", "offset_m": 0.0, "masses_kg": [7.0, 15.0],
             "stiffness_N_per_m": [9000.0, 80.0], "damping_Ns_per_m": [0.0, 70.0],
             "static_force_N": 110, "aero_coefficients": [0.001, 0.0, 5.0],
             "aero_mass_index": 0, "contact_stiffness_N_per_m": 5e4}
    assert pantograph_problems(table, "pantograph[1]") == []
    assert fmu_pantograph_parameters(table) == {
        "preset": "dsa380", "n_masses": 2, "mass_1": 7.0, "mass_2": 15.0, "stiffness_1": 9000.0,
        "stiffness_2": 80.0, "damping_1": 0.0, "damping_2": 70.0, "static_force": 110.0,
        "aero_c2": 0.001, "aero_c1": 0.0, "aero_c0": 5.0, "aero_mass": 1,
        "contact_stiffness": 5e4}


def test_the_fmu_folder_comes_from_the_option_the_environment_or_the_repository(monkeypatch,
                                                                                tmp_path):
    monkeypatch.delenv(fmu_folder.FMU_DIR_ENV, raising=False)
    assert fmu_folder.fmu_dir() == fmu_folder.REPO_FMU_DIR
    monkeypatch.setenv(fmu_folder.FMU_DIR_ENV, str(tmp_path))
    assert fmu_folder.fmu_dir() == tmp_path
    assert fmu_folder.fmu_dir(tmp_path / "x") == tmp_path / "x"


@pytest.mark.parametrize("case, argv, expected", [
    ("unknown key via --set", ["--set", "run.sped_km_h=250"], "run.sped_km_h: unknown key"),
    ("--set without =", ["--set", "run.speed_km_h"], "expected KEY=VALUE"),
    ("no such pantograph", ["--set", "pantograph.3.static_force_N=1"], "pantograph.3"),
    ("unknown pantograph key", ["--set", "pantograph.1.mass=3"], "pantograph[1].mass"),
    ("bad value", ["--set", "run.speed_km_h=fast"], "run.speed_km_h: expected a finite number"),
    ("into a value", ["--set", "run.speed_km_h.x=1"], "run.speed_km_h is a value"),
])
def test_bad_overrides_give_a_message_and_exit_code_2(runs, tmp_path, case, argv, expected):
    code, _, stderr = ocl_run(runs["scenario"], "--driver", "direct", "--out", tmp_path, *argv)
    assert code == 2, case
    assert expected in stderr and "Traceback" not in stderr, stderr
    assert not (tmp_path / "run.json").exists()


def test_bad_toml_and_a_missing_file_give_a_message_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nspeed_km_h = 300\n")
    code, _, stderr = ocl_run(bad, "--out", tmp_path / "out")
    assert code == 2 and f"{bad}" in stderr and "not valid TOML" in stderr
    code, _, stderr = ocl_run(tmp_path / "nothing.toml", "--out", tmp_path / "out")
    assert code == 2 and "nothing.toml" in stderr and "no such file" in stderr
    assert "Traceback" not in stderr


def test_a_coupling_error_keeps_what_was_recorded(runs, tmp_path, monkeypatch):
    step = Monolithic.do_step

    def failing(self, t, dt, x0, x1, speed):  # the 5th step fails: 5 ticks are recorded
        if t >= 4 * dt - 1e-12:
            raise RuntimeError("dropper states did not settle")
        return step(self, t, dt, x0, x1, speed)

    monkeypatch.setattr(Monolithic, "do_step", failing)
    code, _, stderr = ocl_run(runs["scenario"], "--driver", "direct", "--out", tmp_path)
    assert code == 1 and "dropper states did not settle" in stderr
    assert "Traceback" not in stderr
    record = json.loads((tmp_path / "run.json").read_text())
    assert record["status"] == "failed" and "dropper states" in record["error"]
    assert len(pd.read_csv(tmp_path / "timeseries.csv")) == 5
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "scenarios")
                                        .glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_and_cites_a_source_for_every_value(path):
    """Every physical or run parameter a shipped scenario sets says where its value came from."""
    from orchestrator.scenario import STATUSES, load_scenario, read_scenario_data
    load_scenario(path)
    data = read_scenario_data(path)
    sources = data.get("sources", {})
    keys = [f"{section}.{key}" for section in ("line", "run", "evaluation")
            for key in data.get(section, {})]
    keys += [f"pantograph.{key}" for pan in data.get("pantograph", []) for key in pan]
    keys += [f"event.{key}" for event in data.get("event", []) for key in event]
    for key in keys:
        assert key in sources, f"{path.name}: {key} has no source"
        assert sources[key].split(":")[0] in STATUSES


# Two pantographs through our FMUs: the general implicit scheme (rollback, finite-difference
# interface Jacobian) and predicted-implicit solve the same coupled steps (seen: 2e-5 N apart).
IMPLICIT_SCHEMES_AGREE_N = 1e-3


def test_the_implicit_scheme_matches_predicted_implicit_with_two_pantographs(runs, tmp_path):
    text = SCENARIO.read_text(encoding="utf-8")
    for old, new in (("start_m = 30.0", "start_m = 55.0"), ("end_m = 570.0", "end_m = 145.0"),
                     ("spans = [5, 6]", "spans = [2, 2]"),
                     ('offset_m = 0.0', 'offset_m = 0.0\n\n[[pantograph]]\npreset = '
                                        '"en50318-2002"\noffset_m = 20.0')):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "two.toml"
    path.write_text(text[:text.index("[sources]")], encoding="utf-8")
    series = {}
    for algorithm in ("predicted-implicit", "implicit"):
        out = tmp_path / algorithm
        code, stdout, err = ocl_run(path, "--driver", "in-process", "--out", out, "--fmu-dir",
                                    runs["fmu_dir"], "--set", f"run.algorithm={algorithm}")
        assert code == 0, err
        assert f"master {algorithm}" in stdout
        series[algorithm] = frame(out)
    for k in (1, 2):
        column = f"contact_force_{k}_N"
        assert np.max(np.abs(series["implicit"][column] - series["predicted-implicit"][column])
                      ) < IMPLICIT_SCHEMES_AGREE_N


def test_the_catenary_fmu_follows_a_line_with_more_supports_than_its_default(tmp_path):
    """A 40-span line (41 supports) through the FMUs: Catenary.fmu is built with a channel for
    every support (the default build has 32), so the uplift at supports 33-41 is reported; the
    window catenary through fmpy on the way."""
    line = tmp_path / "long.toml"
    line.write_text('[line]\nextends = "en50318-2002"\nname = "long-40"\n[spans]\ncount = 40\n'
                    '[sources]\n"spans.count" = "chosen: a line longer than 32 supports"\n',
                    encoding="utf-8")
    text = short_scenario(tmp_path).read_text(encoding="utf-8")
    for old, new in (('preset = "en50318-2002"\n', f'file = "{line.as_posix()}"\n', ),
                     ("start_m = 55.0", "start_m = 2215.0"), ("end_m = 121.0", "end_m = 2281.0"),
                     ("spans = [2, 2]", "spans = [38, 38]")):
        assert old in text, old
        text = text.replace(old, new, 1)
    scenario = tmp_path / "long-40.toml"
    scenario.write_text(text, encoding="utf-8")
    out, fmus = tmp_path / "out", tmp_path / "fmus"
    code, _, stderr = ocl_run(scenario, "--driver", "fmu", "--out", out, "--fmu-dir", fmus,
                              "--set", 'run.catenary_model="window"')
    assert code == 0, stderr
    record = json.loads((out / "run.json").read_text())
    assert record["fmus"]["Catenary"]["build_record"]["supports"] >= 41
    df = frame(out)
    assert "support_41_uplift_m" in df.columns
    assert df["support_38_uplift_m"].abs().max() > 1e-3  # the pantograph passed it
    m = json.loads((out / "metrics.json").read_text())["pantographs"][0]
    assert m["max_uplift_at_support_mm"] > 1.0

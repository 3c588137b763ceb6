"""Scenario events (the masters' manipulators): train kinematics with speed changes, uplift
changes, their validation, and their physical effect in both drivers."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.master.schedule import ScheduleError, SpeedEvent, UpliftEvent, build_schedule
from orchestrator.scenario import ScenarioError, parse_scenario
from short_case import SHORT_BASE

pytest.importorskip("fmpy")

H = 1e-3
# An uplift change of +30 N from t = 0 is a pantograph with F0 + 30 N that starts from the
# static state of F0: the two differ by the start transient only (seen: means 143.9 / 144.3 N).
SAME_PANTOGRAPH_MEAN_REL = 0.01
# The mean contact force over a short section is the mean uplift less the frame's damper and
# inertia while the pantograph lifts the wire (seen: +28.3 N for +30 N over span 2).
MEAN_SHIFT_REL = 0.10
# With a speed ramp the catenary's step prediction assumes the speed of the step just taken, so
# the FMU master's step is re-predicted inside the catenary while the ramp lasts (direct: exact
# positions); seen 0.005 N at most.
RAMP_DRIVER_FORCE_ABS_N = 0.05


# -- kinematics ---------------------------------------------------------------------------------
def test_constant_speed_positions_are_the_integer_clock_formula():
    s = build_schedule(55.0, 125.0, 300 / 3.6, H, 2)
    n = int(round(70.0 / (300 / 3.6 * H)))
    assert s.n_ticks == n + 1
    np.testing.assert_array_equal(s.lead_x_m, 55.0 + 300 / 3.6 * (np.arange(n + 1) * H))
    assert np.all(s.step_speed_m_s == 300 / 3.6) and not np.any(s.uplift_change_N)


def test_a_speed_ramp_integrates_exactly_and_the_run_ends_at_end_m():
    v0, v1, t0, ramp = 20.0, 30.0, 0.1, 0.2
    s = build_schedule(0.0, 10.0, v0, H, 1, [SpeedEvent(t0, v1, ramp)])
    t = np.arange(s.n_ticks) * H
    # x(t) of a speed constant, then linear, then constant
    x = np.where(t <= t0, v0 * t,
                 np.where(t <= t0 + ramp, v0 * t + 0.5 * (v1 - v0) / ramp * (t - t0) ** 2,
                          v0 * t0 + 0.5 * (v0 + v1) * ramp + v1 * (t - t0 - ramp)))
    np.testing.assert_allclose(s.lead_x_m, x, atol=1e-9)
    assert s.lead_x_m[-1] >= 10.0 - 1e-9 > s.lead_x_m[-2]  # round-off of the sum allowed
    assert s.step_speed_m_s[0] == v0 and s.step_speed_m_s[-1] == v1


def test_events_snap_to_ticks_and_events_after_the_end_are_flagged():
    s = build_schedule(0.0, 1.0, 10.0, H, 2, [UpliftEvent(0.05004, 5.0, (1,)),
                                              UpliftEvent(5.0, 1.0)])
    assert s.applied[0]["time_s"] == pytest.approx(0.05) and s.applied[0]["in_run"]
    assert s.applied[1]["in_run"] is False
    assert np.all(s.uplift_change_N[:50, 1] == 0) and np.all(s.uplift_change_N[50:, 1] == 5.0)
    assert not np.any(s.uplift_change_N[:, 0])


def test_a_train_that_would_not_arrive_is_refused():
    with pytest.raises(ScheduleError, match="must lie beyond"):
        build_schedule(10.0, 5.0, 10.0, H, 1, [SpeedEvent(0.0, 20.0)])
    with pytest.raises(ScheduleError, match="pantograph 3"):
        build_schedule(0.0, 1.0, 10.0, H, 2, [UpliftEvent(0.0, 1.0, (2,))])


# -- validation ---------------------------------------------------------------------------------
def test_every_event_and_output_problem_is_reported_at_once():
    bad = SHORT_BASE + """
[[event]]
time_s = -1.0
speed_km_h = 250.0
pantograph = 1
[[event]]
time_s = 0.5
[[event]]
time_s = 0.5
speed_km_h = 250.0
uplift_change_N = 3.0
[[event]]
time_s = 0.2
uplift_change_N = "ten"
pantograph = 4
colour = "red"
[output]
record = ["head_height"]
"""
    import tomllib
    with pytest.raises(ScenarioError) as err:
        parse_scenario(tomllib.loads(bad), "bad.toml")
    text = str(err.value)
    for expected in ("event[1].time_s: expected a number >= 0",
                     "event[1].pantograph: a speed event moves the whole train",
                     "event[2]: expected exactly one of speed_km_h",
                     "got neither", "got speed_km_h, uplift_change_N",
                     "event[4].colour: unknown key",
                     "event[4].uplift_change_N: expected a finite number",
                     "event[4].pantograph: expected a pantograph number 1..1",
                     "output.record: expected a list of \"instance.variable\""):
        assert expected in text, expected
    assert text.startswith("invalid scenario bad.toml")


# -- physics, both drivers ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def event_runs(tmp_path_factory):
    """The short EN 50318 case with an uplift step of +30 N at 0.1 s, with a speed ramp
    300 -> 250 km/h from 0.2 s over 0.2 s, and without events; direct and FMU drivers."""
    from test_run import ocl_run

    tmp = tmp_path_factory.mktemp("events")
    cases = {"plain": "", "uplift": "\n[[event]]\ntime_s = 0.1\nuplift_change_N = 30.0\n",
             "uplift0": "\n[[event]]\ntime_s = 0.0\nuplift_change_N = 30.0\n",
             "f150": "",
             "ramp": "\n[[event]]\ntime_s = 0.2\nspeed_km_h = 250.0\nramp_s = 0.2\n"}
    done = {}
    for name, extra in cases.items():
        path = tmp / f"{name}.toml"
        text = SHORT_BASE + extra
        if name == "f150":
            text = text.replace('preset = "en50318-2002"\n[run]',
                                'preset = "en50318-2002"\nstatic_force_N = 150.0\n[run]')
        path.write_text(text, encoding="utf-8")
        for driver in ("direct", "fmu"):
            if name in ("plain", "uplift0", "f150") and driver == "fmu":
                continue
            out = tmp / f"{name}-{driver}"
            code, stdout, err = ocl_run(path, "--driver", driver, "--out", out,
                                        "--fmu-dir", tmp / "fmus")
            assert code == 0, err
            done[name, driver] = (out, stdout)
    return done


def _frame(out):
    import pandas as pd
    return pd.read_parquet(out / "timeseries.parquet")


def _metrics(out):
    import json
    return json.loads((out / "metrics.json").read_text())["pantographs"][0]


def test_an_uplift_step_raises_the_mean_contact_force_by_the_step(event_runs):
    plain = _metrics(event_runs["plain", "direct"][0])
    lifted = _metrics(event_runs["uplift0", "direct"][0])
    f150 = _metrics(event_runs["f150", "direct"][0])
    assert lifted["mean"] == pytest.approx(f150["mean"], rel=SAME_PANTOGRAPH_MEAN_REL)
    assert lifted["mean"] - plain["mean"] == pytest.approx(30.0, rel=MEAN_SHIFT_REL)
    f_plain = _frame(event_runs["plain", "direct"][0])["contact_force_1_N"].to_numpy()
    f_lift = _frame(event_runs["uplift", "direct"][0])["contact_force_1_N"].to_numpy()
    np.testing.assert_array_equal(f_plain[:101], f_lift[:101])  # nothing changes before 0.1 s
    assert "event at t = 0.1 s: uplift change +30 N" in event_runs["uplift", "direct"][1]


def test_a_speed_ramp_moves_the_train_and_both_drivers_agree(event_runs):
    direct = _frame(event_runs["ramp", "direct"][0])
    fmu = _frame(event_runs["ramp", "fmu"][0])
    x = direct["x_1_m"].to_numpy()
    v = np.diff(x) / H * 3.6
    assert v[:200] == pytest.approx(300.0) and v[-1] == pytest.approx(250.0)
    assert np.all(np.diff(v) <= 1e-9)  # decelerating only
    np.testing.assert_allclose(fmu["x_1_m"], x, atol=1e-9)
    assert np.max(np.abs(fmu["contact_force_1_N"] - direct["contact_force_1_N"])) < \
        RAMP_DRIVER_FORCE_ABS_N
    m = _metrics(event_runs["ramp", "direct"][0])
    assert 250.0 <= m["section_speed_km_h"] < 300.0
    for driver in ("direct", "fmu"):
        assert _metrics(event_runs["uplift", driver][0])["mean"] == pytest.approx(
            _metrics(event_runs["uplift", "direct"][0])["mean"], rel=1e-4)


def test_a_run_ends_at_end_m_after_length_m_or_at_end_time_s():
    import tomllib
    base = SHORT_BASE.replace("end_m = 125.0", "{end}")
    assert "{end}" in base
    by_end = parse_scenario(tomllib.loads(base.format(end="end_m = 125.0")))
    by_length = parse_scenario(tomllib.loads(base.format(end="length_m = 70.0")))
    by_time = parse_scenario(tomllib.loads(base.format(end="end_time_s = 0.5")))
    assert by_length.end_m == by_end.end_m == 125.0 and by_time.end_time_s == 0.5
    s = build_schedule(by_time.start_m, None, by_time.speed_m_s, H, 1, by_time.events,
                       end_time_s=by_time.end_time_s)
    assert s.n_ticks == 501
    s = build_schedule(0.0, None, 10.0, H, 1, [SpeedEvent(0.1, 20.0)], end_time_s=0.3)
    assert s.n_ticks == 301 and s.lead_x_m[-1] == pytest.approx(1.0 + 4.0)
    with pytest.raises(ScenarioError, match="expected exactly one of end_m"):
        parse_scenario(tomllib.loads(base.format(end="end_m = 125.0\nend_time_s = 1.0")))
    with pytest.raises(ScenarioError, match="got none"):
        parse_scenario(tomllib.loads(base.format(end="")))

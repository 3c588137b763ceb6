"""The plot helper (orchestrator/runs/plot_helper.py): the PNGs it draws are the command's own,
byte for byte, and every way it can fail (an error while drawing, no answer, dead before the
request) ends in `HelperFailed` within its time-out and leaves no process behind, so that the
command draws the plots itself (outputs.write_run). The helper killed inside a real run:
tests/test_data_safety.py."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from orchestrator.analysis.plots import draw_plots
from orchestrator.master.timeseries import TimeSeries
from orchestrator.runs import plot_helper
from orchestrator.runs.plot_helper import HelperFailed, PlotHelper

SHORT_WAIT_S = 3.0  # the time-out for the helpers that never answer
ENDED_WITHIN_S = 5.0


def _data() -> TimeSeries:
    """Two pantographs 40 m apart at 300 km/h over 2 s, four supports, a speed event."""
    t = np.arange(2001) * 1e-3
    x = np.column_stack([100.0 + 83.3 * t, 60.0 + 83.3 * t])
    f = (120.0 + 30.0 * np.sin(2 * np.pi * np.outer(t, [1.4, 1.6]))
         + 5.0 * np.sin(300.0 * t)[:, None])
    h = 5.3 + 0.02 * np.sin(2 * np.pi * 1.4 * np.column_stack([t, t + 0.5]))
    supports = np.array([60.0, 120.0, 180.0, 240.0])
    uplift = 0.01 * np.sin(np.outer(t, [1.0, 2.0, 3.0, 4.0]))
    return TimeSeries(t, x, f, h + 0.005, h, uplift, supports,
                      {"events": [{"time_s": 1.0, "speed_km_h": 250.0, "in_run": True}]})


SPECS = [{"kind": "contact_force", "file": "contact_force.png", "title": "test: contact force",
          "section_m": (120.0, 240.0), "cutoff_hz": 20.0},
         {"kind": "heights", "file": "heights.png", "title": "test: heights"}]


def _started() -> PlotHelper:
    helper = PlotHelper.start()
    if helper is None:
        pytest.skip("no plot helper on this machine (one usable core)")
    return helper


def test_the_helpers_plots_are_the_commands_own_byte_for_byte(tmp_path):
    (tmp_path / "helper").mkdir()
    (tmp_path / "here").mkdir()
    helper = _started()
    try:
        helper.draw(_data(), SPECS, tmp_path / "helper")
        written = helper.result()
    finally:
        helper.close()
    assert written == ["contact_force.png", "heights.png"]
    assert draw_plots(_data(), SPECS, tmp_path / "here") == written
    for name in written:
        ours = (tmp_path / "here" / name).read_bytes()
        theirs = (tmp_path / "helper" / name).read_bytes()
        assert ours[:8] == b"\x89PNG\r\n\x1a\n" and ours == theirs, name


def test_an_error_while_drawing_comes_back_as_helper_failed(tmp_path):
    helper = _started()
    try:
        helper.draw(_data(), [{"kind": "spectrum", "file": "x.png", "title": "x"}], tmp_path)
        with pytest.raises(HelperFailed, match="unknown plot kind 'spectrum'"):
            helper.result()
    finally:
        helper.close()
    assert helper._proc.poll() is not None


def _never_answering() -> PlotHelper:
    return PlotHelper(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       start_new_session=True))


def test_a_helper_that_never_answers_fails_within_its_time_out_and_is_ended(tmp_path,
                                                                             monkeypatch):
    monkeypatch.setattr(plot_helper, "WAIT_S", SHORT_WAIT_S)
    monkeypatch.setattr(plot_helper, "WAIT_PER_SAMPLE_S", 0.0)
    helper = _never_answering()
    t0 = time.monotonic()
    try:
        helper.draw(_data(), SPECS, tmp_path)  # 0.3 MB: more than a pipe holds, never read
        with pytest.raises(HelperFailed, match="within 3 s|did not reach"):
            helper.result()
        assert time.monotonic() - t0 < SHORT_WAIT_S + ENDED_WITHIN_S
    finally:
        helper.close()
    assert helper._proc.wait(ENDED_WITHIN_S) is not None
    assert not list(tmp_path.iterdir())


def test_a_helper_dead_before_the_request_fails_at_once(tmp_path):
    helper = _started()
    helper._proc.kill()
    helper._proc.wait(ENDED_WITHIN_S)
    t0 = time.monotonic()
    try:
        helper.draw(_data(), SPECS, tmp_path)
        with pytest.raises(HelperFailed):
            helper.result()
    finally:
        helper.close()
    assert time.monotonic() - t0 < ENDED_WITHIN_S


def test_a_helper_not_asked_to_draw_is_ended_by_close():
    helper = _started()
    helper.close()
    assert helper._proc.wait(ENDED_WITHIN_S) is not None


def test_no_helper_where_it_cannot_help(monkeypatch):
    monkeypatch.setenv(plot_helper.ENV, "0")
    assert PlotHelper.start() is None
    monkeypatch.delenv(plot_helper.ENV)
    monkeypatch.setattr(plot_helper, "_usable_cores", lambda: 1)
    assert PlotHelper.start() is None


def test_the_helper_draws_into_a_relative_folder_from_a_folder_with_its_own_orchestrator(
        tmp_path, monkeypatch):
    """A user's folder is the command's working folder: a relative results folder there, and a
    package of theirs named `orchestrator` that the helper must not import instead of ours."""
    decoy = tmp_path / "orchestrator"
    decoy.mkdir()
    (decoy / "__init__.py").write_text('raise ImportError("the user\'s own orchestrator")\n')
    (tmp_path / "results").mkdir()
    monkeypatch.chdir(tmp_path)
    helper = _started()
    try:
        helper.draw(_data(), SPECS, tmp_path.joinpath("results").relative_to(tmp_path))
        assert helper.result() == ["contact_force.png", "heights.png"]
    finally:
        helper.close()
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "contact_force.png", "heights.png"]

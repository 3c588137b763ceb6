"""EN 50318:2002 validation and convergence through the direct coupled driver."""

import json

import numpy as np

import pytest

from orchestrator.cli import main
from drive import direct_run
from orchestrator.analysis.evaluation import evaluate


def test_all_16_en50318_statistics_are_inside_the_verified_ranges(tmp_path, capsys):
    code = main(["validate", "en50318-2002", "--json", "--out", str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    failed = [c for c in report["checks"] if not c["passed"]]
    assert len(report["checks"]) == 16
    assert not failed, failed
    assert report["passed"] and code == 0
    assert (tmp_path / "contact_force_v250.png").exists()
    assert (tmp_path / "contact_force_v300.png").exists()


def _std(element_length_m, time_step_s):
    ts = direct_run({"line": "en50318-2002", "element_length_m": element_length_m},
                    [{"preset": "en50318-2002"}], speed_m_s=300 / 3.6, start_m=30.0,
                    end_m=400.0, time_step_s=time_step_s)
    return evaluate(ts, (5, 6), 20.0, 300 / 3.6)[0]["std"]


@pytest.fixture(scope="module")
def reference_std():
    return _std(1.0, 1e-3)


def test_halving_the_time_step_moves_the_standard_deviation_by_less_than_1_percent(reference_std):
    assert _std(1.0, 5e-4) == pytest.approx(reference_std, rel=0.01)


def test_halving_the_element_length_moves_the_standard_deviation_by_less_than_1_percent(
        reference_std):
    assert _std(0.5, 1e-3) == pytest.approx(reference_std, rel=0.01)


def test_two_pantographs_on_one_train():
    """Two identical pantographs at the same place act on the wire as one pantograph with every
    mass, stiffness, damping and force doubled (springs in parallel): each carries half of that
    pantograph's force, step by step. A trailing pantograph 100 m behind runs on the wire the
    leading one set in motion."""
    base = dict(catenary={"line": "en50318-2002", "element_length_m": 1.0},
                speed_m_s=300 / 3.6, start_m=230.0, end_m=230.0 + 0.8 * 300 / 3.6,
                time_step_s=1e-3)
    pan = {"preset": "en50318-2002"}
    double = {"preset": "en50318-2002", "masses_kg": [14.4, 30.0],
              "stiffness_N_per_m": [8400.0, 100.0], "damping_Ns_per_m": [20.0, 180.0],
              "static_force_N": 240.0, "contact_stiffness_N_per_m": 1.0e5}
    pair = direct_run(pantographs=[pan, pan], **base)
    one = direct_run(pantographs=[double], **base)
    np.testing.assert_allclose(pair.contact_force_N[:, 0], pair.contact_force_N[:, 1], atol=1e-9)
    np.testing.assert_allclose(pair.contact_force_N[:, 0], 0.5 * one.contact_force_N[:, 0],
                               atol=1e-5)
    train = direct_run(pantographs=[pan, {**pan, "offset_m": 100.0}], **base)
    np.testing.assert_allclose(train.x_m[:, 0] - train.x_m[:, 1], 100.0)
    assert np.all(np.isfinite(train.contact_force_N)) and train.contact_force_N[:, 1].std() > 5.0

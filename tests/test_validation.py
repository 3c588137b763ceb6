"""EN 50318:2002 validation and convergence through the direct coupled driver."""

import json

import pytest

from orchestrator.cli import main
from orchestrator.direct import DirectRunConfig, PantographSlot, run_direct
from orchestrator.evaluation import evaluate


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
    cfg = DirectRunConfig(catenary={"line": "en50318-2002", "element_length_m": element_length_m},
                          pantographs=(PantographSlot({"preset": "en50318-2002"}),),
                          speed_m_s=300 / 3.6, start_m=30.0, end_m=400.0,
                          time_step_s=time_step_s)
    ts = run_direct(cfg)
    return evaluate(ts, (5, 6), 20.0, 300 / 3.6)[0]["std"]


@pytest.fixture(scope="module")
def reference_std():
    return _std(1.0, 1e-3)


def test_halving_the_time_step_moves_the_standard_deviation_by_less_than_1_percent(reference_std):
    assert _std(1.0, 5e-4) == pytest.approx(reference_std, rel=0.01)


def test_halving_the_element_length_moves_the_standard_deviation_by_less_than_1_percent(
        reference_std):
    assert _std(0.5, 1e-3) == pytest.approx(reference_std, rel=0.01)

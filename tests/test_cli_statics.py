"""`ocl-cosim statics`: the report, the JSON contract of issue 2, and clear errors."""

import json
import subprocess
import sys

import pytest

from orchestrator.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_has_the_promised_fields(capsys):
    code, out, _ = run(capsys, "statics", "seed-base", "--presag", "0.2", "--json",
                       "--element-length", "1.0", "--dim", "2")
    assert code == 0
    r = json.loads(out)
    for key in ("dropper_lengths_m", "contact_wire_height_at_droppers_m",
                "target_height_at_droppers_m", "tension_N", "max_height_error_m",
                "elasticity", "uniformity"):
        assert key in r
    assert len(r["dropper_lengths_m"]) == 15 and len(r["dropper_lengths_m"][0]) == 5
    assert set(r["tension_N"]) == {"contact_wire", "messenger_wire"}
    assert r["max_height_error_m"] < 1e-4
    assert r["target_height_at_droppers_m"][7][2] == pytest.approx(-0.010)
    assert len(r["elasticity"]["x_m"]) == len(r["elasticity"]["mm_per_N"]) == 101


def test_tension_override_and_report(capsys, tmp_path):
    png = tmp_path / "e.png"
    code, out, _ = run(capsys, "statics", "seed-base", "--tension", "31000,23000",
                       "--element-length", "1.0", "--plot", str(png))
    assert code == 0
    assert "31000.0 N" in out and "23000.0 N" in out
    assert "Elasticity along span 8" in out
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["statics", "nowhere.toml"], "not a preset name"),
    (["statics", "seed-base", "--presag", "80"], "presag.per_mille"),
    (["statics", "seed-base", "--span", "99"], "--span: expected a span between 1 and 15"),
])
def test_bad_input_gets_a_clear_message_and_non_zero_exit(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert message in err and "Traceback" not in err


def test_argument_errors_come_from_the_parser_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "statics", "seed-base",
                           "--tension", "27000"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "expected two numbers in N separated by a comma" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_design_that_needs_pushing_droppers_is_refused(capsys, tmp_path):
    """An upward pre-sag of 4 per mille with steady arms that carry no static load asks the
    droppers near the supports to push: form-finding must refuse it, saying where."""
    path = tmp_path / "arched.toml"
    path.write_text('[line]\nextends = "seed-base"\n[steady_arm]\n'
                    'holds_contact_wire_height = false\n[presag]\nper_mille = -4.0\n')
    code, out, err = run(capsys, "statics", str(path), "--dim", "2", "--element-length", "2.0")
    assert code == 1
    assert "arched" in err and "would have to push" in err and "x = " in err
    assert "Traceback" not in err

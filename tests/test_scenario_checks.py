"""Every problem of a scenario before the run, all at once: the line and the built-in
pantographs through the model cores' checks, unknown [[pantograph]] keys beside other sections'
errors, the evaluation section against the line and the run; warnings for what runs but
deserves a look."""

from __future__ import annotations

import contextlib
import io

import pytest

from orchestrator.cli import main
from orchestrator.scenario import ScenarioError, load_run_scenario

BASE = """
[line]
preset = "{line}"
presag_per_mille = {presag}
[[pantograph]]
preset = "{pan}"
{extra}
[run]
speed_km_h = {speed}
start_m = 55.0
end_m = 125.0
[evaluation]
spans = {spans}
"""


def scenario(tmp_path, line="en50318-2002", pan="en50318-2002", extra="", speed=300.0,
             spans="[2, 2]", presag=0.0):
    path = tmp_path / "s.toml"
    path.write_text(BASE.format(line=line, pan=pan, extra=extra, speed=speed, spans=spans,
                                presag=presag))
    return path


def problems(path, *overrides):
    with pytest.raises(ScenarioError) as err:
        load_run_scenario(path, overrides)
    return err.value.problems


def test_line_pantograph_and_other_sections_are_reported_together(tmp_path):
    path = scenario(tmp_path, line="no-such-line", pan="no-such-pantograph",
                    extra="masses = [1.0]\n")
    path.write_text(path.read_text() + "[output]\nrecord = 3\n")
    found = problems(path)
    text = "\n".join(found)
    assert "pantograph[1].masses: unknown key" in text
    assert "output.record" in text
    # the model checks run on a scenario that parses; with its other problems fixed they
    # name the preset and the line
    path = scenario(tmp_path, line="no-such-line", pan="no-such-pantograph")
    text = "\n".join(problems(path))
    assert "[line]: invalid line definition no-such-line" in text and "presets:" in text
    assert "pantograph[1]: preset: unknown pantograph preset 'no-such-pantograph'" in text


def test_a_bad_pantograph_value_is_found_before_the_run(tmp_path):
    text = "\n".join(problems(scenario(tmp_path), "pantograph.1.static_force_N=-5"))
    assert "pantograph[1]: static_force_N: expected an uplift force >= 0 N" in text


def test_an_evaluation_section_outside_the_run_or_the_line(tmp_path):
    text = "\n".join(problems(scenario(tmp_path, spans="[3, 4]")))
    assert "evaluation.spans [3, 4] = x 120..240 m: pantograph 1 runs x 55..125 m" in text
    text = "\n".join(problems(scenario(tmp_path, spans="[9, 12]")))
    assert "evaluation.spans: expected spans between 1 and 10" in text


def test_values_outside_the_physics_envelope_run_but_warn(tmp_path):
    s, _ = load_run_scenario(scenario(tmp_path, speed=330.0, presag=-0.2))
    text = "\n".join(s.warnings)
    assert "330 km/h is 75 % of the contact wire's wave speed" in text
    assert "line.presag_per_mille: -0.2 is negative" in text
    s, _ = load_run_scenario(scenario(tmp_path))
    assert s.warnings == ()


def test_the_command_says_it_all_at_once_and_runs_nothing(tmp_path):
    path = scenario(tmp_path, pan="no-such-pantograph", spans="[3, 4]")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(path), "--driver", "direct", "--out", str(tmp_path / "out")])
    text = err.getvalue()
    assert code == 2 and "Traceback" not in text
    assert "unknown pantograph preset" in text and "evaluation.spans [3, 4]" in text
    assert "%" not in text  # no progress: nothing ran


def test_a_bad_contact_wire_shape_is_refused_by_the_command(tmp_path):
    """`ocl-cosim run --set line.contact_wire_shape=...`: the catenary core's check names the
    key and the values it takes, before anything runs (exit 2, no traceback, no results)."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["run", str(scenario(tmp_path)), "--set", "line.contact_wire_shape=bent",
                     "--out", str(tmp_path / "out")])
    text = err.getvalue()
    assert code == 2, text
    assert "Traceback" not in text
    assert "contact_wire_shape: expected one of 'sagging', 'straight'" in text
    assert "got 'bent'" in text
    assert not (tmp_path / "out").exists()
    s, _ = load_run_scenario(scenario(tmp_path), ["line.contact_wire_shape=straight"])
    assert s.catenary["contact_wire_shape"] == "straight"

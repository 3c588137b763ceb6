"""Bad input through the real command: exit code 2, no traceback, the words a user needs
(issue 11's messages). The vendor FMU is the minimal C one (tests/vendor_min_pantograph.c)."""

from __future__ import annotations

import contextlib
import io
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from orchestrator.cli import main  # noqa: E402
from vendor_min_fmu import NO_COMPILER, build_min_vendor_fmu  # noqa: E402

SCENARIO = """
[line]
preset = "en50318-2002"
[[pantograph]]
fmu = "{fmu}"
map = {{ {map} }}
[run]
speed_km_h = 300.0
start_m = 55.0
end_m = 125.0
[evaluation]
spans = [2, 2]
"""
GOOD_MAP = 'wire_height = "z_wire", contact_force = "F_contact", head_height = "z_head"'


def ocl(*argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main([*map(str, argv)])
    return code, err.getvalue()


@pytest.fixture(scope="module")
def vendor(tmp_path_factory):
    fmu = build_min_vendor_fmu(tmp_path_factory.mktemp("vendor"))
    if fmu is None:
        pytest.skip(NO_COMPILER)
    return fmu


def scenario(tmp_path: Path, fmu: str, mapping: str = GOOD_MAP) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(fmu=fmu, map=mapping))
    return path


def expect_refusal(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)


def test_a_folder_given_as_an_fmu_is_called_a_folder(tmp_path):
    (tmp_path / "Vendor.fmu").mkdir()
    code, err = ocl("run", scenario(tmp_path, "Vendor.fmu"), "--out", tmp_path / "out")
    expect_refusal(code, err, "is a folder", "expected an .fmu file")
    assert "does not exist" not in err


def test_a_model_description_that_says_fmi_1_0_gets_a_message(vendor, tmp_path):
    bad = tmp_path / "Old.fmu"
    with zipfile.ZipFile(vendor) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')
            dst.writestr(item, data)
    code, err = ocl("run", scenario(tmp_path, "Old.fmu"), "--out", tmp_path / "out")
    expect_refusal(code, err, 'fmiVersion="1.0"', "FMI 2.0 and 3.0", str(bad))
    assert "TypeError" not in err
    code, err = ocl("inspect", bad)
    expect_refusal(code, err, 'fmiVersion="1.0"')


def test_run_hints_in_scenario_syntax_and_two_roles_on_one_variable_are_refused(vendor,
                                                                              tmp_path):
    (tmp_path / "V.fmu").write_bytes(vendor.read_bytes())
    mapping = 'contact_force = "F_contact", head_height = "F_contact"'
    code, err = ocl("run", scenario(tmp_path, "V.fmu", mapping), "--out", tmp_path / "out")
    expect_refusal(code, err, 'map = { wire_height = "NAME" }',
                   "contact_force and head_height are mapped to one variable, 'F_contact'")
    assert "--map" not in err


def test_build_fmus_usage_errors_exit_2(tmp_path):
    code, err = ocl("build-fmus", "--slots", "0", "--out", tmp_path)
    expect_refusal(code, err, "--slots 0", "at least 1")
    assert not list(tmp_path.iterdir())  # nothing built


def test_a_failing_set_real_names_the_variable_and_the_value(vendor):
    from orchestrator.slaves.base import SlaveError
    from orchestrator.slaves.opening import open_slave

    slave = open_slave(vendor, "pantograph_1")
    try:
        slave.set_parameters({"F_static": 120.0})
        slave.initialize(0.0)
        with pytest.raises(SlaveError, match=r"setReal of F_static = 5 failed"):
            slave.set_real(["F_static"], [5.0])  # a fixed parameter, after initialisation
    finally:
        slave.terminate()

"""`ocl-cosim inspect FMU`: the interface of an FMU and whether it serves as pantograph or
catenary, every problem listed; `orchestrator.units` conversions.

Our FMUs are built once per module; a vendor-style pythonfmu pantograph (its own names, mm and
km/h) is built from a small slave script and given units by rewriting its model description.
"""

from __future__ import annotations

import json
import zipfile

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from orchestrator.build import fmus as fmu_build  # noqa: E402
from orchestrator.slaves import units  # noqa: E402
from orchestrator.cli import main  # noqa: E402
from orchestrator.slaves.interface import read_interface  # noqa: E402
from orchestrator.slaves.roles import check_role  # noqa: E402
from vendor_fmu import BASE_UNITS, VENDOR_UNITS, build_vendor, rewrite, with_units  # noqa: E402

VENDOR_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class OclInspectVendorPantograph(Fmi2Slave):
    author = "vendor"
    description = "vendor-style pantograph for the inspect tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.z_wire = 5300.0
        self.v_wire = 0.0
        self.v_train = 0.0
        self.F_contact = 120.0
        self.z_head = 5300.0
        for name in ("z_wire", "v_wire", "v_train"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("F_contact", "z_head"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.z_head = self.z_wire
        return True
'''
VENDOR_MAP = ["--map", "wire_height=z_wire", "--map", "wire_velocity=v_wire",
              "--map", "speed=v_train", "--map", "contact_force=F_contact",
              "--map", "head_height=z_head"]


# -- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    return fmu_build.build_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="module")
def vendor_raw(tmp_path_factory):
    """The vendor pantograph as pythonfmu builds it: no units."""
    return build_vendor(tmp_path_factory.mktemp("vendor"), VENDOR_SLAVE,
                        "ocl_inspect_vendor_pantograph")


@pytest.fixture(scope="module")
def vendor(vendor_raw):
    return rewrite(vendor_raw, vendor_raw.with_name("Vendor.fmu"), with_units(VENDOR_UNITS))


def run(capsys, *argv):
    code = main(["inspect", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


# -- units --------------------------------------------------------------------------------------
def test_unit_conversions():
    assert units.conversion("mm", "m") == pytest.approx((1e-3, 0.0))
    assert units.conversion("km/h", "m/s") == pytest.approx((1 / 3.6, 0.0))
    assert units.conversion("kN", "N") == pytest.approx((1e3, 0.0))
    assert units.conversion("daN", "kN") == pytest.approx((1e-2, 0.0))
    assert units.conversion("N/mm", "kN/m") == pytest.approx((1.0, 0.0))
    assert units.conversion("mm/N", "m/N") == pytest.approx((1e-3, 0.0))
    assert units.conversion("ms", "s") == pytest.approx((1e-3, 0.0))
    assert units.conversion("g", "kg") == pytest.approx((1e-3, 0.0))
    assert units.conversion("cm", "km") == pytest.approx((1e-5, 0.0))
    assert units.conversion_from_base({"m": 1}, 0.001, 0.0, "m", "millimetre") == \
        pytest.approx((1e-3, 0.0))
    with pytest.raises(units.UnitError, match=r"'s' \(time\) cannot be converted to 'm'"):
        units.conversion("s", "m")
    with pytest.raises(units.UnitError, match="unknown unit 'furlong'"):
        units.conversion("furlong", "m")


# -- our FMUs -----------------------------------------------------------------------------------
def test_pantograph_fmu_is_a_pantograph_not_a_catenary(ours, capsys):
    code, out, _ = run(capsys, ours["Pantograph"])
    assert code == 0
    assert "FMI 2.0" in out and "coSimulation Pantograph" in out
    assert "canGetAndSetFMUstate = true" in out
    assert "canHandleVariableCommunicationStepSize = true" in out
    assert "role pantograph: OK" in out and "usable as: pantograph" in out
    assert "contact_force       output     continuous   Real     N" in out
    assert "role catenary (1 slot): NOT USABLE, 4 problems:" in out
    code, out, _ = run(capsys, ours["Pantograph"], "--role", "catenary")
    assert code == 1
    for name in ("pantograph_1.x", "pantograph_1.force", "pantograph_1.wire_height",
                 "pantograph_1.wire_velocity"):
        assert f"- {name}: missing" in out


def test_catenary_fmu_is_a_catenary_not_a_pantograph(ours, capsys):
    interface = read_interface(ours["Catenary"])
    assert interface.fmi_version == "2.0" and interface.co_simulation
    assert interface.model_identifiers == {"coSimulation": "Catenary"}
    cat = check_role(interface, "catenary", {})
    assert cat.ok and cat.problems == [] and cat.slots == 2
    assert cat.mapping["pantograph_2.wire_velocity"] == "pantograph_2.wire_velocity"
    assert cat.conversions["pantograph_1.x"] == (1.0, 0.0)
    panto = check_role(interface, "pantograph", {})
    assert not panto.ok
    # pantograph_k.wire_height exists, but no plain wire_height: each required variable listed
    # (a pantograph needs only wire_height in and contact_force out; the rest is optional)
    assert len(panto.problems) == 2
    assert all("missing" in p for p in panto.problems)

    code, out, _ = run(capsys, ours["Catenary"], "--role", "pantograph", "--json")
    assert code == 1
    data = json.loads(out)
    assert set(data) >= {"path", "fmi_version", "co_simulation", "capabilities", "variables",
                         "roles"}
    assert list(data["roles"]) == ["pantograph"]
    assert data["roles"]["pantograph"]["ok"] is False
    assert len(data["roles"]["pantograph"]["problems"]) == 2
    x = next(v for v in data["variables"] if v["name"] == "pantograph_1.x")
    assert (x["causality"], x["type"], x["unit"]) == ("input", "Real", "m")


# -- a vendor pantograph ------------------------------------------------------------------------
def test_vendor_pantograph_with_map_and_conversions(vendor, capsys):
    code, out, _ = run(capsys, vendor, "--role", "pantograph", *VENDOR_MAP)
    assert code == 0, out
    assert "role pantograph: OK" in out
    assert "wire_height <- z_wire   [mm -> m: x 0.001]" in out
    code, out, _ = run(capsys, vendor, *VENDOR_MAP, "--json")
    assert code == 0
    roles = json.loads(out)["roles"]
    assert roles["pantograph"]["ok"] and not roles["catenary"]["ok"]
    p = roles["pantograph"]
    assert p["mapping"]["wire_height"] == "z_wire"
    assert p["conversions"]["wire_height"]["scale"] == pytest.approx(1e-3)
    assert p["conversions"]["head_height"]["scale"] == pytest.approx(1e-3)
    assert p["conversions"]["wire_velocity"]["scale"] == pytest.approx(1e-3)
    assert p["conversions"]["speed"]["scale"] == pytest.approx(1 / 3.6)
    assert p["conversions"]["contact_force"]["scale"] == 1.0
    assert "head_velocity" not in p["mapping"]  # optional and absent


def test_vendor_without_map_lists_every_missing_variable(vendor, capsys):
    code, out, _ = run(capsys, vendor, "--role", "pantograph")
    assert code == 1
    assert "NOT USABLE, 2 problems" in out  # wire_height and contact_force: the required ones
    assert "--map wire_height=NAME" in out


def test_vendor_without_units_is_accepted_with_warnings(vendor_raw, capsys):
    code, out, _ = run(capsys, vendor_raw, "--role", "pantograph", *VENDOR_MAP)
    assert code == 0
    assert "warning: wire_height (mapped to z_wire): no unit declared; assumed m" in out
    assert "warning: contact_force (mapped to F_contact): no unit declared; assumed N" in out


def test_unit_known_only_by_its_base_unit_definition(vendor_raw, tmp_path):
    fmu = rewrite(vendor_raw, tmp_path / "v.fmu", with_units(
        {**VENDOR_UNITS, "z_wire": "millimetre"},
        {**BASE_UNITS, "millimetre": {"m": "1", "factor": "0.001"}}))
    check = check_role(read_interface(fmu), "pantograph", dict(
        a.split("=") for a in VENDOR_MAP[1::2]))
    assert check.ok, check.problems
    assert check.conversions["wire_height"] == pytest.approx((1e-3, 0.0))
    assert any("millimetre" in w and "BaseUnit" in w for w in check.warnings)


def test_vendor_problems_all_at_once(vendor_raw, tmp_path, capsys):
    """A missing mapped variable, an output where an input is needed (whose unit N is also no
    length), two roles on one variable, a unit that cannot be converted (z_head in s) and an
    unknown unit without a definition: every one listed, exit 1."""
    fmu = rewrite(vendor_raw, tmp_path / "bad.fmu", with_units(
        {**VENDOR_UNITS, "z_head": "s", "v_train": "furlong/fortnight"}))
    code, out, _ = run(capsys, fmu, "--role", "pantograph",
                       "--map", "wire_height=F_contact", "--map", "wire_velocity=nope",
                       "--map", "speed=v_train", "--map", "contact_force=F_contact",
                       "--map", "head_height=z_head")
    assert code == 1
    problems = [line for line in out.splitlines() if line.startswith("  - ")]
    expected = [
        "wire_height (mapped to F_contact): causality output, expected input",
        "wire_height (mapped to F_contact): unit 'N' (force) cannot be converted to 'm'",
        "wire_velocity (mapped to nope): the FMU has no variable named 'nope'",
        "speed (mapped to v_train): unit 'furlong/fortnight' is unknown",
        "head_height (mapped to z_head): unit 's' (time) cannot be converted to 'm'",
        "wire_height and contact_force are mapped to one variable, 'F_contact'",
    ]
    for text in expected:
        assert any(text in p for p in problems), (text, out)
    assert f"NOT USABLE, {len(problems)} problems" in out
    assert len(problems) == 6


def test_wire_height_in_seconds_is_a_problem(vendor_raw, tmp_path):
    fmu = rewrite(vendor_raw, tmp_path / "s.fmu",
                  with_units({**VENDOR_UNITS, "z_wire": "s"}))
    check = check_role(read_interface(fmu), "pantograph",
                       dict(a.split("=") for a in VENDOR_MAP[1::2]))
    assert not check.ok
    assert check.problems == [
        "wire_height (mapped to z_wire): unit 's' (time) cannot be converted to 'm' (length)"]
    assert "wire_height" not in check.conversions


def test_map_of_a_name_that_is_no_role_variable(vendor, capsys):
    code, out, _ = run(capsys, vendor, "--role", "pantograph", *VENDOR_MAP,
                       "--map", "contact_forse=F_contact")
    assert code == 1
    assert "--map contact_forse=F_contact: contact_forse is no variable of the pantograph" in out
    code, _, err = run(capsys, vendor, "--map", "wire_height")
    assert code == 2 and "expected ROLE=NAME" in err


# -- not an FMU, model exchange, FMI 3.0 --------------------------------------------------------
def test_not_a_readable_fmu(tmp_path, capsys):
    code, out, err = run(capsys, tmp_path / "missing.fmu")
    assert code == 2 and "no such file" in err and "Traceback" not in err
    text = tmp_path / "text.fmu"
    text.write_text("not a zip")
    code, out, err = run(capsys, text)
    assert code == 2 and "not an FMU" in err and "zip" in err
    plain = tmp_path / "plain.fmu"
    with zipfile.ZipFile(plain, "w") as zf:
        zf.writestr("readme.txt", "hello")
    code, out, err = run(capsys, plain)
    assert code == 2 and "without modelDescription.xml" in err
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(broken, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription")
    code, out, err = run(capsys, broken)
    assert code == 2 and "cannot be read" in err and "Traceback" not in err


ME_ONLY = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="MeOnly" guid="{0b7c3ab2-0000-0000-0000-1}"
    variableNamingConvention="structured">
  <ModelExchange modelIdentifier="MeOnly"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="wire_height" valueReference="1" causality="input"
        variability="continuous" description="wire"><Real unit="m" start="5.3"/></ScalarVariable>
    <ScalarVariable name="contact_force" valueReference="2" causality="output"
        variability="continuous" description="force"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="speed" valueReference="3" causality="input"
        variability="discrete" description="speed"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def test_model_exchange_only(tmp_path, capsys):
    fmu = tmp_path / "MeOnly.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", ME_ONLY)
    code, out, _ = run(capsys, fmu, "--role", "pantograph")
    assert code == 1
    assert "model identifiers: modelExchange MeOnly" in out and "co-simulation: no" in out
    for text in ("no co-simulation interface (model exchange only)",
                 "contact_force: unit 'm' (length) cannot be converted to 'N'"):
        assert f"  - {text}" in out, (text, out)
    # optional roles: a wrong one is not used (a warning), a missing one is not a problem
    assert "warning: optional speed: type Integer, expected Real; not used" in out
    assert "  - wire_velocity: missing" not in out and "  - head_height: missing" not in out
    data = json.loads(run(capsys, fmu, "--json")[1])
    assert data["co_simulation"] is False and data["capabilities"] == {}
    assert data["roles"]["pantograph"]["ok"] is False
    assert data["roles"]["catenary"]["ok"] is False


FMI3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="P3" instantiationToken="{0b7c3ab2-3}">
  <CoSimulation modelIdentifier="P3" canGetAndSetFMUState="true"
      canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="wire_height" valueReference="1" causality="input" unit="m" start="5.3"/>
    <Float64 name="wire_velocity" valueReference="2" causality="input" unit="m/s" start="0"/>
    <Float64 name="speed" valueReference="3" causality="input" unit="m/s" start="0"/>
    <Float64 name="contact_force" valueReference="4" causality="output" unit="N"/>
    <Float64 name="head_height" valueReference="5" causality="output" unit="m"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4"/><Output valueReference="5"/>
  </ModelStructure>
</fmiModelDescription>
"""


def test_fmi3_co_simulation_serves_and_model_exchange_only_does_not(tmp_path, capsys):
    fmu = tmp_path / "P3.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", FMI3)
    interface = read_interface(fmu)
    assert interface.fmi_version == "3.0" and interface.co_simulation
    assert interface.capabilities["canGetAndSetFMUstate"] is True
    assert interface.variable("contact_force").type == "Float64"
    check = check_role(interface, "pantograph", {})
    assert check.ok and check.problems == []
    assert check.mapping["wire_height"] == "wire_height"
    code, out, _ = run(capsys, fmu, "--role", "pantograph")
    assert code == 0 and "FMI 3.0" in out and "role pantograph: OK" in out
    # model exchange only: the same message as for FMI 2.0
    me_only = tmp_path / "P3me.fmu"
    with zipfile.ZipFile(me_only, "w") as zf:
        zf.writestr("modelDescription.xml", FMI3.replace(
            '<CoSimulation modelIdentifier="P3" canGetAndSetFMUState="true"\n'
            '      canHandleVariableCommunicationStepSize="true"/>',
            '<ModelExchange modelIdentifier="P3"/>'))
    check = check_role(read_interface(me_only), "pantograph", {})
    assert check.problems == ["no co-simulation interface (model exchange only)"]
    code, out, _ = run(capsys, me_only, "--role", "pantograph")
    assert code == 1 and "  - no co-simulation interface (model exchange only)" in out

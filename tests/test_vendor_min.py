"""The minimal vendor pantograph FMU (tests/vendor_min_pantograph.c, FMI 2.0 co-simulation, one
input z_wire [mm], no FMU state), on its own: it compiles and fmpy validates it, and
`fmpy.simulate_fmu` runs it alone against a constant wire: 0 N at t = 0 (nothing is computed in
initialisation mode), F_static + F_aero at the end of a 2 s run. Skipped without a C compiler.
"""

from __future__ import annotations

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from vendor_min_fmu import NO_COMPILER, VARIABLES, build_min_vendor_fmu  # noqa: E402


@pytest.fixture(scope="module")
def vendor_min(tmp_path_factory):
    fmu = build_min_vendor_fmu(tmp_path_factory.mktemp("vendor_min"))
    if fmu is None:
        pytest.skip(NO_COMPILER)
    return fmu


def test_it_compiles_and_fmpy_validates_it(vendor_min):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(vendor_min)) == []
    md = read_model_description(str(vendor_min))
    cs = md.coSimulation
    assert md.fmiVersion == "2.0" and cs.modelIdentifier == "vendor_min_pantograph"
    assert not cs.canGetAndSetFMUstate and not cs.canSerializeFMUstate
    assert md.modelExchange is None
    found = {v.name: (v.causality, v.unit, v.valueReference) for v in md.modelVariables}
    assert found == VARIABLES
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["z_wire"]
    assert {u.name for u in md.unitDefinitions} == {u for _, u, _ in VARIABLES.values()}


@pytest.mark.parametrize("aero", [
    {},  # the EN 50318:2002 defaults: F_static 120 N, no aerodynamic force
    {"v_train": 300.0, "c_aero2": 0.00095, "c_aero1": 0.0017, "c_aero0": -0.2},  # DSA380's law
])
def test_alone_against_a_constant_wire_it_settles_to_static_plus_aero(vendor_min, aero):
    wire_mm = 5300.0  # z_working: the frame spring is unstrained in the static contact
    signal = np.array([(0.0, wire_mm), (2.0, wire_mm)],
                      dtype=[("time", np.float64), ("z_wire", np.float64)])
    result = fmpy.simulate_fmu(str(vendor_min), stop_time=2.0, output_interval=1e-3,
                               start_values=aero, input=signal,
                               output=["F_contact", "z_head"])
    v = aero.get("v_train", 0.0)
    expected = 120.0 + aero.get("c_aero2", 0.0) * v**2 + aero.get("c_aero1", 0.0) * v \
        + aero.get("c_aero0", 0.0)
    assert result["time"][0] == 0.0 and result["time"][-1] == pytest.approx(2.0)
    assert result["F_contact"][0] == 0.0  # reported during initialisation: nothing computed yet
    assert result["F_contact"][-1] == pytest.approx(expected, rel=1e-6)
    # the head stands above the wire by the contact's penetration F / k_contact (50 N/mm)
    assert result["z_head"][-1] == pytest.approx(wire_mm + expected / 50.0, rel=1e-9)

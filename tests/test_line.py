"""Line definitions: presets load with sources for every value; bad files get clear messages."""

import textwrap

import pytest

from catenary_fmu.line import STATUSES, LineDefinitionError, load_line, preset_names

PHYSICAL_SECTIONS = ("spans", "contact_wire", "messenger_wire", "dropper", "steady_arm",
                     "messenger_support", "registration", "stagger", "presag", "anchoring", "damping")


def test_the_five_presets_exist():
    assert set(preset_names()) >= {"seed-low", "seed-base", "seed-high", "en50318-2002",
                                   "benchmark-2018-type"}


@pytest.mark.parametrize("name", ["seed-low", "seed-base", "seed-high", "en50318-2002",
                                  "benchmark-2018-type"])
def test_every_value_of_a_preset_cites_its_source_and_status(name):
    import tomllib
    from catenary_fmu.line import _read_with_bases, preset_path
    data = _read_with_bases(preset_path(name), ())
    sources = data["sources"]
    for section in PHYSICAL_SECTIONS:
        for key in data.get(section, {}):
            text = sources.get(f"{section}.{key}")
            assert text, f"{name}: {section}.{key} has no source"
            assert text.split(":")[0] in STATUSES
    del tomllib


def test_seed_presets_carry_the_seed_tension_classes():
    t = {n: (load_line(n).contact_wire.tension_N, load_line(n).messenger_wire.tension_N)
         for n in ("seed-low", "seed-base", "seed-high")}
    assert t == {"seed-low": (23000.0, 17000.0), "seed-base": (27000.0, 20000.0),
                 "seed-high": (31000.0, 23000.0)}
    low = load_line("seed-low")
    assert low.span_lengths_m == (50.0,) * 15 and low.encumbrance_m[0] == 1.6


def _write(tmp_path, text, name="line.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


GOOD = """
[spans]
count = 2
length_m = 50.0
encumbrance_m = 1.6
dropper_positions_m = [5.0, 25.0, 45.0]
[contact_wire]
mass_kg_per_m = 1.0
tension_N = 20000.0
EA_N = 1.4e7
EI_Nm2 = 150.0
[messenger_wire]
mass_kg_per_m = 1.0
tension_N = 15000.0
EA_N = 1.4e7
[dropper]
mass_kg_per_m = 0.1
stiffness_N_per_m = 1e5
"""


def test_a_minimal_definition_loads_with_defaults(tmp_path):
    line = load_line(_write(tmp_path, GOOD))
    assert line.n_spans == 2 and line.dropper_x_m()[1] == [55.0, 75.0, 95.0]
    assert line.anchor_left.horizontal == "fixed" and line.anchor_right.horizontal == "tensioned"


def test_all_problems_of_a_file_are_reported_at_once_with_file_and_key(tmp_path):
    bad = GOOD.replace("dropper_positions_m = [5.0, 25.0, 45.0]",
                       "dropper_positions_m = [5.0, 25.0, 55.0]")
    bad = bad.replace("mass_kg_per_m = 0.1", "mass_kg_per_m = -0.1")
    bad = bad.replace("EA_N = 1.4e7\nEI_Nm2", "EA_N = \"stiff\"\nEI_Nm2")
    bad += "\n[steady_arm]\nmass_kg = 1.0\nstifness_N_per_m = 300.0\n"
    path = _write(tmp_path, bad)
    with pytest.raises(LineDefinitionError) as err:
        load_line(path)
    msg = str(err.value)
    assert str(path) in msg
    assert "strictly inside its span" in msg
    assert "dropper.mass_kg_per_m: expected a number >= 0" in msg
    assert "contact_wire.EA_N: expected a number" in msg
    assert "steady_arm.stifness_N_per_m: unknown key" in msg
    assert len(err.value.problems) == 5  # the dropper list is wrong in both spans


@pytest.mark.parametrize("edit, expected", [
    (("count = 2", "count = 0"), "spans.count: expected a whole number >= 1"),
    (("stiffness_N_per_m = 1e5", "stiffness_N_per_m = 1e5\nEA_N = 2e5"),
     "exactly one of EA_N or stiffness_N_per_m"),
    (("tension_N = 20000.0", "tension_N = 2e6"), "strains the wire by more than 1 %"),
    (("[dropper]", "[presag]\nshape = \"middle\"\n[dropper]"), "presag.shape: expected one of"),
    (("[dropper]", "[anchoring]\nleft = { horizontal = \"tensioned\" }\n"
                   "right = { horizontal = \"tensioned\" }\n[dropper]"),
     "at least one end must be horizontally 'fixed'"),
    (("[dropper]", "[presag]\nheights_at_droppers_mm = [0, -10]\n[dropper]"),
     "expected one value per dropper"),
    (("dropper_positions_m = [5.0, 25.0, 45.0]", "dropper_positions_m = [25.0, 5.0, 45.0]"),
     "strictly increasing"),
    (("[dropper]", "[line]\ncontact_wire_shape = \"flat\"\n[dropper]"),
     "line.contact_wire_shape: expected one of 'sagging', 'straight' .*got 'flat'"),
])
def test_bad_values_name_the_key_and_what_was_expected(tmp_path, edit, expected):
    with pytest.raises(LineDefinitionError, match=expected):
        load_line(_write(tmp_path, GOOD.replace(*edit)))


def test_broken_toml_and_missing_files(tmp_path):
    with pytest.raises(LineDefinitionError, match="not valid TOML"):
        load_line(_write(tmp_path, "[spans\ncount = 1"))
    with pytest.raises(LineDefinitionError, match="not a preset name"):
        load_line(tmp_path / "nope.toml")


def test_a_definition_can_extend_a_preset(tmp_path):
    path = _write(tmp_path, """
        [line]
        extends = "seed-base"
        name = "seed-variant"
        [presag]
        per_mille = 0.2
        [sources]
        "presag.per_mille" = "chosen: a variant"
    """)
    line = load_line(path)
    assert line.name == "seed-variant" and line.presag.per_mille == 0.2
    assert line.contact_wire.tension_N == 27000.0
    with pytest.raises(LineDefinitionError, match="neither a preset"):
        load_line(_write(tmp_path, '[line]\nextends = "seed-nope"\n', "b.toml"))


def test_variants_revalidate():
    line = load_line("seed-base")
    assert line.contact_wire_shape == "sagging"  # the default of every preset
    assert line.with_contact_wire_shape("straight").contact_wire_shape == "straight"
    with pytest.raises(LineDefinitionError, match="contact_wire_shape: expected one of"):
        line.with_contact_wire_shape("bent")
    assert line.with_presag(0.2).presag.per_mille == 0.2
    assert line.with_tensions(31000, 0).messenger_wire.tension_N == 20000.0
    with pytest.raises(LineDefinitionError, match="per_mille"):
        line.with_presag(50.0)

"""Vendor-style pantograph FMUs for the tests: a pythonfmu slave script built into an FMU, and
units added afterwards by rewriting its modelDescription.xml (pythonfmu declares none).

`build_vendor(folder, source, module)` -> the FMU built from the slave source (the module name
must be unique per test module: pythonfmu imports it); `rewrite(src, dest, with_units(...))`
-> a copy with a UnitDefinitions element and each variable's unit set.
"""

from __future__ import annotations

import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from orchestrator.build import fmus as fmu_build

VENDOR_UNITS = {"z_wire": "mm", "v_wire": "mm/s", "v_train": "km/h", "F_contact": "N",
                "z_head": "mm"}
BASE_UNITS = {"mm": {"m": "1", "factor": "0.001"}, "mm/s": {"m": "1", "s": "-1", "factor": "0.001"},
              "km/h": {"m": "1", "s": "-1", "factor": "0.2777777777777778"},
              "N": {"kg": "1", "m": "1", "s": "-2"}, "s": {"s": "1"}}


def build_vendor(folder: Path, source: str, module: str, **options) -> Path:
    """The FMU pythonfmu builds from the slave `source` saved as `module`.py in folder (options:
    FmuBuilder's, default canGetAndSetFMUstate and canSerializeFMUstate true)."""
    from pythonfmu.builder import FmuBuilder

    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{module}.py"
    script.write_text(textwrap.dedent(source))
    opts = {"needsExecutionTool": False, "canGetAndSetFMUstate": True,
            "canSerializeFMUstate": True, **options}
    with fmu_build.isolated_imports((module,)):
        FmuBuilder.build_FMU(script, dest=folder, **opts)
    return next(folder.glob("*.fmu"))


def rewrite(src: Path, dest: Path, edit) -> Path:
    """A copy of the FMU src whose modelDescription.xml root went through edit(root)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        root = ET.fromstring(zin.read("modelDescription.xml"))
        edit(root)
        zout.writestr("modelDescription.xml", ET.tostring(root, encoding="UTF-8",
                                                          xml_declaration=True))
        for item in zin.infolist():
            if item.filename != "modelDescription.xml" and not item.is_dir():
                zout.writestr(item.filename, zin.read(item.filename))
    return dest


def with_units(unit_of: dict[str, str], definitions: dict[str, dict] | None = None):
    """An edit that declares UnitDefinitions and sets each variable's Real unit."""
    definitions = BASE_UNITS if definitions is None else definitions

    def edit(root):
        for old in root.findall("UnitDefinitions"):
            root.remove(old)
        defs = ET.Element("UnitDefinitions")
        for name in sorted(set(unit_of.values())):
            node = ET.SubElement(defs, "Unit", name=name)
            if name in definitions:
                ET.SubElement(node, "BaseUnit", definitions[name])
        root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)
        for sv in root.find("ModelVariables"):
            if sv.get("name") in unit_of:
                sv.find("Real").set("unit", unit_of[sv.get("name")])
    return edit

"""An FMU's interface read from its model description, without instantiating it:
`read_interface(path) -> Interface` (FMI version, identifiers, co-simulation capabilities,
variables with units, unit definitions); `FmuReadError` for a path that is not a readable FMU.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import units
from .base import Variable

CAPABILITIES = (  # of FMI 2.0's CoSimulation element (fmpy's attribute names)
    "needsExecutionTool", "canHandleVariableCommunicationStepSize", "canInterpolateInputs",
    "maxOutputDerivativeOrder", "canRunAsynchronuously", "canBeInstantiatedOnlyOncePerProcess",
    "canNotUseMemoryManagementFunctions", "canGetAndSetFMUstate", "canSerializeFMUstate",
    "providesDirectionalDerivative")
CAPABILITIES_3 = (  # FMI 3.0's
    "needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess", "canGetAndSetFMUstate",
    "canSerializeFMUstate", "providesDirectionalDerivative", "providesAdjointDerivatives",
    "providesPerElementDependencies", "canHandleVariableCommunicationStepSize",
    "fixedInternalStepSize", "maxOutputDerivativeOrder",
    "recommendedIntermediateInputSmoothness", "providesIntermediateUpdate",
    "mightReturnEarlyFromDoStep", "canReturnEarlyAfterIntermediateUpdate", "hasEventMode",
    "providesEvaluateDiscreteStates")


class FmuReadError(Exception):
    """The path is not a readable FMU; the message says why."""


@dataclass(frozen=True)
class UnitDef:
    name: str
    exponents: dict  # {"kg": 1, "m": 1, "s": -2}: non-zero SI base exponents
    factor: float = 1.0
    offset: float = 0.0
    has_base: bool = False  # the UnitDefinition has a BaseUnit


@dataclass
class Interface:
    path: str
    fmi_version: str
    model_name: str
    guid: str | None
    description: str | None
    generation_tool: str | None
    model_identifiers: dict[str, str]  # {"coSimulation": id, "modelExchange": id}
    co_simulation: bool
    model_exchange: bool
    capabilities: dict[str, Any]  # of the CoSimulation element
    variables: list[Variable]
    unit_definitions: dict[str, UnitDef]
    warnings: list[str] = field(default_factory=list)

    def variable(self, name: str) -> Variable | None:
        for v in self.variables:
            if v.name == name:
                return v
        return None


def declared_version(path: Path) -> str:
    """The fmiVersion attribute of an FMU's (zip or folder) model description ("" if none);
    FmuReadError for one that cannot be parsed."""
    from xml.etree import ElementTree as ET

    try:
        if path.is_dir():
            root = ET.parse(path / "modelDescription.xml").getroot()
        else:
            with zipfile.ZipFile(path) as zf:
                root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError) as exc:
        raise FmuReadError(f"{path}: the model description cannot be read "
                           f"({type(exc).__name__}: {exc})") from None
    return (root.get("fmiVersion") or "").strip()


# ------------------------------------------------------------------------------------
def read_interface(path: str | Path) -> Interface:
    """The interface of the FMU at `path` from its model description (not instantiated)."""
    p = Path(path)
    if not p.exists():
        raise FmuReadError(f"{p}: no such file")
    if p.is_dir():
        if not (p / "modelDescription.xml").is_file():
            raise FmuReadError(f"{p}: a folder without modelDescription.xml, not an FMU")
    elif not zipfile.is_zipfile(p):
        raise FmuReadError(f"{p}: not an FMU (an FMU is a zip archive; this file is not one)")
    else:
        try:
            with zipfile.ZipFile(p) as zf:
                if "modelDescription.xml" not in zf.namelist():
                    raise FmuReadError(f"{p}: a zip archive without modelDescription.xml, "
                                       "not an FMU")
        except (OSError, zipfile.BadZipFile) as exc:
            raise FmuReadError(f"{p}: cannot read the archive: {exc}") from None
    version = declared_version(p)
    if not (version.startswith("2.") or version.startswith("3.") or version in ("2", "3")):
        raise FmuReadError(f"{p}: its model description says fmiVersion=\"{version}\"; only "
                           "FMI 2.0 and 3.0 co-simulation FMUs are read (an FMI 1.0 FMU, or an "
                           "exporter that wrote the wrong version: ask the vendor for FMI 2.0)")
    try:
        from fmpy import read_model_description
    except ImportError:
        raise FmuReadError("fmpy is not installed: pip install 'ocl-cosim[fmi]'") from None
    warnings: list[str] = []
    try:
        md = read_model_description(str(p))
    except Exception as first:  # schema violations: read leniently, report them
        try:
            md = read_model_description(str(p), validate=False)
        except Exception as exc:
            raise FmuReadError(f"{p}: the model description cannot be read: "
                               f"{type(exc).__name__}: {exc}") from None
        warnings.append(f"the model description does not validate: {first}")

    variables = []
    for v in md.modelVariables:
        unit = getattr(v, "unit", None)
        if unit is None and getattr(v, "declaredType", None) is not None:
            unit = getattr(v.declaredType, "unit", None)
        variables.append(Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                                  unit, v.description, v.start))
    unit_defs = {}
    for u in md.unitDefinitions or ():
        base = u.baseUnit
        if base is None:
            unit_defs[u.name] = UnitDef(u.name, {})
            continue
        exps = {b: int(getattr(base, b, 0) or 0) for b in units.BASE}
        unit_defs[u.name] = UnitDef(u.name, {b: e for b, e in exps.items() if e},
                                    float(base.factor if base.factor is not None else 1.0),
                                    float(base.offset if base.offset is not None else 0.0), True)
    identifiers = {}
    if md.coSimulation is not None:
        identifiers["coSimulation"] = md.coSimulation.modelIdentifier
    if md.modelExchange is not None:
        identifiers["modelExchange"] = md.modelExchange.modelIdentifier
    for extra in ("scheduledExecution",):
        node = getattr(md, extra, None)
        if node is not None:
            identifiers[extra] = node.modelIdentifier
    caps = {}
    if md.coSimulation is not None:
        for name in (CAPABILITIES_3 if str(md.fmiVersion).startswith("3") else CAPABILITIES):
            value = getattr(md.coSimulation, name, None)
            if value is not None:
                caps[name] = value
    return Interface(str(p), str(md.fmiVersion), md.modelName, md.guid, md.description,
                     md.generationTool, identifiers, md.coSimulation is not None,
                     md.modelExchange is not None, caps, variables, unit_defs, warnings)

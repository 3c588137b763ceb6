"""A scenario as an SSP 1.0 archive (System Structure and Parameterization) for other FMI tools
(`ocl-cosim export SCENARIO.toml --ssp OUT.ssp`, docs/fmus.md).

The archive holds `SystemStructure.ssd` and, under `resources/`, the FMUs (Catenary.fmu,
Train.fmu, Pantograph.fmu or the scenario's vendor FMUs) and one parameter set (`.ssv`) per
component. The system: Train -> Catenary (`pantograph_k.x`, `pantograph_k.speed`), Train ->
every pantograph (`speed`), Catenary -> pantograph k (`wire_height`, `wire_velocity`), pantograph
k -> Catenary (`pantograph_k.force`); with `coupling="predicted"` also the catenary's step
prediction into our pantographs (`wire_height_free`, `compliance_k` -> `wire_compliance`) and
their force rate into the catenary (`contact_force_rate` -> `force_rate`). Vendor FMUs are wired
through the scenario's map, each connection carrying the unit conversion as an
`ssc:LinearTransformation` (target = factor * source + offset; libcosim applies it); a role the
vendor serves with a parameter (the train speed, say) is a parameter value in its own unit.
The step size travels as the default experiment's OSP annotation libcosim reads
(`osp:FixedStepAlgorithm baseStepSize`, libcosim src/cosim/ssp/ssp_parser.cpp), the stop time as
the default experiment's `stopTime`.

What SSP cannot carry is refused (`ExportError`, every reason at once): uplift events (they act
on the pantographs' `uplift_change` input, which no component of the archive drives), speed
events with a pantograph that takes the speed as a parameter, more speed events than Train.fmu
has slots. What the archive leaves to the importing tool is listed in `Export.notes`: its own
master algorithm instead of `run.algorithm`, the static start (libcosim iterates the initial
values; vendor FMUs are not settled before t = 0 as `ocl-cosim run` does), `output.record`.

A line definition file travels inside the archive's Catenary.fmu (`resources/lines/`, with the
files it extends), and the `line` parameter names it relative to the FMU's resources.

Validated before it is written: the .ssd and .ssv files against the SSP 1.0 XSDs that fmpy ships
(`fmpy/ssp/schema`), and no absolute path anywhere (`check_archive`).

Call order: `export_ssp(scenario, fmus, out, nominal_height_m, coupling)` -> `Export` (raises
`ExportError`); `check_archive(path)` -> list of problems (empty: valid).
"""

from __future__ import annotations

import io
import os
import re
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Mapping
from xml.etree import ElementTree as ET

from ..master.schedule import schedule_of
from ..problems import InputProblem
from ..scenario.checks import support_count
from ..scenario.events import SpeedEvent, UpliftEvent
from ..slaves.interface import read_interface
from ..slaves.mapped import MappingError, check_mappings
from .parameters import fmu_catenary_parameters
from .systems import pantograph_fmus

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)
OSP_ANNOTATION = "com.opensimulationplatform"
SSD_NAME = "SystemStructure.ssd"
COUPLINGS = ("held", "predicted")
# every component's parameter set has this name: libcosim applies each component's first set,
# ecos the set named at init (`EcosSimulation.init(parameter_set="initialValues")`)
PARAMETER_SET = "initialValues"
LINES_DIR = "lines"  # inside the archive's Catenary.fmu: resources/lines/
_ABSOLUTE = re.compile(r"^(/|[A-Za-z]:[\\/]|\\\\|file:)")


class ExportError(InputProblem):
    """The scenario cannot be exported as an SSP archive; the message says why."""


@dataclass
class Export:
    path: Path
    components: list[str]
    connections: int
    stop_time_s: float
    step_s: float
    notes: list[str] = field(default_factory=list)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


@dataclass
class _Component:
    name: str
    fmu: Path  # the file to ship
    interface: Any
    parameters: dict = field(default_factory=dict)  # FMU name -> value (the FMU's unit)
    connectors: dict = field(default_factory=dict)  # FMU name -> kind

    @property
    def source(self) -> str:
        return f"resources/{self.name}.fmu"

    def connector(self, name: str, kind: str) -> None:
        v = self.interface.variable(name)
        if v is None:
            raise ExportError(f"{self.name} ({self.fmu.name}) has no variable {name!r}")
        self.connectors.setdefault(name, kind)


@dataclass(frozen=True)
class StaticStart:
    """`ocl-cosim run`'s static start (FmuSystem.static_start), carried as initial values."""

    nominal_height_m: float  # the catenary's nominal_contact_wire_height
    force_N: tuple[float, ...] | None = None  # per pantograph (None: vendor pantographs)
    wire_height_m: tuple[float, ...] | None = None


def export_ssp(scenario, fmus: Mapping[str, Path], out: str | os.PathLike,
               start: StaticStart | None = None, coupling: str = "held") -> Export:
    """Write the scenario as an SSP archive at `out` (replaced atomically). `fmus`: our
    Catenary, Pantograph and Train FMUs; `start`: the static start (the catenary's nominal
    height is our pantographs' working height, as `ocl-cosim run` gives them; the forces and
    wire heights are the initial values of the connected inputs, so that an importer's initial
    value propagation starts at the fixed point); `coupling`: "held" (the plain interface: any
    fixed-step master holds it over the step) or "predicted" (our pantographs also take the
    catenary's step prediction)."""
    if coupling not in COUPLINGS:
        raise ExportError(f"coupling: expected one of {', '.join(COUPLINGS)}, got {coupling!r}")
    out = Path(out)
    problems, notes = _refusals(scenario), []
    pans = pantograph_fmus(scenario, fmus)
    try:
        checks = check_mappings(pans)
    except MappingError as exc:
        problems += exc.problems
        checks = [None] * len(pans)
    if problems:
        raise ExportError("the scenario cannot be exported as SSP:\n  - "
                          + "\n  - ".join(problems))
    schedule = schedule_of(scenario)
    dt = scenario.time_step_s
    stop = (schedule.n_ticks - 1) * dt
    P = len(pans)
    speed_events = [e for e in scenario.events if isinstance(e, SpeedEvent)]

    cat = _Component("Catenary", Path(fmus["Catenary"]), read_interface(fmus["Catenary"]))
    train = _Component("Train", Path(fmus["Train"]), read_interface(fmus["Train"]))
    cat_params = fmu_catenary_parameters(scenario)
    line_files = _line_files(cat_params, cat.fmu)
    if line_files:
        cat_params["line"] = f"{LINES_DIR}/{next(iter(line_files))}"
    cat.parameters.update(cat_params)
    train.parameters.update({"start_x": scenario.start_m, "start_speed": scenario.speed_m_s,
                             "time_step": dt, "n_events": len(speed_events)})
    for j, e in enumerate(speed_events, start=1):
        train.parameters.update({f"event_{j}.time": e.time_s, f"event_{j}.speed": e.speed_m_s,
                                 f"event_{j}.ramp": e.ramp_s})
    for k, p in enumerate(scenario.pantographs, start=1):
        train.parameters[f"pantograph_{k}.offset"] = float(p["offset_m"])
    nominal_height_m = None if start is None else start.nominal_height_m
    x0 = schedule.positions([p["offset_m"] for p in scenario.pantographs])[0]
    for k in range(P):  # initial values of the inputs the Train drives (the same values)
        cat.parameters[f"pantograph_{k + 1}.x"] = float(x0[k])
        cat.parameters[f"pantograph_{k + 1}.speed"] = schedule.start_speed_m_s
        if start is not None and start.force_N is not None:
            # the catenary's statics under the run's start forces whatever the pantograph
            # reports in initialisation (a vendor FMU reports 0 N until its first step)
            cat.parameters[f"pantograph_{k + 1}.force"] = float(start.force_N[k])
            cat.parameters[f"pantograph_{k + 1}.start_force"] = float(start.force_N[k])

    components = [cat, train]
    connections = []  # (start component, connector, end component, connector, (factor, offset))

    def link(a, va, b, vb, transform=None):
        a.connector(va, "output")
        b.connector(vb, "input")
        connections.append((a.name, va, b.name, vb, transform))

    for k in range(1, P + 1):
        s = f"pantograph_{k}"
        link(train, f"{s}.x", cat, f"{s}.x")
        link(train, "speed", cat, f"{s}.speed")
    for k, (pan, check) in enumerate(zip(pans, checks), start=1):
        s = f"pantograph_{k}"
        comp = _Component(f"Pantograph_{k}", pan.fmu, read_interface(pan.fmu))
        components.append(comp)
        if check is None:  # ours
            params = dict(pan.parameters)
            if nominal_height_m is not None:
                params.setdefault("working_height", float(nominal_height_m))
            comp.parameters.update(params)
            comp.parameters["speed"] = schedule.start_speed_m_s
            if start is not None and start.wire_height_m is not None:
                comp.parameters["wire_height"] = float(start.wire_height_m[k - 1])
            link(cat, f"{s}.wire_height", comp, "wire_height")
            link(cat, f"{s}.wire_velocity", comp, "wire_velocity")
            link(train, "speed", comp, "speed")
            link(comp, "contact_force", cat, f"{s}.force")
            if coupling == "predicted":
                link(cat, f"{s}.wire_height_free", comp, "wire_height_free")
                link(cat, f"{s}.compliance_{k}", comp, "wire_compliance")
                link(comp, "contact_force_rate", cat, f"{s}.force_rate")
            continue
        names, conv = check.mapping, check.conversions
        comp.parameters.update(pan.parameters)  # the vendor's names and units

        def to_vendor(role):  # SI -> the vendor's unit: (role - offset) / scale
            scale, offset = conv.get(role, (1.0, 0.0))
            return None if (scale, offset) == (1.0, 0.0) else (1.0 / scale, 0.0 - offset / scale)

        def from_vendor(role):
            scale, offset = conv.get(role, (1.0, 0.0))
            return None if (scale, offset) == (1.0, 0.0) else (scale, offset)

        for role, source in (("wire_height", f"{s}.wire_height"),
                             ("wire_velocity", f"{s}.wire_velocity")):
            if role in names:
                link(cat, source, comp, names[role], to_vendor(role))
        if "speed" in names:
            variable = comp.interface.variable(names["speed"])
            if variable.causality == "parameter":
                scale, offset = conv.get("speed", (1.0, 0.0))
                comp.parameters[names["speed"]] = _tidy((scenario.speed_m_s - offset) / scale)
            else:
                link(train, "speed", comp, names["speed"], to_vendor("speed"))
        if "working_height" in names and nominal_height_m is not None:
            scale, offset = conv.get("working_height", (1.0, 0.0))
            comp.parameters.setdefault(names["working_height"],
                                       _tidy((float(nominal_height_m) - offset) / scale))
        link(comp, names["contact_force"], cat, f"{s}.force", from_vendor("contact_force"))
        notes.append(f"pantograph {k} ({pan.fmu.name}) is a vendor FMU: the catenary starts "
                     "under the force it settled to before t = 0 in ocl-cosim run "
                     "(pantograph_k.start_force), but the importing tool hands the catenary "
                     "what the FMU reports in initialisation for the first step")
    for comp in components:
        for name in comp.parameters:
            v = comp.interface.variable(name)
            if v is None:
                raise ExportError(f"{comp.name} ({comp.fmu.name}) has no parameter {name!r}")
            comp.connectors.setdefault(name, "parameter" if v.causality == "parameter"
                                       else v.causality)
    if scenario.algorithm not in ("auto", "jacobi"):
        notes.append(f"run.algorithm = {scenario.algorithm!r} is not carried: the importing "
                     "tool runs its own master (libcosim: fixed-step, inputs held)")
    if scenario.record:
        notes.append("output.record is not carried: the importing tool records what it is "
                     "asked to")

    ssd = _ssd(scenario, components, connections, stop, dt)
    files = {SSD_NAME: ssd}
    for comp in components:
        files[f"resources/{comp.name}.ssv"] = _ssv(comp)
    problems = _schema_problems(files)
    if problems:  # our writer's fault, not the user's
        raise RuntimeError("the SSP files do not validate against the SSP 1.0 schema:\n  - "
                           + "\n  - ".join(problems))
    _write(out, files, components, line_files)
    problems = check_archive(out)
    if problems:
        out.unlink(missing_ok=True)
        raise RuntimeError(f"{out}: the archive written is not valid:\n  - "
                           + "\n  - ".join(problems))
    return Export(out, [c.name for c in components], len(connections), stop, dt, notes)


def _tidy(value: float) -> float:
    """A converted value without the last bit of rounding noise (300 km/h, not 299.99999...)."""
    return float(f"{value:.15g}")


def _refusals(scenario) -> list[str]:
    problems = []
    uplift = [e for e in scenario.events if isinstance(e, UpliftEvent)]
    if uplift:
        times = ", ".join(f"{e.time_s:g} s" for e in uplift)
        problems.append(f"uplift events (at {times}): SSP 1.0 has no events, and no component "
                        "of the archive drives the pantographs' uplift_change input; export the "
                        "scenario without them (or drive uplift_change from the importing "
                        "tool's own scripting)")
    speed = [e for e in scenario.events if isinstance(e, SpeedEvent)]
    if speed:
        for k, p in enumerate(scenario.pantographs, start=1):
            if "fmu" in p and "speed" in p.get("map", {}):
                try:
                    v = read_interface(p["fmu"]).variable(p["map"]["speed"])
                except Exception:  # reported by check_mappings
                    continue
                if v is not None and v.causality == "parameter":
                    problems.append(f"speed events: pantograph {k} ({Path(p['fmu']).name}) "
                                    f"takes the train speed as a parameter "
                                    f"({p['map']['speed']}), set once before the run; it "
                                    "cannot follow the scenario's speed changes")
    return problems


def _line_files(cat_params: dict, catenary_fmu: Path) -> dict[str, bytes]:
    """{name: bytes} of a line definition file and the files it extends (the first is the
    scenario's), or {} for a preset. Preset names are the presets the Catenary.fmu ships."""
    line = str(cat_params["line"])
    with zipfile.ZipFile(catenary_fmu) as zf:
        presets = {PurePosixPath(n).stem for n in zf.namelist()
                   if re.match(r"resources/[^/]+/presets/[^/]+\.toml$", n)}
    if line in presets:
        return {}
    files: dict[str, bytes] = {}
    path = Path(line)
    while True:
        data = path.read_bytes()
        name = path.name
        if name in files:
            raise ExportError(f"line file {line}: two files of its extends chain are named "
                              f"{name!r}; rename one")
        files[name] = data
        try:
            base = tomllib.loads(data.decode("utf-8")).get("line", {}).get("extends")
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ExportError(f"line file {path}: not valid TOML ({exc})") from None
        if base is None or base in presets:
            return files
        nxt = path.parent / base
        if PurePosixPath(base).name != base or not nxt.is_file():
            raise ExportError(f"line file {path}: line.extends = {base!r} must be a preset or a "
                              "file beside it to travel inside the archive")
        path = nxt


def _ssd(scenario, components, connections, stop: float, dt: float) -> bytes:
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": scenario.name,
                       "generationTool": "ocl-cosim export"})
    system = ET.SubElement(root, _q("ssd", "System"),
                           {"name": scenario.name,
                            "description": "catenary, train and pantographs (ocl-cosim)"})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in components:
        node = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": comp.name, "source": comp.source,
                              "type": "application/x-fmu-sharedlibrary"})
        conns = ET.SubElement(node, _q("ssd", "Connectors"))
        for name, kind in comp.connectors.items():
            c = ET.SubElement(conns, _q("ssd", "Connector"), {"name": name, "kind": kind})
            ET.SubElement(c, _q("ssc", comp.interface.variable(name).type))
        if comp.parameters:
            bindings = ET.SubElement(node, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"),
                          {"source": f"resources/{comp.name}.ssv"})
    links = ET.SubElement(system, _q("ssd", "Connections"))
    for a, va, b, vb, transform in connections:
        c = ET.SubElement(links, _q("ssd", "Connection"),
                          {"startElement": a, "startConnector": va, "endElement": b,
                           "endConnector": vb})
        if transform is not None:
            ET.SubElement(c, _q("ssc", "LinearTransformation"),
                          {"factor": repr(float(transform[0])),
                           "offset": repr(float(transform[1]))})
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": repr(float(stop))})
    notes = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(dt))})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _ssv(comp) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for name, value in comp.parameters.items():
        v = comp.interface.variable(name)
        kind = v.type if v.type in ("Real", "Integer", "Boolean", "String") else "Real"
        value = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[kind](value)
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
        attrs = {"value": _fmt(value)}
        if kind == "Real" and v.unit:
            attrs["unit"] = v.unit  # the FMU's own unit, for the reader (defined below)
        ET.SubElement(p, _q("ssv", kind), attrs)
    units = sorted({comp.interface.variable(n).unit for n in comp.parameters
                    if comp.interface.variable(n).type == "Real"
                    and comp.interface.variable(n).unit})
    if units:
        unit_defs = ET.SubElement(root, _q("ssv", "Units"))
        for unit in units:
            u = ET.SubElement(unit_defs, _q("ssc", "Unit"), {"name": unit})
            ET.SubElement(u, _q("ssc", "BaseUnit"), _base_unit(comp.interface, unit))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _base_unit(interface, unit: str) -> dict:
    from ..slaves import units as known

    d = interface.unit_definitions.get(unit)
    if d is not None and d.has_base:
        exps, factor, offset = d.exponents, d.factor, d.offset
    else:
        try:
            b = known.base_unit(unit)
        except (KeyError, ValueError):
            return {}
        factor, offset = float(b.get("factor", 1.0)), float(b.get("offset", 0.0))
        exps = {k: v for k, v in b.items() if k not in ("factor", "offset")}
    attrs = {k: str(int(v)) for k, v in exps.items() if v}
    if factor != 1.0:
        attrs["factor"] = repr(float(factor))
    if offset != 0.0:
        attrs["offset"] = repr(float(offset))
    return attrs


# -- validation ---------------------------------------------------------------------------------
def _schema_problems(files: Mapping[str, bytes]) -> list[str]:
    """The .ssd and .ssv files against the SSP 1.0 XSDs fmpy ships."""
    try:
        import fmpy
        from lxml import etree
    except ImportError:
        return []  # fmpy (with lxml) is a dependency: not reached in practice
    folder = Path(fmpy.__file__).parent / "ssp" / "schema"
    schemas = {".ssd": "SystemStructureDescription.xsd",
               ".ssv": "SystemStructureParameterValues.xsd"}
    problems = []
    for name, data in files.items():
        xsd = schemas.get(PurePosixPath(name).suffix)
        if xsd is None:
            continue
        schema = etree.XMLSchema(file=str(folder / xsd))
        doc = etree.parse(io.BytesIO(data))
        if not schema.validate(doc):
            problems += [f"{name}:{e.line}: {e.message}" for e in schema.error_log]
    return problems


def check_archive(path: str | os.PathLike) -> list[str]:
    """An archive's problems: schema (.ssd, .ssv), every component source and parameter set
    inside the archive by a relative path, no absolute path in any attribute."""
    problems = []
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"{path}: not a readable zip archive ({exc})"]
    with zf:
        names = set(zf.namelist())
        if SSD_NAME not in names:
            return [f"{path}: no {SSD_NAME}"]
        xml = {n: zf.read(n) for n in names if n.endswith((".ssd", ".ssv"))}
        problems += _schema_problems(xml)
        for n, data in xml.items():
            for node in ET.fromstring(data).iter():
                for key, value in node.attrib.items():
                    if _ABSOLUTE.match(value):
                        problems.append(f"{n}: <{node.tag.split('}')[-1]} {key}={value!r}>: "
                                        "an absolute path")
        ssd = ET.fromstring(xml[SSD_NAME])
        for comp in ssd.iter(_q("ssd", "Component")):
            if comp.get("source") not in names:
                problems.append(f"component {comp.get('name')}: source {comp.get('source')!r} "
                                "is not in the archive")
        for binding in ssd.iter(_q("ssd", "ParameterBinding")):
            if binding.get("source") is not None and binding.get("source") not in names:
                problems.append(f"parameter binding {binding.get('source')!r} is not in the "
                                "archive")
    return problems


# -- writing ------------------------------------------------------------------------------------
def _write(out: Path, files: Mapping[str, bytes], components, line_files) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, data in files.items():
                zf.writestr(name, data)
            for comp in components:
                if comp.name == "Catenary" and line_files:
                    zf.writestr(comp.source, _with_lines(comp.fmu, line_files))
                else:
                    zf.write(comp.fmu, comp.source)
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)


def _with_lines(fmu: Path, line_files: Mapping[str, bytes]) -> bytes:
    """The Catenary.fmu with the line files under resources/lines/."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        for name, data in line_files.items():
            zout.writestr(f"resources/{LINES_DIR}/{name}", data)
    return buffer.getvalue()


# -- the export job -----------------------------------------------------------------------------
def static_start(scenario, fmus: Mapping[str, Path]) -> StaticStart:
    """`ocl-cosim run`'s static start of the scenario (`FmuSystem.static_start`: the FMUs
    through fmpy in initialisation mode, form-finding and the fixed point; vendor pantographs
    settled before t = 0 against the catenary's statics), and the catenary's nominal height."""
    from ..slaves.base import SlaveError
    from .systems import fmu_system

    system, _ = fmu_system(scenario, fmus)
    try:
        schedule = schedule_of(scenario)
        x0 = schedule.positions([p["offset_m"] for p in scenario.pantographs])[0]
        tick = system.static_start(x0, schedule.start_speed_m_s, scenario.time_step_s)
        height = system.cat.get_real(["nominal_contact_wire_height"])[0]
    except SlaveError as exc:
        raise ExportError(f"the FMUs refuse the scenario: {exc}") from None
    finally:
        system.close()
    return StaticStart(float(height), tuple(map(float, tick.contact_force_N)),
                       tuple(map(float, tick.wire_height_m)))


def export_scenario(scenario, fmu_folder: Path, out: Path, coupling: str = "held",
                    say=lambda message: None) -> Export:
    """The whole export: our FMUs (Catenary, Pantograph, Train) in fmu_folder, built first when
    missing or stale, the catenary's nominal height, then `export_ssp`."""
    from .fmus import prepare_fmus

    n_events = sum(isinstance(e, SpeedEvent) for e in scenario.events)
    out = Path(out)
    if out.is_dir():
        raise ExportError(f"--ssp {out}: a folder; expected the archive's file name")
    try:  # before any work: the archive's folder can be written
        out.parent.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out.parent).close()
    except OSError as exc:
        raise ExportError(f"--ssp {out}: cannot write there ({exc.strerror or exc})") from None
    problems = _refusals(scenario)
    if problems:  # before any build
        raise ExportError("the scenario cannot be exported as SSP:\n  - "
                          + "\n  - ".join(problems))
    fmus = prepare_fmus(Path(fmu_folder), len(scenario.pantographs), say=say,
                        models=("Catenary", "Pantograph", "Train"), n_speed_events=n_events,
                        n_supports=support_count(scenario))
    return export_ssp(scenario, fmus, out, start=static_start(scenario, fmus),
                      coupling=coupling)

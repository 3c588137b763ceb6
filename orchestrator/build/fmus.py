"""Building Catenary.fmu, Pantograph.fmu and Train.fmu (`ocl-cosim build-fmus`).

What this module owns: bundling each model package with its slave script, building the FMU with
pythonfmu's FmuBuilder (no external tool, state get/set and serialisation), post-processing the
model description (units, descriptions, model structure) and the build record that tells a stale
FMU from a current one. It never imports the model packages: their folders are found with
`importlib.util.find_spec`, which does not execute them, and pythonfmu imports only the bundled
copies (under unique names: FMI_NOTES.md) while it builds.

Each FMU's resources hold the slave script (`ocl_catenary_slave.py` / `ocl_pantograph_slave.py`),
the model package copied as `ocl_catenary_core` / `ocl_pantograph_core` (without its slave and
command-line modules; presets included), the slave kit (`slave_kit.py`, the FMI plumbing both
slaves share) copied as `ocl_catenary_kit.py` / `ocl_pantograph_kit.py`, and `ocl_build.json`:
the counts fixed at build time and a SHA-256 of every bundled source file (the kit's included),
of this module and of pythonfmu's version.

Train.fmu wraps no model package: its slave script is `build/ocl_train_slave.py` (never imported
here), and it carries the kit as `ocl_train_kit.py` and the orchestrator's own train kinematics,
`master/kinematics.py` (numpy only, importing nothing of ours), copied verbatim as
`ocl_train_kinematics.py`: the FMU and the orchestrator's schedule run one implementation, and
its hash in the build record makes Train.fmu stale when it changes. Its counts are the pantograph
slots K and the speed-event slots E.

Call order: `build_fmus(out_dir, slots, supports, events=4, models=None)` -> {model: path}
(every model in SPECS unless `models` names some);
`fmu_is_stale(path)` at any time (True when the FMU must be rebuilt). The command is
`cli/build.py`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import re
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from .. import __version__
from ..slaves import units

log = logging.getLogger(__name__)

BUILD_RECORD = "ocl_build.json"
RECORD_ARCNAME = f"resources/{BUILD_RECORD}"
SOURCE_SUFFIXES = (".py", ".toml")
KIT_SOURCE = Path(__file__).with_name("slave_kit.py")  # copied into every FMU, never imported
KIT_RECORD_NAME = "orchestrator/build/slave_kit.py"  # its key in the build record's sources
KINEMATICS_SOURCE = Path(__file__).parents[1] / "master" / "kinematics.py"  # copied into Train
TRAIN_SLAVE = Path(__file__).with_name("ocl_train_slave.py")  # Train.fmu's slave, never imported

class FmuBuildError(RuntimeError):
    """An FMU could not be built; the message says which and why."""


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its model identifier, the package it wraps and how that package is bundled."""

    model: str  # modelIdentifier and file stem
    package: str | None  # the model package in this project (located, never imported); None:
    #                     no model package (Train: its slave and modules are the orchestrator's)
    bundle: str | None  # the unique name of its copy inside the FMU
    kit: str  # the unique name of the slave kit's copy inside the FMU
    slave: str  # the slave script, a file of the package (or `slave_path`)
    exclude: tuple[str, ...] = ()  # modules of the package left out of the copy
    counts: tuple[str, ...] = ()  # counts fixed at build time ("slots", "supports", "events")
    slave_path: Path | None = None  # the slave script when there is no package
    modules: tuple[tuple[str, Path, str], ...] = ()  # (name in the FMU, file, record key):
    #                                                  modules copied verbatim beside the slave


SPECS = {
    "Catenary": FmuSpec("Catenary", "catenary_fmu", "ocl_catenary_core", "ocl_catenary_kit",
                        "ocl_catenary_slave.py", exclude=("statics_cli.py",),
                        counts=("slots", "supports")),
    "Pantograph": FmuSpec("Pantograph", "pantograph_fmu", "ocl_pantograph_core",
                          "ocl_pantograph_kit", "ocl_pantograph_slave.py"),
    "Train": FmuSpec("Train", None, None, "ocl_train_kit", "ocl_train_slave.py",
                     counts=("slots", "events"), slave_path=TRAIN_SLAVE,
                     modules=(("ocl_train_kinematics", KINEMATICS_SOURCE,
                               "orchestrator/master/kinematics.py"),)),
}
DEFAULT_MODELS = ("Catenary", "Pantograph", "Train")
DEFAULT_EVENTS = 4  # speed-event slots of Train.fmu
DEFAULT_SUPPORTS = 32  # support channels of Catenary.fmu (more when a run's line has more)


# -- public interface ---------------------------------------------------------------------------
def build_fmus(out_dir: str | os.PathLike, slots: int = 2, supports: int = DEFAULT_SUPPORTS,
               events: int = DEFAULT_EVENTS, models=None) -> dict[str, Path]:
    """Build Catenary.fmu (`slots` pantograph slots, `supports` support channels),
    Pantograph.fmu and Train.fmu (`slots` pantographs, `events` speed-event slots) into
    out_dir, or only the `models` named; returns {model identifier: path}. Each file is
    replaced atomically, so a reader never sees half an FMU."""
    for name, value in (("slots", slots), ("supports", supports), ("events", events)):
        low = 0 if name == "events" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise FmuBuildError(f"{name}: expected an integer >= {low}, got {value!r}")
    wanted = DEFAULT_MODELS if models is None else tuple(models)
    unknown = [m for m in wanted if m not in SPECS]
    if unknown:
        raise FmuBuildError(f"no FMU model {', '.join(unknown)} (expected {', '.join(SPECS)})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    counts = {"slots": slots, "supports": supports, "events": events}
    return {model: _build(SPECS[model], out, counts) for model in wanted}


def fmu_is_stale(path: str | os.PathLike, *, min_slots: int | None = None,
                 min_supports: int | None = None, min_events: int | None = None) -> bool:
    """True when the FMU at `path` is missing, was not built by this module, or differs from
    what `build_fmus` would build now: a bundled source file, this builder or pythonfmu changed.
    With min_slots / min_supports / min_events, also when the FMU has fewer slots / support
    channels / speed-event slots (each checked where the model has that count)."""
    record = read_build_record(path)
    if record is None or record.get("model") not in SPECS:
        return True
    spec = SPECS[record["model"]]
    try:
        current = _record(spec, {c: record.get(c) for c in spec.counts})
    except FmuBuildError as exc:
        log.warning("cannot tell whether %s is current: %s", path, exc)
        return True
    if current["digest"] != record.get("digest"):
        return True
    for count, least in (("slots", min_slots), ("supports", min_supports),
                         ("events", min_events)):
        if count in spec.counts and least is not None and record[count] < least:
            return True
    return False


def read_build_record(path: str | os.PathLike) -> dict | None:
    """The build record inside an FMU built here ({"model", "slots", "supports", "sources",
    ...}), or None when there is none or the file is not a readable FMU."""
    try:
        with zipfile.ZipFile(path) as zf:
            return json.loads(zf.read(RECORD_ARCNAME))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


# -- sources and the build record ---------------------------------------------------------------
def source_dir(package: str) -> Path:
    """The folder of a model package, found without importing it."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise FmuBuildError(f"package {package!r} not found: install ocl-cosim "
                            "(pip install -e .) or run from the project folder")
    return Path(next(iter(spec.submodule_search_locations)))


def _bundled_files(spec: FmuSpec) -> dict[str, Path]:
    """{path relative to the package folder: file} of what goes into the core copy."""
    root = source_dir(spec.package)
    files = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if (path.is_file() and path.suffix in SOURCE_SUFFIXES and "__pycache__" not in rel.parts
                and rel.as_posix() not in (spec.slave, *spec.exclude)):
            files[rel.as_posix()] = path
    if "__init__.py" not in files:
        raise FmuBuildError(f"{root}: no __init__.py, not a model package")
    return files


def _slave_path(spec: FmuSpec) -> Path:
    return spec.slave_path if spec.package is None else source_dir(spec.package) / spec.slave


def _record(spec: FmuSpec, counts: dict) -> dict:
    sources = {}
    if spec.package is not None:
        sources = {f"{spec.package}/{rel}": _sha256(path.read_bytes())
                   for rel, path in _bundled_files(spec).items()}
    slave = _slave_path(spec)
    if not slave.is_file():
        raise FmuBuildError(f"{slave}: the slave script is missing")
    slave_key = (f"{spec.package}/{spec.slave}" if spec.package is not None
                 else f"orchestrator/build/{spec.slave}")
    sources[slave_key] = _sha256(slave.read_bytes())
    sources[KIT_RECORD_NAME] = _sha256(_kit_source())
    for _, path, key in spec.modules:
        sources[key] = _sha256(_read_source(path))
    record = {"model": spec.model, "bundle": spec.bundle, "kit": spec.kit, "sources": sources,
              "builder": _sha256(Path(__file__).read_bytes() + Path(units.__file__).read_bytes()),
              "pythonfmu": _pythonfmu_version()}
    record.update({c: counts.get(c) for c in spec.counts})
    record["digest"] = _sha256(json.dumps(record, sort_keys=True).encode())
    record["ocl_cosim"] = __version__
    return record


def _kit_source() -> bytes:
    return _read_source(KIT_SOURCE)


def _read_source(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise FmuBuildError(f"{path}: a source of the FMU cannot be read ({exc})") from None


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _pythonfmu_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("pythonfmu")
    except PackageNotFoundError:
        return "not installed"


# -- building -----------------------------------------------------------------------------------
def _build(spec: FmuSpec, out: Path, counts: dict) -> Path:
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError:
        raise FmuBuildError("pythonfmu is not installed: pip install 'ocl-cosim[fmi]'") from None
    record = _record(spec, counts)
    target = out / f"{spec.model}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"ocl-build-{spec.model}-") as tmp:
        stage = Path(tmp) / "stage"
        _stage(spec, stage, record)
        built = Path(tmp) / f"{spec.model}.fmu"
        names = (Path(spec.slave).stem, spec.kit, *(m for m, _, _ in spec.modules),
                 *((spec.bundle,) if spec.bundle else ()))
        files = ([stage / spec.bundle] if spec.bundle else []) + [
            stage / f"{spec.kit}.py", *(stage / f"{m}.py" for m, _, _ in spec.modules),
            stage / BUILD_RECORD]
        with isolated_imports(names):
            try:
                FmuBuilder.build_FMU(stage / spec.slave, dest=built, project_files=files,
                                     needsExecutionTool=False, canGetAndSetFMUstate=True,
                                     canSerializeFMUstate=True)
            except Exception as exc:
                raise FmuBuildError(f"{spec.model}.fmu: pythonfmu could not build it: "
                                    f"{type(exc).__name__}: {exc}") from exc
        partial = out / f".{spec.model}.fmu.{os.getpid()}.part"
        try:
            _post_process(built, partial, record)
            _validate(partial, spec)
            os.replace(partial, target)
        finally:
            partial.unlink(missing_ok=True)
    log.info("built %s", target)
    return target


def _stage(spec: FmuSpec, stage: Path, record: dict) -> None:
    """The files pythonfmu puts under resources/: slave script, core copy, kit copy (the file
    as it is, under the FMU's kit name), build record."""
    stage.mkdir(parents=True, exist_ok=True)
    if spec.package is not None:
        bundle = stage / spec.bundle
        for rel, path in _bundled_files(spec).items():
            dest = bundle / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            if path.suffix == ".py":
                dest.write_text(_rename_package(path, spec), encoding="utf-8")
            else:
                dest.write_bytes(path.read_bytes())
    (stage / spec.slave).write_bytes(_slave_path(spec).read_bytes())
    (stage / f"{spec.kit}.py").write_bytes(_kit_source())
    for name, path, _ in spec.modules:
        (stage / f"{name}.py").write_bytes(_read_source(path))
    (stage / BUILD_RECORD).write_text(json.dumps(record, indent=1, sort_keys=True))


def _rename_package(path: Path, spec: FmuSpec) -> str:
    """A module's text for the copy: `resources.files("<package>")` becomes
    `resources.files(__package__)`; any other reference to the package by name cannot work
    under the bundled name and fails the build."""
    text = path.read_text(encoding="utf-8")
    for quote in "\"'":
        text = text.replace(f"resources.files({quote}{spec.package}{quote})",
                            "resources.files(__package__)")
    pattern = re.compile(rf"^\s*(from|import)\s+{spec.package}\b|[\"']{spec.package}[\"']",
                         re.MULTILINE)
    hit = pattern.search(text)
    if hit:
        line = text.count("\n", 0, hit.start()) + 1
        raise FmuBuildError(f"{path}:{line}: refers to its package by name ({spec.package!r}); "
                            f"the copy bundled as {spec.bundle!r} cannot: use a relative import "
                            "or __package__")
    return text


@contextmanager
def isolated_imports(names: tuple[str, ...]):
    """pythonfmu imports the staged modules while it builds and leaves them (and its sys.path
    entries) behind; a later instance of the FMU in this process would then run a copy whose
    folder has been deleted. Forget them before and after."""
    saved = list(sys.path)
    _forget(names)
    try:
        yield
    finally:
        sys.path[:] = saved
        _forget(names)


def _forget(names: tuple[str, ...]) -> None:
    for name in [n for n in sys.modules if n in names or n.split(".")[0] in names]:
        del sys.modules[name]


# -- the model description ----------------------------------------------------------------------
def _post_process(built: Path, dest: Path, record: dict) -> None:
    """Copy the FMU with its model description completed (see `complete_model_description`)."""
    with zipfile.ZipFile(built) as zin:
        root = ET.fromstring(zin.read("modelDescription.xml"))
        complete_model_description(root, record)
        tree = ET.ElementTree(root)
        ET.indent(tree)
        with zipfile.ZipFile(dest, "w", compression=zipfile.ZIP_DEFLATED) as zout:
            buffer = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            zout.writestr("modelDescription.xml", buffer)
            for item in zin.infolist():
                if item.filename != "modelDescription.xml" and not item.is_dir():
                    zout.writestr(item.filename, zin.read(item.filename))


def complete_model_description(root: ET.Element, record: dict) -> None:
    """What pythonfmu leaves out: UnitDefinitions for every unit used, the model structure
    (Outputs without direct feedthrough, InitialUnknowns), the version; and the checks that
    every variable has a description and every Real a unit."""
    root.set("version", __version__)
    root.set("generationTool", f"ocl-cosim fmu_build (PythonFMU {record['pythonfmu']})")
    variables = root.find("ModelVariables")
    problems, used = [], set()
    for sv in variables:
        name = sv.get("name")
        if not (sv.get("description") or "").strip():
            problems.append(f"{name}: no description")
        real = sv.find("Real")
        if real is not None:
            unit = real.get("unit")
            if unit is None:
                problems.append(f"{name}: no unit")
            elif unit not in units.UNITS:
                problems.append(f"{name}: unit {unit!r} is not in slaves/units.py")
            else:
                used.add(unit)
    if root.find("DefaultExperiment") is None:
        problems.append("no DefaultExperiment")
    if problems:
        raise FmuBuildError(f"{root.get('modelName')}: incomplete model description: "
                            + "; ".join(problems))
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    definitions = ET.Element("UnitDefinitions")
    for unit in sorted(used):
        node = ET.SubElement(definitions, "Unit", name=unit)
        ET.SubElement(node, "BaseUnit", {k: (f"{v:.16g}" if k == "factor" else str(v))
                                         for k, v in units.base_unit(unit).items()})
    position = list(root).index(root.find("CoSimulation")) + 1
    root.insert(position, definitions)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index, sv in enumerate(variables, start=1):
        causality = sv.get("causality", "local")
        if causality == "output":
            # outputs change only in do_step: no direct feedthrough from the inputs
            ET.SubElement(outputs, "Unknown", index=str(index), dependencies="")
        if (causality == "output" and sv.get("initial", "calculated") != "exact") \
                or causality == "calculatedParameter":
            ET.SubElement(initial, "Unknown", index=str(index))  # depends on all knowns
    for node in (outputs, initial):
        if not len(node):
            structure.remove(node)


def _validate(path: Path, spec: FmuSpec) -> None:
    """fmpy's model-description checks (schema, structure, start values, units) must pass."""
    try:
        from fmpy.validation import validate_fmu
    except ImportError:
        log.warning("fmpy is not installed: %s.fmu not validated", spec.model)
        return
    problems = validate_fmu(str(path))
    if problems:
        raise FmuBuildError(f"{spec.model}.fmu does not validate: " + "; ".join(problems))

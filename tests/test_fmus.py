"""Catenary.fmu and Pantograph.fmu: standard-clean, runnable alone and in another FMI tool, state
that really restores the model, clear errors for bad parameters, staleness of the build.

The FMUs are built once per session into a temporary folder (`fmus` fixture); runs are short.
"""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import subprocess
import sys
import types
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402

from orchestrator.slaves.base import free_instance  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.validation import validate_fmu  # noqa: E402

from orchestrator.build import fmus as fmu_build  # noqa: E402

MODELS = ("Catenary", "Pantograph", "Train")
SPEED = 300 / 3.6  # m/s
H = 1e-3  # s, the macro step of the coupled runs (the FMUs' default time_step)
# FMI 2.0 status codes (fmi2Status)
ERROR, FATAL = 3, 4


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return fmu_build.build_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def unzipped(fmus, tmp_path_factory):
    """One extraction per FMU for the in-process instances of the whole session."""
    return {m: extract(str(p), unzipdir=str(tmp_path_factory.mktemp(m))) for m, p in fmus.items()}


class Instance:
    """An FMU2Slave with its variables by name and the log messages it sent."""

    def __init__(self, path: Path, unzipdir: str, name: str = "instance"):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # kept alive as long as the instance
        self.fmu.instantiate(callbacks=cb, loggingOn=True)

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def set(self, **values):
        for name, value in values.items():
            name = name.replace("__", ".")
            vr, kind = [self.vr[name]], self.types[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
             "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[kind](vr, [value])

    def real(self, *names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def start(self, **values):
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self):
        self.fmu.terminate()
        free_instance(self.fmu)


# -- the build ----------------------------------------------------------------------------------
def test_build_record_and_bundle(fmus):
    record = fmu_build.read_build_record(fmus["Catenary"])
    assert (record["model"], record["slots"], record["supports"]) == ("Catenary", 2, 32)
    assert {"catenary_fmu/core.py", "catenary_fmu/ocl_catenary_slave.py",
            "catenary_fmu/presets/en50318-2002.toml"} <= set(record["sources"])
    assert "catenary_fmu/statics_cli.py" not in record["sources"]
    for model, core, host in (("Catenary", "ocl_catenary_core", "catenary_fmu"),
                              ("Pantograph", "ocl_pantograph_core", "pantograph_fmu")):
        with zipfile.ZipFile(fmus[model]) as zf:
            names = zf.namelist()
            assert f"resources/{core}/__init__.py" in names
            assert not any(n.endswith(("statics_cli.py", "_slave.py")) and f"/{core}/" in n
                           for n in names)
            for name in names:  # nothing bundled may reach the host's package by name
                if name.startswith("resources/") and name.endswith(".py"):
                    text = zf.read(name).decode()
                    assert not re.search(rf"^\s*(from|import)\s+{host}\b|[\"']{host}[\"']",
                                         text, re.MULTILINE), name
    with zipfile.ZipFile(fmus["Catenary"]) as zf:
        assert "resources/ocl_catenary_core/presets/en50318-2002.toml" in zf.namelist()
    with zipfile.ZipFile(fmus["Pantograph"]) as zf:
        assert "resources/ocl_pantograph_core/presets.toml" in zf.namelist()


def test_staleness(fmus, tmp_path, monkeypatch):
    cat = fmus["Catenary"]
    assert not fmu_build.fmu_is_stale(cat)
    assert not fmu_build.fmu_is_stale(cat, min_slots=2, min_supports=32)
    assert fmu_build.fmu_is_stale(cat, min_slots=3)
    assert fmu_build.fmu_is_stale(cat, min_supports=40)
    assert fmu_build.fmu_is_stale(tmp_path / "missing.fmu")
    copy = tmp_path / "catenary_fmu"
    shutil.copytree(fmu_build.source_dir("catenary_fmu"), copy,
                    ignore=shutil.ignore_patterns("__pycache__"))
    real = fmu_build.source_dir
    monkeypatch.setattr(fmu_build, "source_dir",
                        lambda package: copy if package == "catenary_fmu" else real(package))
    assert not fmu_build.fmu_is_stale(cat)  # the same sources, elsewhere
    preset = copy / "presets" / "en50318-2002.toml"
    preset.write_text(preset.read_text() + "\n# edited\n")
    assert fmu_build.fmu_is_stale(cat)
    assert not fmu_build.fmu_is_stale(fmus["Pantograph"])


@pytest.mark.parametrize("model", MODELS)
def test_the_slave_kit_is_in_each_fmu_under_its_own_name(fmus, model):
    """One kit source, copied verbatim into every FMU under a name of that FMU's own (two FMUs in
    one process must not share the module); the slave script keeps only its model's parts."""
    spec = fmu_build.SPECS[model]
    kit = fmu_build.KIT_SOURCE.read_bytes()
    record = fmu_build.read_build_record(fmus[model])
    assert record["kit"] == spec.kit == f"ocl_{model.lower()}_kit"
    assert record["sources"][fmu_build.KIT_RECORD_NAME] == hashlib.sha256(kit).hexdigest()
    with zipfile.ZipFile(fmus[model]) as zf:
        assert zf.read(f"resources/{spec.kit}.py") == kit
        assert not [n for n in zf.namelist() if "slave_kit" in n]
        script = zf.read(f"resources/{spec.slave}").decode()
    assert f'KIT = "{spec.kit}"' in script
    for plumbing in ("def fmi_entry", "def _fmu_state_from_bytes", "def bundled_core",
                     "class Real"):
        assert plumbing not in script
    assert len(script.splitlines()) < 400
    assert len({s.kit for s in fmu_build.SPECS.values()}) == len(fmu_build.SPECS)


def test_a_changed_slave_kit_makes_every_fmu_stale(fmus, tmp_path, monkeypatch):
    copy = tmp_path / "slave_kit.py"
    copy.write_bytes(fmu_build.KIT_SOURCE.read_bytes())
    monkeypatch.setattr(fmu_build, "KIT_SOURCE", copy)
    assert not any(fmu_build.fmu_is_stale(path) for path in fmus.values())  # same text
    copy.write_text(copy.read_text() + "\n# edited\n")
    assert all(fmu_build.fmu_is_stale(path) for path in fmus.values())
    copy.unlink()  # an unreadable kit: stale (with a warning), not an exception
    assert all(fmu_build.fmu_is_stale(path) for path in fmus.values())


def test_build_rejects_bad_counts(tmp_path):
    with pytest.raises(fmu_build.FmuBuildError, match="slots: expected an integer >= 1"):
        fmu_build.build_fmus(tmp_path, slots=0)


def test_build_fmus_command_fixes_the_counts(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser(prog="ocl-cosim")
    from orchestrator.cli import build as cli_build

    cli_build.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["build-fmus", "--out", str(tmp_path), "--slots", "0"])
    # a usage error: exit 2, as every other command's
    assert args.handler(args) == 2 and "--slots 0: expected" in capsys.readouterr().err
    args = parser.parse_args(["build-fmus", "--out", str(tmp_path), "--slots", "3",
                              "--supports", "12"])
    assert args.handler(args) == 0
    path = tmp_path / "Catenary.fmu"
    assert str(path) in capsys.readouterr().out
    names = {v.name for v in read_model_description(str(path)).modelVariables}
    assert {"pantograph_3.compliance_3", "support_12.uplift"} <= names
    assert "support_13.x" not in names and "pantograph_4.x" not in names
    assert validate_fmu(str(path)) == []
    assert not fmu_build.fmu_is_stale(path, min_slots=3)


# -- standard-clean -----------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_is_clean(fmus, model):
    assert validate_fmu(str(fmus[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmutool_check_is_clean(fmus, model):
    pytest.importorskip("fmu_manipulation_toolbox",
                        reason="fmu-manipulation-toolbox (fmutool) is not installed")
    tool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(tool).exists():
        pytest.skip("the fmutool command of fmu-manipulation-toolbox is not on PATH")
    done = subprocess.run([tool, "-input", str(fmus[model]), "-check"], capture_output=True,
                          text=True, timeout=120)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert "No semantic error" in output and "compliant with FMI-2.0" in output, output
    assert not re.search(r"^(ERROR|WARNING)", output, re.MULTILINE), output


@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_complete(fmus, model):
    root = ET.fromstring(zipfile.ZipFile(fmus[model]).read("modelDescription.xml"))
    units = {u.get("name") for u in root.iter("Unit")}
    variables = list(root.find("ModelVariables"))
    for sv in variables:
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in units, sv.get("name")
    outputs = {int(u.get("index")) for u in root.find("ModelStructure/Outputs")}
    initial = {int(u.get("index")) for u in root.find("ModelStructure/InitialUnknowns")}
    expected = {i for i, sv in enumerate(variables, 1) if sv.get("causality") == "output"}
    assert outputs == expected and expected <= initial
    experiment = root.find("DefaultExperiment")
    assert (float(experiment.get("stepSize")), float(experiment.get("stopTime"))) == (1e-3, 1.0)
    assert root.find("CoSimulation").get("needsExecutionTool") == "false"
    names = {sv.get("name") for sv in variables}
    if model == "Catenary":
        for k in (1, 2):
            assert {f"pantograph_{k}.{n}" for n in ("x", "speed", "force", "force_rate",
                                                   "wire_height", "wire_velocity",
                                                   "wire_height_free", "compliance_1",
                                                   "compliance_2")} <= names
        assert {"n_supports", "support_1.x", "support_32.uplift", "line",
                "presag_from_line", "presag_per_mille", "contact_wire_tension",
                "messenger_wire_tension", "element_length", "time_step", "rho_inf"} <= names
        assert "support_33.x" not in names and "pantograph_3.x" not in names
    elif model == "Train":
        assert {"start_x", "start_speed", "time_step", "n_events", "event_1.time",
                "event_4.ramp", "pantograph_1.offset", "pantograph_2.offset", "pantograph_1.x",
                "pantograph_2.x", "speed"} <= names
        assert "event_5.time" not in names and "pantograph_3.x" not in names
    else:
        assert {"preset", "n_masses", "mass_3", "stiffness_1", "damping_2", "static_force",
                "aero_c2", "aero_c1", "aero_c0", "aero_mass", "contact_stiffness",
                "working_height", "max_substep", "wire_height", "wire_velocity", "speed",
                "wire_height_rate", "contact_force", "head_height", "head_velocity"} <= names


# -- runs -------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_runs_alone_in_fmpy_simulate_fmu(fmus, model):
    from fmpy.simulation import instantiate_fmu
    md = read_model_description(str(fmus[model]))
    unzipped = extract(str(fmus[model]))
    fmu = instantiate_fmu(unzipped, md, "CoSimulation")
    try:  # its default experiment: 1 s in steps of 1 ms; freed without unloading the library
        result = simulate_fmu(unzipped, model_description=md, fmu_instance=fmu)
    finally:
        free_instance(fmu)
        shutil.rmtree(unzipped, ignore_errors=True)  # as simulate_fmu does with its own
    assert len(result) == 1001 and result["time"][-1] == pytest.approx(1.0)
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), name
    if model == "Pantograph":  # against a wire held at its start value: the static force F0
        assert result["contact_force"] == pytest.approx(120.0, rel=1e-12)
    elif model == "Train":  # its defaults: standing at x = 0
        assert np.all(result["speed"] == 0.0) and np.all(result["pantograph_1.x"] == 0.0)
    else:  # slot 1 at the start of the line, unloaded: the wire at its support height
        assert result["pantograph_1.wire_height"] == pytest.approx(5.3, abs=1e-9)
        assert result["n_supports"][-1] == 11 and result["support_11.x"][-1] == 600.0


def test_catenary_parameters_and_initialisation_outputs(fmus, unzipped):
    c = Instance(fmus["Catenary"], unzipped["Catenary"])
    try:
        c.fmu.setupExperiment(startTime=0.0)
        c.set(pantograph_1__x=30.0, pantograph_1__speed=SPEED, pantograph_1__force=120.0)
        c.fmu.enterInitializationMode()
        # outputs are available in initialisation mode (the static start, computed on demand)
        w = c.real("pantograph_1.wire_height")[0]
        assert 5.35 < w < 5.355  # about 52 mm static uplift under 120 N at mid-span
        c.set(pantograph_1__force=0.0)
        assert c.real("pantograph_1.wire_height")[0] == pytest.approx(5.3, abs=1e-6)
        c.fmu.exitInitializationMode()
        assert c.real("nominal_contact_wire_height", "line_length").tolist() == [5.3, 600.0]
        assert c.fmu.getInteger([c.vr["n_supports"]]) == [11]
        assert c.real("support_2.x", "support_12.x").tolist() == [60.0, 0.0]
    finally:
        c.close()


@pytest.mark.parametrize("shape, sag_m", [("", 3.3e-3), ("sagging", 3.3e-3), ("straight", 0.0)])
def test_catenary_contact_wire_shape_parameter(fmus, unzipped, shape, sag_m):
    """Catenary.fmu's contact_wire_shape reaches the line: unloaded, the wire midway between two
    droppers of span 5 (x = 266.75 m) hangs 3.3 mm below the support height as form-found (the
    line's default, also when the parameter is empty) and not at all when straight
    (docs/statics.md; tests/test_statics.py has the tolerances' reasons)."""
    c = Instance(fmus["Catenary"], unzipped["Catenary"])
    try:
        c.fmu.setupExperiment(startTime=0.0)
        c.set(contact_wire_shape=shape, element_length=0.25, pantograph_1__x=266.75,
              pantograph_1__speed=SPEED, pantograph_1__force=0.0)
        c.fmu.enterInitializationMode()
        w = c.real("pantograph_1.wire_height")[0]
        assert 5.3 - w == pytest.approx(sag_m, abs=0.1e-3)
        c.fmu.exitInitializationMode()
    finally:
        c.close()


def test_pantograph_parameters_override_the_preset_only_when_set(fmus, unzipped):
    p = Instance(fmus["Pantograph"], unzipped["Pantograph"])
    try:
        p.set(preset="dsa380")  # before initialisation the getters show the values to be used
        assert p.real("mass_1", "mass_3", "static_force").tolist() == [7.12, 5.8, 70.0]
        p.set(static_force=100.0)
        p.start(wire_height=5.2, speed=0.0)
        # F0 = 100 N (set) + F_aero(0) = c0 = -0.2 N (dsa380's law, not overridden)
        assert p.real("contact_force")[0] == pytest.approx(99.8, rel=1e-12)
        assert p.real("mass_3", "static_force").tolist() == [5.8, 100.0]
    finally:
        p.close()


# -- state --------------------------------------------------------------------------------------
def _catenary_step(c: Instance, i: int, x: float) -> np.ndarray:
    force = 150.0 + 120.0 * np.sin(0.3 * i)  # enough to slacken droppers near the load
    c.set(pantograph_1__x=x, pantograph_1__force=force,
          pantograph_1__force_rate=36.0 * np.cos(0.3 * i))
    c.fmu.doStep(i * H, H, noSetFMUStatePriorToCurrentPoint=False)
    return c.real(*OUTPUTS["Catenary"])


def _pantograph_step(p: Instance, i: int, x: float) -> np.ndarray:
    p.set(wire_height=5.35 + 0.02 * np.sin(0.2 * i), wire_velocity=0.2 * np.cos(0.2 * i),
          wire_height_rate=0.4 * np.cos(0.2 * i))
    p.fmu.doStep(i * H, H, noSetFMUStatePriorToCurrentPoint=False)
    return p.real(*OUTPUTS["Pantograph"])


OUTPUTS = {"Catenary": ["pantograph_1.wire_height", "pantograph_1.wire_velocity",
                        "pantograph_1.wire_height_free", "pantograph_1.compliance_1",
                        "pantograph_1.compliance_2", "support_2.uplift"],
           "Pantograph": ["contact_force", "head_height", "head_velocity"]}
START = {"Catenary": {"pantograph_1__x": 25.0, "pantograph_1__speed": SPEED,
                      "pantograph_1__force": 150.0},
         "Pantograph": {"wire_height": 5.35, "speed": SPEED}}
def _train_step(t: Instance, i: int, x: float) -> np.ndarray:
    t.fmu.doStep(i * H, H, noSetFMUStatePriorToCurrentPoint=False)
    return t.real(*OUTPUTS["Train"])


OUTPUTS["Train"] = ["pantograph_1.x", "pantograph_2.x", "speed"]
START["Train"] = {"start_x": 25.0, "start_speed": SPEED, "n_events": 1, "event_1__time": 0.02,
                  "event_1__speed": SPEED / 2, "event_1__ramp": 0.01,
                  "pantograph_2__offset": 10.0}
STEP = {"Catenary": _catenary_step, "Pantograph": _pantograph_step, "Train": _train_step}


@pytest.mark.parametrize("model", MODELS)
def test_state_rollback_is_bit_identical(fmus, unzipped, model):
    """getFMUstate / setFMUstate, and serialize / deserialize into the same and into a fresh
    instance: the re-stepped outputs equal the first ones bit for bit."""
    step = STEP[model]
    a = Instance(fmus[model], unzipped[model], "a")
    b = Instance(fmus[model], unzipped[model], "b")
    try:
        a.start(**START[model])
        x = 25.0
        for i in range(15):
            step(a, i, x)
            x = x + SPEED * H
        saved, x_saved = a.fmu.getFMUstate(), x
        serialized = a.fmu.serializeFMUstate(saved)
        first = []
        for i in range(15, 40):
            first.append(step(a, i, x))
            x = x + SPEED * H
        assert np.ptp(np.array(first)[:, 0]) > 0  # the outputs did change
        for target in (a, b):  # b: instantiated only, never initialised
            for state in (saved, target.fmu.deSerializeFMUstate(serialized)):
                target.fmu.setFMUstate(state)
                x = x_saved
                again = []
                for i in range(15, 40):
                    again.append(step(target, i, x))
                    x = x + SPEED * H
                assert np.array_equal(np.array(again), np.array(first))
                if state is not saved:
                    target.fmu.freeFMUstate(state)
        a.fmu.freeFMUstate(saved)
    finally:
        a.close()
        b.close()


# -- errors -------------------------------------------------------------------------------------
BAD = [("Catenary", {"line": "no-such-line"}, "line"),
       ("Catenary", {"element_length": -1.0}, "element_length"),
       ("Catenary", {"rho_inf": 2.0}, "rho_inf"),
       ("Pantograph", {"preset": "no-such-preset"}, "preset"),
       ("Pantograph", {"mass_1": -1.0}, "mass_1"),
       ("Pantograph", {"preset": "dsa380", "n_masses": 2}, "mass_1"),
       ("Pantograph", {"aero_mass": 3}, "aero_mass")]


@pytest.mark.parametrize("model, values, parameter", BAD,
                         ids=[f"{m}-{p}" for m, _, p in BAD])
def test_bad_parameter_gives_fatal_status_and_names_it(fmus, unzipped, model, values,
                                                       parameter):
    """fmi2ExitInitializationMode fails with fmi2Fatal (pythonfmu 0.7.0 has no other status
    above fmi2Discard: slave_kit.fatal_exit) and the log names the parameter and what was
    expected, at status Fatal (pythonfmu's wrapper logs the exception) or Error."""
    inst = Instance(fmus[model], unzipped[model])
    try:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.set(**values)
        inst.fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.fmu.exitInitializationMode()
        assert info.value.status == FATAL
        errors = [text for status, text in inst.messages if status >= ERROR]
        assert any(re.search(rf"\b{parameter}: .*expected", text) for text in errors), errors
    finally:
        free_instance(inst.fmu)


@pytest.mark.parametrize("model, name, value, words", [
    ("Pantograph", "mass_1", "-1", "mass_1: expected a mass > 0 kg, got -1.0"),
    ("Catenary", "element_length", "-1", "element_length: expected a positive value"),
    ("Catenary", "line", "no-such-line", "line: expected a preset name or the path")])
def test_fmpy_simulate_fails_with_the_message(fmus, model, name, value, words):
    """The real `fmpy simulate` command: a bad parameter ends it with exit code 1 (fmpy's own
    traceback of the fmi2Fatal), the message naming the parameter on its output (standard error:
    pythonfmu forwards log messages only with --debug-logging; with it, in the Fatal log line
    too), and no crash. A process that aborts at its exit after all its output (pythonfmu's rare
    crash at exit: 2 of 135 Catenary.fmu runs, docs/fmus.md) is allowed once of the two runs;
    its output is checked all the same."""
    aborted = []
    for debug in ((), ("--debug-logging",)):
        done = subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(fmus[model]),
                               "--stop-time", "0.01", "--start-values", name, value, *debug],
                              capture_output=True, text=True, timeout=300)
        out = done.stdout + done.stderr
        if done.returncode in (-6, 134):  # SIGABRT (as a signal, or through a shell)
            aborted.append(out)
        else:
            assert done.returncode == 1, (done.returncode, out)
        assert "fmi2ExitInitializationMode failed with status 4 (fatal)" in out, out
        assert f"[{model} FMU, fatal] {model}: {words}" in out, out
        if debug:
            assert re.search(rf"\[FATAL\].*\n.*{re.escape(words)}", out), out
    assert len(aborted) <= 1, aborted


def test_run_refuses_a_bad_pantograph_parameter_before_the_fmus_start(tmp_path):
    """`ocl-cosim run` finds the same bad value in the scenario check (the model core's), with
    the scenario's own key, before any FMU is loaded: exit 2, no traceback."""
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run",
                           str(Path(__file__).parents[1] / "scenarios/en50318-2002-300.toml"),
                           "--set", "pantograph.1.masses_kg=[-1.0, 7.0]", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert "pantograph[1]: masses_kg[0]: expected a mass > 0 kg, got -1.0" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


PROBES = 4
MAX_BACKGROUND_CRASHES = 1  # pythonfmu 0.7.0's own rare crash at exit (see the test)
CRASH_PROBE = """
import gc, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
path, name, bad, good = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzipped = extract(path)
for i in range(4):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="probe",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate(callbacks=None, loggingOn=False)
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr[name]], [bad])
    fmu.enterInitializationMode()
    try:
        fmu.exitInitializationMode()
        sys.exit("no error for a bad " + name)
    except FMICallException as exc:
        assert exc.status == 4, exc.status  # fmi2Fatal
    if i % 2:  # reset and carry on with a good value, or just free the instance
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal([vr[name]], [good])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1e-3)
        fmu.terminate()
    fmu.fmi2FreeInstance(fmu.component)  # as fmi_slave.free_instance: the library stays loaded
    gc.collect()
    read_model_description(path)
print("survived")
"""


@pytest.mark.parametrize("model, name, bad, good", [("Pantograph", "mass_1", -1.0, 7.0),
                                                    ("Catenary", "element_length", -1.0, 2.0)])
def test_host_survives_bad_parameters_reset_and_free(fmus, model, name, bad, good):
    """Separate processes, because what this guards against is a crash: pythonfmu 0.7.0 turns
    an exception from the slave into fmi2Fatal and over-releases the slave's Python objects,
    which aborted about half of such processes; the slaves raise only out of
    exit_initialization_mode, with a reference for that release to take (slave_kit.fatal_exit),
    and then survive a reset, good values and the free.
    pythonfmu's wrapper also has a rare crash of its own at the host's exit, with or without
    errors and with the library kept loaded (fmi_slave.free_instance): seen in about 0.4 % of
    processes (3 of 700 probes without any bad parameter). So the probe runs PROBES times and
    at most one may crash: a regression to the old half is caught in 69 % of runs (two or more
    of four), the background flags a run about once in 5,000."""
    crashes = []
    for _ in range(PROBES):
        done = subprocess.run([sys.executable, "-c", CRASH_PROBE, str(fmus[model]), name,
                               str(bad), str(good)], capture_output=True, text=True, timeout=120)
        if not (done.returncode == 0 and "survived" in done.stdout):
            crashes.append(f"exit {done.returncode}: {done.stdout}{done.stderr}")
    assert len(crashes) <= MAX_BACKGROUND_CRASHES, crashes


def test_catenary_never_runs_the_hosts_package(fmus, unzipped, monkeypatch):
    poison = types.ModuleType("catenary_fmu")
    poison.__path__ = []

    def refuse(name):
        raise AssertionError(f"Catenary.fmu used the host's catenary_fmu.{name}")

    poison.__getattr__ = refuse
    for name in [n for n in sys.modules if n.split(".")[0] == "catenary_fmu"] + ["catenary_fmu"]:
        monkeypatch.setitem(sys.modules, name, poison)
    c = Instance(fmus["Catenary"], unzipped["Catenary"])
    try:
        c.start(pantograph_1__x=30.0, pantograph_1__force=120.0)
        c.fmu.doStep(0.0, H)
        assert 5.35 < c.real("pantograph_1.wire_height")[0] < 5.355
        core = sys.modules["ocl_catenary_core"]
        assert Path(core.__file__).is_relative_to(unzipped["Catenary"])
    finally:
        c.close()


@pytest.mark.parametrize("model", MODELS)
def test_the_slaves_never_run_a_kit_module_of_their_kit_name(fmus, unzipped, monkeypatch,
                                                            model):
    """A module of the kit's name already imported (a host's, another build's) is not used: the
    slave script imports the copy beside itself."""
    spec = fmu_build.SPECS[model]
    poison = types.ModuleType(spec.kit)

    def refuse(name):
        raise AssertionError(f"{model}.fmu used a foreign {spec.kit}.{name}")

    poison.__getattr__ = refuse
    monkeypatch.setitem(sys.modules, spec.kit, poison)
    script = Path(spec.slave).stem
    monkeypatch.delitem(sys.modules, script, raising=False)  # imported afresh by this instance
    inst = Instance(fmus[model], unzipped[model])
    try:
        inst.start(**START[model])
        inst.fmu.doStep(0.0, H)
        assert np.all(np.isfinite(inst.real(*OUTPUTS[model])))
        kit = sys.modules[script].kit
        assert kit is not poison and Path(kit.__file__).is_relative_to(unzipped[model])
        assert Path(kit.__file__).name == f"{spec.kit}.py"
    finally:
        inst.close()


def test_the_in_process_driver_runs_the_fmus_own_kit(fmus, tmp_path):
    """PythonFmuSlave stages the kit with the script: an FMU whose kit differs (only in a
    comment here) gets a module of its own, and each runs the kit copy inside its FMU."""
    from orchestrator.slaves.in_process import PythonFmuSlave

    kit_name = f"resources/{fmu_build.SPECS['Pantograph'].kit}.py"

    def variant(tag: bytes) -> Path:  # the FMU with its kit marked: a build of its own
        path = tmp_path / f"Pantograph-{tag.decode()}.fmu"
        with zipfile.ZipFile(fmus["Pantograph"]) as zin, zipfile.ZipFile(path, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                zout.writestr(item, data + b"\n# " + tag + b"\n" if item.filename == kit_name
                              else data)
        return path

    # two builds no other test loads (a build loaded before, in another folder, is reused by
    # its bytes: its kit file then lies in that folder)
    slaves = [PythonFmuSlave(variant(tag), f"pantograph_{i}")
              for i, tag in enumerate((b"this-build", b"another-build"))]
    try:
        modules = [sys.modules[type(s._slave).__module__] for s in slaves]
        assert modules[0] is not modules[1]
        for slave, module in zip(slaves, modules):
            assert Path(module.kit.__file__).is_relative_to(slave._dir)
        assert b"# another-build" in Path(modules[1].kit.__file__).read_bytes()
        for slave in slaves:
            slave.enter_initialization(0.0)
            slave.exit_initialization()
            slave.do_step(0.0, H)
        assert slaves[0].get_real(["contact_force"]) == slaves[1].get_real(["contact_force"])
    finally:
        for slave in slaves:
            slave.terminate()


# -- another FMI tool ---------------------------------------------------------------------------
def _libcosim_run(fmus, extrapolate: bool, duration_s: float = 0.5, x0: float = 30.0,
                  predicted: bool = False, start: tuple | None = None):
    """The pair in libcosim's fixed-step master (1 ms): EN 50318 line, 300 km/h from x0. The
    override manipulator moves pantograph_1.x every step; with `extrapolate` the rate outputs
    drive the rate inputs (linear extrapolation of the held inputs); with `predicted` the
    catenary's step prediction (wire_height_free, compliance_1) goes to the pantograph, which
    then solves the contact implicitly; `start` = (force, wire height, working height) sets a
    consistent static start."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(int(round(H * 1e9)))
    cat = ex.add_local_slave(CosimLocalSlave(str(fmus["Catenary"]), "catenary"))
    pan = ex.add_local_slave(CosimLocalSlave(str(fmus["Pantograph"]), "pantograph"))
    vc = {v.name.decode(): v.reference for v in ex.slave_variables(cat)}
    vp = {v.name.decode(): v.reference for v in ex.slave_variables(pan)}
    ex.real_initial_value(cat, vc["pantograph_1.x"], x0)
    ex.real_initial_value(cat, vc["pantograph_1.speed"], SPEED)
    ex.real_initial_value(cat, vc["pantograph_1.force"], 120.0 if start is None else start[0])
    ex.real_initial_value(pan, vp["speed"], SPEED)
    if start is not None:
        ex.real_initial_value(pan, vp["wire_height"], start[1])
        ex.real_initial_value(pan, vp["working_height"], start[2])
    links = [(cat, vc["pantograph_1.wire_height"], pan, vp["wire_height"]),
             (cat, vc["pantograph_1.wire_velocity"], pan, vp["wire_velocity"]),
             (pan, vp["contact_force"], cat, vc["pantograph_1.force"])]
    if extrapolate:
        links += [(cat, vc["pantograph_1.wire_height_rate"], pan, vp["wire_height_rate"]),
                  (pan, vp["contact_force_rate"], cat, vc["pantograph_1.force_rate"])]
    if predicted:
        links += [(cat, vc["pantograph_1.wire_height_free"], pan, vp["wire_height_free"]),
                  (cat, vc["pantograph_1.compliance_1"], pan, vp["wire_compliance"])]
    for link in links:
        ex.connect_real_variables(*link)
    mover = CosimManipulator.create_override()
    ex.add_manipulator(mover)
    seen = CosimObserver.create_last_value()
    ex.add_observer(seen)
    force = []
    for k in range(int(round(duration_s / H))):
        mover.slave_real_values(cat, [vc["pantograph_1.x"]], [x0 + SPEED * (k * H)])
        assert ex.step()
        force.append(seen.last_real_values(pan, [vp["contact_force"]])[0])
    return np.array(force)


@pytest.mark.parametrize("extrapolate", [False, True], ids=["held", "extrapolated"])
def test_coupled_pair_runs_in_libcosim(fmus, extrapolate, record_property, capsys):
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    force = _libcosim_run(fmus, extrapolate)
    std = float(np.std(force))
    record_property("contact_force_std_N", std)
    with capsys.disabled():
        print(f"\nlibcosim fixed-step 1 ms, {'extrapolated' if extrapolate else 'held'} inputs: "
              f"contact force mean {force.mean():.2f} N, std {std:.2f} N over "
              f"{force.size} steps")
    assert np.all(np.isfinite(force))
    # the static start is consistent: the first step leaves the static force almost unchanged
    assert force[0] == pytest.approx(120.0, abs=1.0)
    # EN 50318 at 300 km/h: mean about 120 N (F0), std of a few tens of newtons
    assert 110.0 < force.mean() < 130.0 and 20.0 < std < 50.0


def test_libcosim_matches_our_master_within_1_percent(fmus):
    """The same case, the same FMUs and the same static start: libcosim's fixed-step (Jacobi)
    master with the catenary's prediction wired to the pantograph against our predicted-implicit
    fmpy master. The contact-force standard deviations agree within 1 % (libcosim hands the
    catenary an extrapolated force, ours the solved one: that is the whole difference)."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    from drive import fmu_run

    duration = 0.5
    ours = fmu_run(fmus["Catenary"], {"line": "en50318-2002"},
                   [(fmus["Pantograph"], {"preset": "en50318-2002"}, 0.0)],
                   speed_m_s=SPEED, start_m=30.0, end_m=30.0 + SPEED * duration, time_step_s=H)
    start = (float(ours.contact_force_N[0, 0]), float(ours.wire_height_m[0, 0]), 5.3)
    theirs = _libcosim_run(fmus, extrapolate=True, duration_s=duration, predicted=True,
                           start=start)
    # libcosim records after each step: compare the same instants
    std_ours = float(np.std(ours.contact_force_N[1:, 0]))
    std_theirs = float(np.std(theirs))
    print(f"\nstd: ours {std_ours:.3f} N, libcosim {std_theirs:.3f} N")
    assert std_theirs == pytest.approx(std_ours, rel=0.01)


def test_fmu_run_of_the_en50318_300_case_agrees_with_the_direct_driver(fmus):
    """Issue 4: every statistic of the 300 km/h reference case through the two FMUs and the fmpy
    master within 0.5 % of the direct in-process driver."""
    from drive import direct_run, fmu_run
    from orchestrator.analysis.evaluation import evaluate

    common = dict(speed_m_s=SPEED, start_m=30.0, end_m=570.0, time_step_s=H)
    via_fmus = fmu_run(fmus["Catenary"], {"line": "en50318-2002", "element_length": 1.0},
                       [(fmus["Pantograph"], {"preset": "en50318-2002"}, 0.0)], **common)
    direct = direct_run({"line": "en50318-2002", "element_length_m": 1.0},
                        [{"preset": "en50318-2002"}], **common)
    a = evaluate(via_fmus, (5, 6), 20.0, SPEED)[0]
    b = evaluate(direct, (5, 6), 20.0, SPEED)[0]
    for q in ("mean", "std", "statistical_max", "statistical_min", "actual_max", "actual_min",
              "max_uplift_at_support_mm"):
        assert a[q] == pytest.approx(b[q], rel=5e-3), q
    assert a["contact_loss_percent"] == b["contact_loss_percent"]


def test_master_trial_steps_match_the_pantographs_own_implicit_contact(fmus):
    """A pantograph FMU without the prediction inputs is coupled by trial steps with rollback
    (fmi2GetFMUstate / fmi2SetFMUstate); both ways solve the same monolithic step."""
    from drive import fmu_run

    def force(compliant):
        return fmu_run(fmus["Catenary"], {"line": "en50318-2002"},
                       [(fmus["Pantograph"], {"preset": "en50318-2002"}, 0.0)],
                       compliant=compliant, speed_m_s=SPEED, start_m=30.0,
                       end_m=30.0 + SPEED * 0.3, time_step_s=H).contact_force_N[:, 0]

    np.testing.assert_allclose(force(False), force(True), atol=1e-4)


def test_the_fast_calls_answer_as_fmpys_own(fmus):
    """FmuSlave.fast and raw_step call fmi2SetReal / GetReal / DoStep directly on arrays made
    once: the values are fmpy's getReal's, repeated calls do not mix up their buffers, and a
    failed step raises fmpy's FMICallException (Discard or worse), as fmpy's doStep does."""
    from fmpy.fmi1 import FMICallException

    from orchestrator.slaves.fmi2 import FmuSlave

    pan = FmuSlave(fmus["Pantograph"], "pantograph_1")
    try:
        inputs = ["wire_height", "wire_velocity", "speed", "wire_height_rate"]
        set_in, get_in = pan.fast(inputs)
        _, get_out = pan.fast(["contact_force", "head_height"])
        pan.set_parameters({"preset": "en50318-2002"})
        pan.enter_initialization(0.0)
        set_in([5.3, 0.0, 80.0, 0.0])
        assert get_in() == [5.3, 0.0, 80.0, 0.0] == pan.get_real(inputs)
        pan.exit_initialization()
        forces = []
        for i in range(20):
            set_in([5.3 + 1e-3 * math.sin(0.5 * i), 0.0, 80.0, 0.0])
            pan.raw_step(i * 1e-3, 1e-3)
            out = get_out()
            assert out == pan.get_real(["contact_force", "head_height"])
            assert all(type(v) is float for v in out)
            forces.append(out[0])
        assert len(set(forces)) > 10 and all(math.isfinite(f) and f > 0 for f in forces)
        set_in([math.nan, 0.0, 80.0, 0.0])  # the model refuses the step: Discard
        with pytest.raises(FMICallException) as info:
            pan.raw_step(0.02, 1e-3)
        assert info.value.status >= 2
        assert "pantograph_1" in str(pan.error("step", info.value))
    finally:
        pan.terminate()

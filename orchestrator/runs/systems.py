"""The coupled system of a scenario: its FMUs opened as slaves (ours, or vendor FMUs behind
their roles) or its model cores, with what run.json records of them.

Call order: `fmu_system(scenario, fmus, in_process)` or `core_system(scenario)` -> (system,
record); raises `InputError` when an FMU cannot be loaded or the models refuse the scenario.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..master.fmu_system import FmuSystem
from ..master.monolithic import CoreSystem
from ..problems import InputProblem
from ..scenario import Scenario
from ..slaves.base import SlaveError
from ..slaves.cores import factory
from ..slaves.mapped import MappedSlave, MappingError, check_mappings
from .parameters import (core_catenary_config, core_pantograph_configs,
                         fmu_catenary_parameters, fmu_pantograph_parameters)


class InputError(InputProblem):
    """The models or FMUs refuse the scenario before the run starts."""


@dataclass(frozen=True)
class PantographFmu:
    """One pantograph of the train as an FMU: ours (mapping None) or a vendor's."""

    fmu: Path
    parameters: Mapping[str, Any] = field(default_factory=dict)
    mapping: Mapping[str, str] | None = None  # {role: the vendor FMU's variable}


def pantograph_fmus(scenario: Scenario, fmus: Mapping[str, Path]) -> list[PantographFmu]:
    return [PantographFmu(Path(p["fmu"]), dict(p.get("parameters", {})), dict(p.get("map", {})))
            if "fmu" in p else
            PantographFmu(Path(fmus["Pantograph"]), fmu_pantograph_parameters(p))
            for p in scenario.pantographs]


def fmu_system(scenario: Scenario, fmus: Mapping[str, Path], in_process: bool = False):
    """(FmuSystem, record) for the scenario: Catenary.fmu and the pantographs' FMUs through
    fmpy (FMI 2.0 or 3.0), or with `in_process` their pythonfmu slaves called directly."""
    pans = pantograph_fmus(scenario, fmus)
    cat_params = fmu_catenary_parameters(scenario)
    record: dict[str, Any] = {"fmu_parameters": {
        "catenary": dict(cat_params), "pantographs": [dict(p.parameters) for p in pans]}}
    vendors = {k + 1: p for k, p in enumerate(pans) if p.mapping is not None}
    if vendors:
        record["vendor_pantographs"] = {
            str(k): {"path": str(p.fmu.resolve()), "map": dict(p.mapping),
                     "sha256": hashlib.sha256(p.fmu.read_bytes()).hexdigest()}
            for k, p in vendors.items()}
    try:
        checks = check_mappings(pans)  # every problem of every vendor FMU, before any opens
        if in_process:
            from ..slaves.in_process import PythonFmuSlave as make
        else:
            from ..slaves.opening import open_slave as make
    except MappingError as exc:
        raise InputError(str(exc)) from None
    except ImportError as exc:
        raise InputError(f"fmpy is needed for the fmu driver ({exc}): pip install "
                         "'ocl-cosim[fmi]', or use --driver direct") from None
    opened = []
    try:
        cat = make(fmus["Catenary"], "catenary")
        opened.append(cat)
        slaves = []
        for k, p in enumerate(pans):
            slave = make(p.fmu, f"pantograph_{k + 1}")
            opened.append(slave)
            slaves.append(slave if checks[k] is None else MappedSlave(
                slave, checks[k].mapping, checks[k].conversions))
    except SlaveError as exc:  # names the FMU that failed (the slaves raise nothing else)
        _close(opened)
        raise InputError(str(exc)) from None
    return FmuSystem(cat, slaves, cat_params, [p.parameters for p in pans]), record


def _close(slaves) -> None:
    for slave in slaves:
        slave.terminate()


def core_system(scenario: Scenario):
    """(CoreSystem, record) for the scenario's built-in models, in-process (no FMI)."""
    vendors = [f"pantograph[{k + 1}] ({p['fmu']})" for k, p in enumerate(scenario.pantographs)
               if "fmu" in p]
    if vendors:
        raise InputError(f"{', '.join(vendors)}: a vendor pantograph FMU runs only through FMI; "
                         "the direct driver has the built-in models only: use --driver fmu")
    if scenario.record:
        raise InputError("output.record names FMU variables; the direct driver has no FMUs: "
                         "use --driver fmu or in-process")
    cat_config = core_catenary_config(scenario)
    pan_configs = core_pantograph_configs(scenario)
    record = {"core_config": {"catenary": dict(scenario.catenary),
                              "pantographs": [dict(p) for p in pan_configs]}}
    try:
        system = CoreSystem(factory("catenary")(cat_config),
                            [factory("pantograph")(dict(c)) for c in pan_configs])
    except (ValueError, LookupError) as exc:  # the cores' parameter errors name the key
        raise InputError(f"the models refuse the scenario: {exc}") from None
    return system, record

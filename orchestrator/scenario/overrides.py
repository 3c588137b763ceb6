"""`--set KEY=VALUE`: scenario values changed on the command line (and by sweeps), before the
scenario is validated.

KEY is a dotted path: `run.speed_km_h`, `line.presag_per_mille`, `pantograph.1.static_force_N`
(arrays, of tables or of values, are indexed from 1). VALUE is read as a TOML value (`250`,
`true`, `[0.1, 0.2]`, `"text"`); what is not valid TOML is taken as a string
(`line.preset=seed-base`). A scenario run with overrides is named after them too
(`en50318-2002-300_speed_km_h=250`), so its results never take the base scenario's place.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import re
import tomllib
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..problems import InputProblem
from .checks import check_models
from .parse import Scenario, ScenarioError, parse_scenario, read_scenario_data


class SetError(InputProblem):
    """A --set argument that cannot be applied; the message names it."""


# -- overrides ----------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b.c=VALUE' -> (['a', 'b', 'c'], VALUE read as TOML, else the string)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or not key or any(not p.strip() for p in parts):
        raise SetError(f"--set {text}: expected KEY=VALUE with KEY a dotted path such as "
                       "run.speed_km_h or pantograph.1.static_force_N")
    try:
        value = tomllib.loads(f"value = {raw.strip()}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return [p.strip() for p in parts], value


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict:
    """A copy of the scenario data with every `KEY=VALUE` of overrides applied in order.
    Missing tables and keys are created (the scenario's validation then names unknown ones)."""
    data = copy.deepcopy(dict(data))
    for text in overrides:
        parts, value = parse_override(text)
        node: Any = data
        for depth, part in enumerate(parts):
            here = ".".join(parts[:depth + 1])
            last = depth == len(parts) - 1
            if isinstance(node, list):
                if not (part.isdigit() and 1 <= int(part) <= len(node)):
                    raise SetError(f"--set {text}: {here}: expected a number 1..{len(node)} "
                                   f"(there are {len(node)} entries)")
                index = int(part) - 1
                if last:
                    if isinstance(node[index], Mapping):
                        raise SetError(f"--set {text}: {here} is a table; set one of its keys")
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if last:
                    if isinstance(node.get(part), Mapping) or (
                            isinstance(node.get(part), list) and node[part]
                            and isinstance(node[part][0], Mapping)):
                        raise SetError(f"--set {text}: {here} is a table; set one of its keys")
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                parent = ".".join(parts[:depth])
                raise SetError(f"--set {text}: {parent} is a value ({node!r}), not a table")
    return data


def load_run_scenario(path: str | os.PathLike, overrides: Sequence[str] = ()) -> \
        tuple[Scenario, dict]:
    """The scenario of a file with the overrides applied, and its data as run, checked with
    the model cores (`checks.check_models`: line, pantographs, evaluation section; warnings in
    `scenario.warnings`). Raises ScenarioError (every problem at once) or SetError."""
    path = Path(path)
    data = apply_overrides(read_scenario_data(path), overrides)
    return checked_scenario(data, str(path), path.resolve().parent, overrides), data


def checked_scenario(data: Mapping[str, Any], origin: str, base_dir: Path,
                     overrides: Sequence[str] = ()) -> Scenario:
    """The scenario of data that has the overrides applied already (`apply_overrides`), its
    relative paths (line.file, pantograph fmu) taken from base_dir, checked with the model cores
    and named after the overrides, exactly as `load_run_scenario` makes it from a file; origin
    names the file in messages. Raises ScenarioError."""
    where = f"{origin} (with --set {' '.join(overrides)})" if overrides else origin
    try:
        scenario = parse_scenario(data, origin=origin, base_dir=base_dir)
    except ScenarioError as exc:
        raise ScenarioError(where, exc.problems) from None
    problems, warnings = check_models(scenario)
    if problems:
        raise ScenarioError(where, problems)
    scenario = dataclasses.replace(scenario, warnings=tuple(warnings))
    if overrides:
        scenario = dataclasses.replace(scenario, name=overridden_name(scenario.name, overrides))
    return scenario


def overridden_name(name: str, overrides: Sequence[str]) -> str:
    """The base scenario's name with each override's last key part and value, safe as a folder
    name: en50318-2002-300 + run.speed_km_h=250 -> en50318-2002-300_speed_km_h=250."""
    parts = []
    for text in overrides:
        key, _, value = text.partition("=")
        short = key.strip().split(".")[-1]
        if short.isdigit():  # pantograph.1 -> keep the table's name with its number
            short = ".".join(key.strip().split(".")[-2:])
        parts.append(f"{short}={value.strip()}")
    tail = re.sub(r"[^A-Za-z0-9_.=+-]+", "-", "_".join(parts)).strip("-")
    return f"{name}_{tail}" if tail else name

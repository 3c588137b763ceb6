"""Scenario files: plain data, parsed and validated in one place (`parse.py`), changed from the
command line by `--set` (`overrides.py`), pantograph tables (`pantographs.py`), events as data
(`events.py`). Imports only `problems` and the role vocabulary of `slaves.roles`."""

from .overrides import SetError, apply_overrides, checked_scenario, load_run_scenario
from .parse import (ALGORITHM_NAMES, STATUSES, Scenario, ScenarioError, load_scenario,
                    parse_scenario, read_scenario_data, scenario_in_code)

__all__ = ["ALGORITHM_NAMES", "STATUSES", "Scenario", "ScenarioError", "SetError",
           "apply_overrides", "checked_scenario", "load_run_scenario", "load_scenario",
           "parse_scenario", "read_scenario_data", "scenario_in_code"]

"""The pantograph model core as a factory from plain configuration: a preset name and/or explicit
parameters (`load_params` semantics) and the sub-step. Registered as the `ocl_cosim.cores`
entry point `pantograph`.
"""

from __future__ import annotations

from typing import Any, Mapping

from .model import DEFAULT_MAX_SUBSTEP_S, LumpedPantograph
from .params import PantographParameterError, load_params


def create_pantograph(config: Mapping[str, Any]) -> LumpedPantograph:
    """config: `preset` (name) and any parameter of `PantographParams` to override, plus
    `max_substep_s` (integration sub-step)."""
    config = dict(config)
    substep = config.pop("max_substep_s", DEFAULT_MAX_SUBSTEP_S)
    if isinstance(substep, bool) or not isinstance(substep, (int, float)) or not substep > 0:
        raise PantographParameterError(
            f"max_substep_s: expected a positive time in s, got {substep!r}", key="max_substep_s")
    params = load_params(config)
    return LumpedPantograph(params, max_substep=float(substep))


def check_pantograph(config: Mapping[str, Any]) -> tuple[list[str], dict]:
    """(problems, facts) of a pantograph configuration: the preset and every parameter checked
    as `create_pantograph` would (cheap: nothing is integrated). Registered as the
    `ocl_cosim.checks` entry point `pantograph`."""
    try:
        create_pantograph(config)
    except PantographParameterError as exc:
        return [str(exc)], {}
    return [], {}

"""Model cores found by name through the `ocl_cosim.cores` entry points.

The orchestrator never imports the model packages: it asks for a factory by name ("catenary",
"pantograph") and drives what it returns through the protocols below.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any, Callable, Mapping, Protocol, Sequence

GROUP = "ocl_cosim.cores"


class CatenaryCore(Protocol):
    """initialize(x, f) -> predict(dt, x1, f0) -> commit(prediction, f1[, force]) ...;
    wire_height(x), wire_velocity(x), support_uplift(); get_state() / set_state(state);
    `info` describes the line (support_x_m, length_m, contact-wire tension and mass)."""

    info: dict

    def initialize(self, x: Sequence[float], f: Sequence[float]) -> None: ...
    def predict(self, dt: float, x1, f0, x0=None) -> Any: ...
    def commit(self, prediction: Any, f1, force: bool = False) -> bool: ...
    def wire_height(self, x) -> Any: ...
    def wire_velocity(self, x) -> Any: ...
    def support_uplift(self) -> Any: ...
    def get_state(self) -> Any: ...
    def set_state(self, state: Any) -> None: ...


class PantographCore(Protocol):
    """initialize(wire_height, speed) -> step(dt, w0, v0, speed, w1, v1) ...; contact_force,
    head_height, head_velocity; get_state() / set_state(state)."""

    contact_force: float
    head_height: float
    head_velocity: float

    def initialize(self, wire_height: float, speed: float = 0.0,
                   working_height: float | None = None) -> None: ...
    def step(self, dt: float, wire_height: float, wire_velocity: float, speed: float,
             wire_height_end: float | None = None,
             wire_velocity_end: float | None = None) -> None: ...
    def get_state(self) -> Any: ...
    def set_state(self, state: Any) -> None: ...
    # optional: step_against(dt, w0, v0, speed, wire_height_free, compliance) -> w_end, a step
    # whose end wire height answers its own end force (w_free + compliance f_end), the contact
    # solved within it; the direct driver uses it for a single pantograph


class CoreNotFound(LookupError):
    pass


def factory(name: str) -> Callable[[Mapping[str, Any]], Any]:
    found = [ep for ep in entry_points(group=GROUP) if ep.name == name]
    if not found:
        raise CoreNotFound(f"no model core named {name!r} is installed (entry point group "
                           f"{GROUP}); reinstall the package with `pip install -e .`")
    return found[0].load()


CHECK_GROUP = "ocl_cosim.checks"


def check(name: str, config: Mapping[str, Any]) -> tuple[list[str], dict]:
    """(problems, facts) of a model core's configuration from its `ocl_cosim.checks` entry
    point, without building the model; ([], {}) when no such check is installed."""
    found = [ep for ep in entry_points(group=CHECK_GROUP) if ep.name == name]
    if not found:
        return [], {}
    return found[0].load()(config)

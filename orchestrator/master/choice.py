"""Which master algorithm runs (`run.algorithm`; "auto" picks the most accurate the FMUs
support) and why. The names are the scenario's (`scenario.ALGORITHM_NAMES`).

- predicted-implicit needs the catenary's prediction outputs and pantographs that either take
  the prediction (`wire_height_free`, `wire_compliance`) or can roll back and take a wire rate
  (`wire_height_rate`): trial steps see the trial force only through the wire's motion;
- implicit needs every FMU to roll back;
- predicted-explicit needs the catenary's prediction, nothing of the pantographs;
- jacobi, gauss-seidel and extrapolation need nothing but doStep.
"""

from __future__ import annotations

from ..scenario import ALGORITHM_NAMES
from ..slaves.base import SlaveError
from .explicit import Extrapolation, GaussSeidel, Jacobi, PredictedExplicit
from .implicit import Implicit
from .monolithic import CoreSystem, Monolithic
from .predicted_implicit import PredictedImplicit

FMU_ALGORITHMS = {a.name: a for a in (PredictedImplicit, Implicit, PredictedExplicit, Jacobi,
                                      GaussSeidel, Extrapolation)}
assert set(FMU_ALGORITHMS) == set(ALGORITHM_NAMES) - {"auto"}, "one list of algorithm names"


def choose_algorithm(system, asked: str = "auto"):
    """The algorithm instance for `system` (an FmuSystem, or a CoreSystem: monolithic), with
    `reason` set. Raises SlaveError when the FMUs cannot do what was asked."""
    if isinstance(system, CoreSystem):
        return Monolithic(system)
    if asked not in ALGORITHM_NAMES:
        raise ValueError(f"algorithm: expected one of {', '.join(ALGORITHM_NAMES)}, got "
                         f"{asked!r}")
    name, reason = _choice(system, asked)
    algorithm = FMU_ALGORITHMS[name](system)
    algorithm.reason = reason
    return algorithm


def _choice(system, asked: str) -> tuple[str, str]:
    trials = all(p.can_get_set_state and rated for p, rated in zip(system.pans, system.rated))
    predicted_ok = system.predicts and (system.compliant or trials)
    rollback = system.cannot_roll_back
    if asked == "predicted-implicit" and not predicted_ok:
        raise SlaveError("predicted-implicit coupling needs the catenary's prediction "
                         "outputs and pantographs with the inputs wire_height_free and "
                         "wire_compliance or with canGetAndSetFMUstate and "
                         "wire_height_rate", "master")
    if asked == "predicted-explicit" and not system.predicts:
        raise SlaveError("predicted-explicit coupling needs the catenary's prediction outputs "
                         "(pantograph_k.wire_height_free, pantograph_k.compliance_j)", "master")
    if asked == "implicit" and rollback:
        raise SlaveError("implicit coupling rolls every FMU back, but "
                         f"{', '.join(rollback)} cannot get and set its state "
                         "(canGetAndSetFMUstate)", "master")
    if asked != "auto":
        return asked, "asked for"
    if predicted_ok:
        how = ("the pantographs solve the contact against it" if system.compliant
               else "trial steps of the pantographs with rollback")
        return "predicted-implicit", f"the catenary predicts its step and {how}"
    if system.predicts:  # but the pantographs can use the prediction neither way
        lacking = [p.name for p, rated in zip(system.pans, system.rated)
                   if not (p.can_get_set_state and rated)]
        why = (f"{', '.join(lacking)} takes neither the catenary's prediction "
               "(wire_height_free, wire_compliance) nor a wire rate (wire_height_rate) with "
               "rollback")
    else:
        why = "the catenary does not predict its step"
    if not rollback:
        return "implicit", (f"every FMU can roll back and {why}: implicit steps with a "
                            "finite-difference interface Jacobian")
    if system.predicts:
        return "predicted-explicit", (
            f"{', '.join(rollback)} cannot roll back and {why}: the pantographs step once on "
            "the wire the catenary predicts under the extrapolated force, the catenary then "
            "with their forces")
    return "extrapolation", (f"{', '.join(rollback)} cannot roll back and {why}: inputs are "
                             "extrapolated linearly over each step")

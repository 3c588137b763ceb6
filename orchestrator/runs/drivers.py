"""One run of a scenario with a driver, start to end: the coupled system opened, the execution
run, the system closed; what comes out is an `Outcome`, whatever happened.

Drivers: `fmu` (Catenary.fmu and the pantograph FMUs through fmpy, the default), `in-process`
(the same master with the FMUs' pythonfmu slaves called directly), `direct` (the model cores,
monolithic, no FMI: the reference). The master is `master.execution.Execution` for all three.

Call order: `run_scenario(scenario, driver, fmus, progress, stop)` -> `Outcome(ts, record,
status, error)` with status "done", "failed" (a step failed: `ts` is what was recorded) or
"interrupted" (`stop()` became true: `ts` is what was recorded); raises `InputError` when the
FMUs or models refuse the scenario before the run starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from ..master.execution import CouplingError, Execution, Interrupted
from ..master.schedule import ScheduleError, schedule_of
from ..master.timeseries import TimeSeries
from ..scenario import Scenario
from ..slaves.base import SlaveError
from .systems import InputError, core_system, fmu_system

DRIVERS = ("fmu", "in-process", "direct")


@dataclass
class Outcome:
    """What a run gives: the record (possibly partial), the driver's record, how it ended."""

    ts: TimeSeries | None
    record: dict = field(default_factory=dict)
    status: str = "done"  # done | failed | interrupted
    error: str | None = None


def run_scenario(scenario: Scenario, driver: str = "fmu",
                 fmus: Mapping[str, Path] | None = None,
                 progress: Callable[[float], None] | None = None,
                 stop: Callable[[], bool] | None = None) -> Outcome:
    if driver not in DRIVERS:
        raise InputError(f"driver: expected one of {', '.join(DRIVERS)}, got {driver!r}")
    try:  # the kinematics and events first: a bad schedule needs no FMU
        schedule = schedule_of(scenario)
    except ScheduleError as exc:
        raise InputError(f"run schedule: {exc}") from None
    if driver == "direct":
        system, record = core_system(scenario)
    else:
        system, record = fmu_system(scenario, fmus, in_process=driver == "in-process")
    try:
        try:
            execution = Execution(scenario, system, schedule=schedule)
        except (SlaveError, ValueError) as exc:  # what the scenario asks of these slaves
            raise InputError(str(exc)) from None
        try:
            return Outcome(execution.run(progress, stop), record)
        except Interrupted as exc:
            return Outcome(exc.partial, record, "interrupted", f"interrupted: {exc}")
        except CouplingError as exc:
            return Outcome(exc.partial, record, "failed", f"coupling failed: {exc}")
        except SlaveError as exc:
            raise InputError(f"the FMUs could not start the run: {exc}") from None
        except (ValueError, LookupError) as exc:  # the cores' start refuses a value
            raise InputError(f"the models refuse the scenario: {exc}") from None
    finally:
        system.close()

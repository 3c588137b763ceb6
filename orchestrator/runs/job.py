"""One `ocl-cosim run` as a job, without printing: scenario, results folder checked, FMUs
prepared, the run, its files written and placed.

Call order: `load_job(path, overrides, out)` -> `Job` (raises ScenarioError / SetError) ->
`job.prepare()` (the results folder can be written: InputError) -> `job.run(driver, fmu_dir,
progress, stop, say)` -> `outputs.Written`; raises InputError for FMUs or models that refuse the
scenario before the run and `build.fmus.FmuBuildError`. `say` receives notes for the user
(building FMUs).
"""

from __future__ import annotations

import datetime
import logging
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from ..scenario import Scenario, load_run_scenario
from ..scenario.checks import support_count
from .drivers import run_scenario
from .fmus import fmu_dir as default_fmu_dir
from .fmus import fmu_record, prepare_fmus
from .outputs import ResultsFolder, Written, versions, write_run
from .plot_helper import PlotHelper

log = logging.getLogger(__name__)

LONG_STEP_S = 2e-3  # macro steps beyond this get a warning (docs/coupling.md)


@dataclass
class Job:
    path: Path
    overrides: tuple[str, ...]
    scenario: Scenario
    data: dict
    folder: ResultsFolder

    def warnings(self) -> list[str]:
        out = list(self.scenario.warnings)
        if self.scenario.time_step_s > LONG_STEP_S:
            out.append(f"run.time_step_s = {self.scenario.time_step_s * 1e3:g} ms is long for "
                       "the contact (13 Hz head-contact mode): at 5 ms the standard deviation is "
                       "off by +3 to +22 % depending on the algorithm (docs/coupling.md); 1 ms "
                       "is within 1 %")
        return out

    def prepare(self) -> None:
        self.folder.prepare()

    def run(self, driver: str, fmu_folder=None, progress=None,
            stop: Callable[[], bool] | None = None, say: Callable[[str], None] = log.info,
            started: float | None = None, plot_helper: bool = True) -> Written:
        """The run and its files. `started`: when the command began on the perf_counter clock
        (`clock.command_started()` for a command line; default now): run.json's
        command_wall_time_s counts from there to its own writing, and `times_s` splits it
        (start: interpreter, imports, scenario; fmus: FMUs checked or built; set_up: FMUs
        loaded, models made, static start; stepping; outputs: time series, statistics,
        plots). `plot_helper`: the plots drawn by a helper process on another core while the
        tables are written (runs/plot_helper.py; it starts now, to import matplotlib while the
        run steps); False draws them in this process."""
        s = self.scenario
        record = {"status": "running", "scenario_file": str(self.path.resolve()),
                  "overrides": list(self.overrides), "scenario": self.data, "name": s.name,
                  "driver": driver, "versions": versions(), "fmus": {},
                  "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(),
                  "platform": platform.platform()}
        t_job = time.perf_counter()
        t_command = t_job if started is None else started
        helper = PlotHelper.start() if plot_helper else None  # imports matplotlib meanwhile
        try:
            fmus = None
            if driver in ("fmu", "in-process"):
                fmus = prepare_fmus(default_fmu_dir(fmu_folder), len(s.pantographs), say=say,
                                    n_supports=support_count(s))
                record["fmus"] = fmu_record(fmus)
            t0 = time.perf_counter()
            outcome = run_scenario(s, driver, fmus, progress, stop)
        except BaseException:
            self.folder.discard()
            if helper is not None:
                helper.close()
            raise
        record.update(outcome.record)
        t1 = time.perf_counter()
        record["wall_time_s"] = t1 - t0
        stepping = outcome.ts.info.get("wall_time_s") if outcome.ts is not None else None
        record["times_s"] = {"start": t_job - t_command, "fmus": t0 - t_job,
                             "set_up": None if stepping is None else t1 - t0 - stepping,
                             "stepping": stepping, "outputs": None}  # outputs: write_run's
        return write_run(s, outcome, record, self.folder, t_command, t1, helper)


def load_job(path, overrides: Sequence[str] = (), out=None) -> Job:
    """The job of a scenario file with its overrides; the results folder defaults to
    results/<the scenario's name as run> (the overrides are in the name)."""
    path = Path(path)
    scenario, data = load_run_scenario(path, overrides)
    folder = ResultsFolder(Path(out) if out is not None else Path("results") / scenario.name)
    return Job(path, tuple(overrides), scenario, data, folder)

"""The files of one run: time series (CSV, Parquet), metrics.json, run.json, plots; and the
results folder they go to.

A folder never mixes two runs, and a failed or interrupted run never replaces a complete one:
every run is written into a staging folder beside the results folder first
(`ResultsFolder.staging`), and only then placed (`ResultsFolder.place`): a complete run replaces
the folder's earlier run (its files, not the user's others); a failed or interrupted run
replaces an earlier run only when that one was not complete either, and otherwise goes beside
it, into `<folder>-<status>-<UTC time>`. The folder (and its parent, for the staging folder) is
checked to be writable before the run (`ResultsFolder.prepare`).

Time series columns: time_s; per pantograph k: x_k_m, contact_force_k_N, head_height_k_m,
wire_height_k_m; per support j: support_j_uplift_m; then each `[output] record` variable.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import platform
import shutil
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .. import __version__
from ..analysis.evaluation import evaluate, evaluation_section
from ..analysis.quantities import DEFINITIONS, QUANTITIES, UNITS
from ..master.timeseries import TimeSeries
from ..scenario import Scenario
from .drivers import Outcome
from .plot_helper import HelperFailed, PlotHelper
from .systems import InputError

VERSIONED = ("numpy", "scipy", "pandas", "pyarrow", "matplotlib", "fmpy", "pythonfmu")
RUN_FILES = ("timeseries.csv", "timeseries.parquet", "metrics.json", "run.json",
             "contact_force.png", "heights.png")  # what a run may write


def timeseries_frame(ts: TimeSeries):
    import pandas as pd

    columns = {"time_s": ts.time_s}
    for k in range(ts.x_m.shape[1]):
        columns[f"x_{k + 1}_m"] = ts.x_m[:, k]
        columns[f"contact_force_{k + 1}_N"] = ts.contact_force_N[:, k]
        columns[f"head_height_{k + 1}_m"] = ts.head_height_m[:, k]
        columns[f"wire_height_{k + 1}_m"] = ts.wire_height_m[:, k]
    for j in range(ts.support_uplift_m.shape[1]):
        columns[f"support_{j + 1}_uplift_m"] = ts.support_uplift_m[:, j]
    for name, values in ts.extra.items():  # output.record, by their FMU names
        columns[name] = values
    return pd.DataFrame(columns)


def write_timeseries(ts: TimeSeries, out: Path) -> list[str]:
    frame = timeseries_frame(ts)
    frame.to_csv(out / "timeseries.csv", index=False, float_format="%.10g")
    frame.to_parquet(out / "timeseries.parquet", index=False)
    return ["timeseries.csv", "timeseries.parquet"]


def plot_specs(ts: TimeSeries, scenario: Scenario, metrics: list[dict] | None) -> list[dict]:
    """The run's plots (analysis.plots.draw_plots' specifications): the contact force where the
    evaluation section lies in the line, and the heights."""
    speeds = [e["speed_km_h"] for e in ts.info.get("events", [])
              if "speed_km_h" in e and e.get("in_run", True)]
    speed = " -> ".join(f"{v:g}" for v in [scenario.speed_km_h, *speeds])
    title = f"{scenario.name}: {speed} km/h"
    specs = []
    try:
        section = evaluation_section(ts.support_x_m, scenario.evaluation_spans)
    except ValueError:
        section = None
    if section is not None:
        std = f", std {metrics[0]['std']:.1f} N" if metrics else ""
        specs.append({"kind": "contact_force", "file": "contact_force.png",
                      "title": f"{title}: contact force{std}", "section_m": tuple(section),
                      "cutoff_hz": scenario.cutoff_hz})
    specs.append({"kind": "heights", "file": "heights.png", "title": f"{title}: heights"})
    return specs


def plot_copy(ts: TimeSeries) -> TimeSeries:
    """What the plots read of `ts` (its info the events only, no extra columns): what the plot
    helper is handed."""
    return dataclasses.replace(ts, info={"events": list(ts.info.get("events", []))}, extra={})


def write_plots(ts: TimeSeries, scenario: Scenario, metrics: list[dict] | None,
                out: Path) -> list[str]:
    from ..analysis.plots import draw_plots

    return draw_plots(ts, plot_specs(ts, scenario, metrics), out)


def versions() -> dict[str, str]:
    found = {"ocl_cosim": __version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found


def jsonable(value):
    """JSON-safe copy: non-finite floats as null, numpy values as Python's, others as text."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_json(path: Path, value) -> None:
    path.write_text(json.dumps(jsonable(value), indent=2) + "\n", encoding="utf-8")


class ResultsFolder:
    """Where a run's files go. Call order: `ResultsFolder(path)` -> `prepare()` (before the
    run: raises InputError naming a folder that cannot be written) -> files written into
    `staging` -> `place(status)` -> the folder they are in now (`path`, or one beside it)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.staging: Path | None = None

    def prepare(self) -> None:
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=self.path, prefix=".ocl-write-check-"):
                pass
        except OSError as exc:
            raise InputError(f"--out: cannot write into {self.path}: "
                             f"{exc.strerror or exc}") from None
        try:
            self.staging = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.incoming-",
                                                 dir=self.path.parent))
        except OSError as exc:
            raise InputError(f"--out: cannot write beside {self.path} (in "
                             f"{self.path.parent}): {exc.strerror or exc}") from None

    def previous_status(self) -> str | None:
        """The status of the run the folder holds now (None: no run)."""
        try:
            return json.loads((self.path / "run.json").read_text()).get("status", "unknown")
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return "unreadable"

    def place(self, status: str) -> Path:
        """Moves the staged files to where they belong (see the module's docstring)."""
        target = self.path
        if status != "done" and self.previous_status() == "done":
            stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
            target = self.path.with_name(f"{self.path.name}-{status}-{stamp}")
            target.mkdir(parents=True, exist_ok=True)
        else:
            self._remove_previous_run()
        for item in sorted(self.staging.iterdir()):
            os.replace(item, target / item.name)
        self.discard()
        return target

    def _remove_previous_run(self) -> None:
        try:
            listed = json.loads((self.path / "run.json").read_text()).get("files", [])
        except (OSError, ValueError):
            listed = []
        for name in {*RUN_FILES, *(f for f in listed if isinstance(f, str) and "/" not in f)}:
            (self.path / name).unlink(missing_ok=True)

    def discard(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None


EXIT_CODES = {"done": 0, "failed": 1, "interrupted": 130}


@dataclass
class Written:
    """What `write_run` did: the folder the files are in, the files, the statistics (None
    unless the run is complete), how the run ended and its exit code."""

    folder: Path
    files: list[str]
    metrics: list[dict] | None
    status: str
    code: int
    error: str | None = None
    warnings: list[str] = field(default_factory=list)
    record: dict = field(default_factory=dict)  # run.json's content


def write_run(scenario: Scenario, outcome: Outcome, record: dict, folder: ResultsFolder,
              started: float | None = None, run_ended: float | None = None,
              helper: PlotHelper | None = None) -> Written:
    """Everything the run produced (also after a failure or an interruption), staged and then
    placed; `record` (run.json) gets the run's times, master and files. With `started` (the
    command's start, perf_counter clock) and `run_ended`, command_wall_time_s counts from the
    start to run.json's writing, and record["times_s"] (Job.run's) gets the outputs' time.
    With a `helper` (closed here), the plots are drawn by it while the tables are written, and
    in this process where it fails."""
    try:
        return _write_run(scenario, outcome, record, folder, started, run_ended, helper)
    finally:
        if helper is not None:
            helper.close()


def _write_run(scenario, outcome, record, folder, started, run_ended, helper) -> Written:
    ts, out = outcome.ts, folder.staging
    status, error, metrics, written, warnings = outcome.status, outcome.error, None, [], []
    code = EXIT_CODES[status]
    if status == "done":  # first: the contact force plot's title has the std
        try:
            metrics = evaluate(ts, scenario.evaluation_spans, scenario.cutoff_hz,
                               scenario.speed_m_s)
        except ValueError as exc:
            status, error, code = "failed", f"evaluation: {exc}", 2
    plotted = ts is not None and ts.time_s.size > 1
    if plotted and helper is not None:
        helper.draw(plot_copy(ts), plot_specs(ts, scenario, metrics), out)
    if ts is not None and ts.time_s.size:
        info = dict(ts.info)
        record["master"] = info.pop("master", None)
        record["stepping_wall_time_s"] = info.pop("wall_time_s", None)
        record["simulated_time_s"] = float(ts.time_s[-1])
        record["support_x_m"] = ts.support_x_m
        record["driver_info"] = info
        written += write_timeseries(ts, out)
    if metrics is not None:
        write_json(out / "metrics.json", {
            "scenario": scenario.name, "driver": record["driver"],
            "quantities": QUANTITIES, "units": UNITS, "definitions": DEFINITIONS,
            "evaluation": {"spans": list(scenario.evaluation_spans),
                           "cutoff_hz": scenario.cutoff_hz},
            "pantographs": [{"pantograph": k + 1, **m} for k, m in enumerate(metrics)]})
        written.append("metrics.json")
    drawn = None
    if plotted and helper is not None:
        try:
            drawn = helper.result()
        except HelperFailed as failed:
            record["plot_helper"] = f"failed, plots drawn in the command: {failed}"
    if plotted and drawn is None:
        try:
            drawn = write_plots(ts, scenario, metrics, out)
        except Exception as exc:  # a plot must not cost the results already written
            warnings.append(f"plots not written: {exc}")
            record["plot_error"] = str(exc)
    written += drawn or []
    record["status"] = status
    if error:
        record["error"] = error
    record["finished_utc"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    record["files"] = [*written, "run.json"]
    if started is not None:
        now = time.perf_counter()
        record["command_wall_time_s"] = now - started
        if run_ended is not None and "times_s" in record:
            record["times_s"]["outputs"] = now - run_ended
    write_json(out / "run.json", record)
    placed = folder.place(status)
    return Written(placed, record["files"], metrics, status, code, error, warnings, record)

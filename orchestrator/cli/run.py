"""`ocl-cosim run SCENARIO.toml [--out DIR] [--set KEY=VALUE ...] [--driver DRIVER]`: one run.

The job itself is `runs/job.py`; this module parses the arguments, checks the results folder
before anything runs, turns Ctrl-C and SIGTERM into a clean stop between steps, shows progress
and prints the statistics table.

Exit codes: 0 done; 2 bad input (scenario, --set, pantograph parameters, an unwritable --out, an
FMU that cannot be loaded or rejects its parameters, an evaluation section the run does not
cover); 1 the run or the FMU build failed (what was recorded until then is written); 130
interrupted (Ctrl-C or SIGTERM: what was recorded is written, run.json says "interrupted").
"""

from __future__ import annotations

import math
from pathlib import Path

from ..analysis.quantities import QUANTITIES, UNITS
from ..build.fmus import FmuBuildError
from ..runs.drivers import DRIVERS
from ..runs.fmus import FMU_DIR_ENV
from ..runs.clock import command_started
from ..runs.job import load_job
from ..runs.systems import InputError
from ..scenario import ScenarioError, SetError
from .progress import error, progress_printer, say
from .signals import StopRequest


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="one co-simulation of a scenario",
        description="Run one scenario (FMUs through the fmpy master, or the models in-process), "
                    "print the statistics table and write time series, metrics.json, run.json "
                    "and plots. FMUs come from --fmu-dir, $OCL_COSIM_FMU_DIR or fmus/ and are "
                    "built first when missing or stale.")
    p.add_argument("scenario", type=Path, metavar="SCENARIO.toml", help="the scenario file")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where results go (default results/<scenario name>/)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, e.g. run.speed_km_h=250, "
                        "line.presag_per_mille=0.2, pantograph.1.static_force_N=110 (VALUE is "
                        "TOML; repeatable)")
    p.add_argument("--driver", choices=DRIVERS, default="fmu",
                   help="fmu: Catenary.fmu and Pantograph.fmu through the fmpy master (default); "
                        "in-process: the same master with the FMUs' Python slaves called "
                        "directly (pythonfmu FMUs; for debuggers and profilers); direct: the "
                        "model cores coupled monolithically in-process, no FMI")
    p.add_argument("--fmu-dir", type=Path, default=None, metavar="DIR",
                   help=f"folder of Catenary.fmu and Pantograph.fmu (default ${FMU_DIR_ENV} or "
                        "fmus/ at the repository root)")
    p.set_defaults(handler=main)


def main(args) -> int:
    started = command_started()
    try:
        job = load_job(args.scenario, args.overrides, args.out)
        job.prepare()
    except (ScenarioError, SetError, InputError) as exc:
        error(str(exc))
        return 2
    for w in job.warnings():
        say(f"warning: {w}")
    scenario = job.scenario
    with StopRequest() as stop:
        try:
            written = job.run(args.driver, args.fmu_dir,
                              progress_printer(f"{scenario.name} ({args.driver})"), stop, say,
                              started)
        except FmuBuildError as exc:
            error(f"FMU build: {exc}")
            return 1
        except InputError as exc:
            error(f"{scenario.origin}: {exc}")
            return 2
    for w in written.warnings:
        say(f"warning: {w}")
    files = ", ".join(written.files)
    if written.status != "done":
        error(f"{scenario.origin}: {written.error}")
        say(f"what was recorded is in {written.folder}: {files}")
        if written.folder != job.folder.path:
            say(f"(beside the complete run in {job.folder.path}, which is unchanged)")
        return written.code
    print_table(scenario, written.metrics, written.record)
    print(f"\nresults in {written.folder}: {files}")
    return 0


def print_table(scenario, metrics: list[dict], record: dict) -> None:
    sim = record.get("simulated_time_s", 0.0)
    stepping = record.get("stepping_wall_time_s") or float("nan")
    wall = record.get("command_wall_time_s") or record.get("wall_time_s") or float("nan")
    start = (" at the start" if any(e.get("speed_km_h") for e in
                                    record.get("driver_info", {}).get("events", [])) else "")
    print(f"\n{scenario.name}: {scenario.speed_km_h:g} km/h{start}, driver {record['driver']} "
          f"(master {record.get('master')}), {sim:.3f} s simulated: stepping {stepping:.2f} s "
          f"(real-time factor {sim / stepping:.2f}), whole command {wall:.2f} s"
          f"{_split(record.get('times_s') or {})}")
    reason = record.get("driver_info", {}).get("master_reason")
    if reason:
        print(f"coupling: {record.get('master')}, because {reason}")
    for e in record.get("driver_info", {}).get("events", []):
        what = (f"speed {e['speed_km_h']:g} km/h" if "speed_km_h" in e else
                f"uplift change {e['uplift_change_N']:+g} N (pantographs {e['pantographs']})")
        ramp = f" over {e['ramp_s']:g} s" if e.get("ramp_s") else ""
        late = "" if e.get("in_run", True) else " (after the run's end: not applied)"
        print(f"event at t = {e['time_s']:g} s: {what}{ramp}{late}")
    for k, m in enumerate(metrics):
        pan = scenario.pantographs[k]
        vc = f", v/c = {m['v_over_c']:.3f}" if math.isfinite(m.get("v_over_c", math.nan)) else ""
        if record.get("driver_info", {}).get("events"):
            vc += f" at {m['section_speed_km_h']:.1f} km/h"
        what = pan.get("preset") or Path(pan.get("fmu", "?")).name
        print(f"\npantograph {k + 1} ({what}, offset {pan['offset_m']:g} m): spans "
              f"{m['spans'][0]}-{m['spans'][1]} = x {m['section_m'][0]:g}..{m['section_m'][1]:g} "
              f"m{vc}")
        print(f"  {'quantity':26} {'value':>10}  unit")
        for q in QUANTITIES:
            print(f"  {q:26} {m[q]:10.2f}  {UNITS[q]}")


def _split(times: dict) -> str:
    """What the whole command's time went to besides the stepping (run.json's times_s)."""
    parts = [f"{label} {times[key]:.2f} s" for key, label in
             (("start", "start-up"), ("fmus", "FMUs checked"), ("set_up", "set-up"),
              ("outputs", "files and plots")) if times.get(key) is not None]
    return f" ({', '.join(parts)})" if parts else ""

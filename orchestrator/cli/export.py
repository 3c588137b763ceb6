"""`ocl-cosim export SCENARIO.toml --ssp OUT.ssp [--set KEY=VALUE ...] [--fmu-dir DIR]
[--coupling held|predicted]`: the scenario as an SSP 1.0 archive for other FMI tools (libcosim,
ecos, OMSimulator; `runs/ssp.py` writes it, docs/fmus.md says how to open it).

Exit codes: 0 written; 2 bad input (scenario, --set, a scenario SSP cannot carry, an FMU that
cannot serve); 1 the FMU build failed.
"""

from __future__ import annotations

from pathlib import Path

from ..build.fmus import FmuBuildError
from ..runs.fmus import FMU_DIR_ENV, fmu_dir
from ..runs.ssp import COUPLINGS, ExportError, export_scenario
from ..runs.systems import InputError
from ..scenario import ScenarioError, SetError, load_run_scenario
from .progress import error, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="a scenario as an SSP archive for other FMI tools",
        description="Write the scenario as an SSP 1.0 archive (System Structure and "
                    "Parameterization): Catenary.fmu, Train.fmu (the train's kinematics), the "
                    "pantograph FMUs, their connections and parameter values, the step size "
                    "and the stop time. libcosim, ecos and OMSimulator open it "
                    "(docs/fmus.md). Uplift events cannot be exported.")
    p.add_argument("scenario", type=Path, metavar="SCENARIO.toml", help="the scenario file")
    p.add_argument("--ssp", type=Path, required=True, metavar="OUT.ssp",
                   help="the archive to write (replaced if it exists)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, as for `run` (repeatable)")
    p.add_argument("--fmu-dir", type=Path, default=None, metavar="DIR",
                   help=f"folder of our FMUs (default ${FMU_DIR_ENV} or fmus/ at the repository "
                        "root); built there first when missing or stale")
    p.add_argument("--coupling", choices=COUPLINGS, default="held",
                   help="held: the plain interface (heights and forces; a fixed-step master "
                        "holds them over the step: default); predicted: our pantographs also "
                        "take the catenary's step prediction and the catenary the force rate "
                        "(closer to `ocl-cosim run`, docs/fmus.md)")
    p.set_defaults(handler=main)


def main(args) -> int:
    if args.ssp.suffix.lower() != ".ssp":
        error(f"--ssp {args.ssp}: expected a file name ending in .ssp")
        return 2
    try:
        scenario, _ = load_run_scenario(args.scenario, args.overrides)
        export = export_scenario(scenario, fmu_dir(args.fmu_dir), args.ssp, args.coupling, say)
    except (ScenarioError, SetError, InputError, ExportError) as exc:
        error(f"export: {exc}")
        return 2
    except FmuBuildError as exc:
        error(f"FMU build: {exc}")
        return 1
    except OSError as exc:
        error(f"export: cannot write {args.ssp}: {exc.strerror or exc}")
        return 2
    say(f"{export.path}: {', '.join(export.components)}; {export.connections} connections; "
        f"stop time {export.stop_time_s:g} s in steps of {export.step_s:g} s")
    for note in export.notes:
        say(f"note: {note}")
    return 0

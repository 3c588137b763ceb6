"""Coupling accuracy of the FMU master's algorithms: EN 50318, 300 km/h, spans 5-6.

For each algorithm and macro step, the contact-force standard deviation through Catenary.fmu +
Pantograph.fmu, against the converged value of the direct driver (0.25 ms steps). The catenary
integrates with time_step = the macro step for predicted-implicit (its prediction is for one
macro step) and min(macro step, 1 ms) for the others (implicit included: its catenary sub-steps
inside the macro step with the force interpolated). Prints a markdown table, then the RMS and
largest difference of each algorithm's contact-force series at 1 ms from the monolithic one
(direct driver, same step), x = 30-400 m.

    python docs/scripts/coupling_study.py [ALGORITHM ...]   (default: every algorithm)
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from orchestrator.analysis.evaluation import evaluate
from orchestrator.build.fmus import build_fmus
from orchestrator.cli.progress import progress_printer, say
from orchestrator.master.choice import FMU_ALGORITHMS
from orchestrator.master.execution import Execution
from orchestrator.master.fmu_system import FmuSystem
from orchestrator.runs.drivers import run_scenario
from orchestrator.scenario import scenario_in_code
from orchestrator.slaves.opening import open_slave

V = 300 / 3.6
STEPS_MS = (0.5, 1.0, 2.0, 5.0)


def fmu_run(fmus, catenary_parameters, scenario, label):
    """The scenario through our FMUs with the catenary's own parameters (its integration step
    may differ from the macro step)."""
    system = FmuSystem(open_slave(fmus["Catenary"], "catenary"),
                       [open_slave(fmus["Pantograph"], "pantograph_1")], catenary_parameters,
                       [{"preset": "en50318-2002"}])
    try:
        return Execution(scenario, system).run(progress_printer(label))
    finally:
        system.close()


def main():
    say("building the FMUs ...")
    fmus = build_fmus(Path(tempfile.mkdtemp(prefix="ocl-coupling-")))
    common = dict(speed_m_s=V, start_m=30.0, end_m=570.0)
    line = {"line": "en50318-2002", "element_length_m": 1.0}
    pans = [{"preset": "en50318-2002"}]
    ref = run_scenario(scenario_in_code(catenary=line, pantographs=pans, time_step_s=2.5e-4,
                                        **common), "direct",
                       progress=progress_printer("reference (direct, 0.25 ms)")).ts
    converged = evaluate(ref, (5, 6), 20.0, V)[0]["std"]
    mono = run_scenario(scenario_in_code(catenary=line, pantographs=pans, time_step_s=1e-3,
                                         **common), "direct",
                        progress=progress_printer("monolithic (direct, 1 ms)")).ts
    algorithms = sys.argv[1:] or list(FMU_ALGORITHMS)
    rows, diffs = {}, {}
    n_runs, done = len(algorithms) * len(STEPS_MS), 0
    for algo in algorithms:
        for h_ms in STEPS_MS:
            done += 1
            h = h_ms * 1e-3
            integ = h if algo == "predicted-implicit" else min(h, 1e-3)
            try:
                ts = fmu_run(fmus, {"line": "en50318-2002", "element_length": 1.0,
                                    "time_step": integ},
                             scenario_in_code(catenary=line, pantographs=pans, time_step_s=h,
                                              algorithm=algo, **common),
                             f"run {done}/{n_runs}: {algo}, {h_ms:g} ms")
                rows[algo, h_ms] = evaluate(ts, (5, 6), 20.0, V)[0]["std"]
                if h_ms == 1.0:
                    inside = mono.x_m[:, 0] <= 400.0
                    d = ts.contact_force_N[inside, 0] - mono.contact_force_N[inside, 0]
                    diffs[algo] = (float(np.sqrt(np.mean(d ** 2))), float(np.max(np.abs(d))))
            except Exception as exc:  # an unstable scheme: say so in the table
                rows[algo, h_ms] = f"failed ({type(exc).__name__})"
            print(algo, h_ms, rows[algo, h_ms], flush=True)
    print(f"\nconverged std (direct driver, 0.25 ms): {converged:.3f} N\n")
    print("| algorithm | " + " | ".join(f"{h:g} ms" for h in STEPS_MS) + " |")
    print("|---|" + "---|" * len(STEPS_MS))
    for algo in algorithms:
        cells = []
        for h_ms in STEPS_MS:
            v = rows[algo, h_ms]
            cells.append(f"{v:.2f} ({(v / converged - 1) * 100:+.1f} %)" if isinstance(v, float)
                         else v)
        print(f"| {algo} | " + " | ".join(cells) + " |")
    print("\n| algorithm | RMS [N] | largest [N] |\n|---|---|---|")
    for algo, (rms, big) in diffs.items():
        print(f"| {algo} | {rms:.2f} | {big:.1f} |")


if __name__ == "__main__":
    main()

"""Convergence of the EN 50318 300 km/h case in element length and time step (direct driver).

Prints a markdown table of the contact-force statistics in spans 5-6 for each discretisation and
the change of the standard deviation from the next finer one.

    python docs/scripts/convergence_study.py [--speed KM_H]
"""

import argparse

from orchestrator.analysis.evaluation import evaluate
from orchestrator.cli.progress import progress_printer
from orchestrator.runs.drivers import run_scenario
from orchestrator.scenario import scenario_in_code


def run(speed, h, dt, label):
    scenario = scenario_in_code(catenary={"line": "en50318-2002", "element_length_m": h},
                                pantographs=[{"preset": "en50318-2002"}],
                                speed_m_s=speed / 3.6, start_m=30.0, end_m=570.0,
                                time_step_s=dt)
    outcome = run_scenario(scenario, "direct", progress=progress_printer(label))
    return evaluate(outcome.ts, (5, 6), 20.0, speed / 3.6)[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--speed", type=float, default=300.0)
    args = ap.parse_args()
    plan = [("element", h, 1e-3) for h in (2.0, 1.0, 0.5, 0.25)]
    plan += [("step", 1.0, dt) for dt in (2e-3, 5e-4, 2.5e-4)]
    rows = [(kind, h, dt, run(args.speed, h, dt, f"run {i}/{len(plan)}: element {h:g} m, step "
                                                 f"{dt * 1e3:g} ms"))
            for i, (kind, h, dt) in enumerate(plan, 1)]
    print(f"EN 50318 reference case, {args.speed:g} km/h, spans 5-6\n")
    print("| element [m] | step [ms] | mean [N] | std [N] | max [N] | min [N] | uplift [mm] |")
    print("|---|---|---|---|---|---|---|")
    for _, h, dt, m in rows:
        print(f"| {h:g} | {dt * 1e3:g} | {m['mean']:.2f} | {m['std']:.3f} | {m['actual_max']:.1f} "
              f"| {m['actual_min']:.1f} | {m['max_uplift_at_support_mm']:.2f} |")


if __name__ == "__main__":
    main()

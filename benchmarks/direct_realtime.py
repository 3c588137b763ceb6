"""Real-time factor of the EN 50318 reference case at 300 km/h in the direct (in-process) driver.

Prints simulated time / wall time of the coupled run (catenary form-finding and set-up excluded
and reported apart), one process, one core. Target (PRODUCT.md, through the FMUs): at least 1;
aim for 10.

    python benchmarks/direct_realtime.py [--element-length M] [--time-step S]
"""

import argparse
import time

from orchestrator.master.execution import Execution
from orchestrator.runs.systems import core_system
from orchestrator.scenario import scenario_in_code


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--element-length", type=float, default=1.0)
    ap.add_argument("--time-step", type=float, default=1e-3)
    ap.add_argument("--speed", type=float, default=300.0, help="km/h")
    args = ap.parse_args()
    scenario = scenario_in_code(catenary={"line": "en50318-2002",
                                          "element_length_m": args.element_length},
                                pantographs=[{"preset": "en50318-2002"}],
                                speed_m_s=args.speed / 3.6, start_m=30.0, end_m=570.0,
                                time_step_s=args.time_step)
    t0 = time.perf_counter()
    system, _ = core_system(scenario)
    execution = Execution(scenario, system)
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    ts = execution.run()
    wall = time.perf_counter() - t1
    sim = float(ts.time_s[-1])
    print(f"EN 50318 reference case, {args.speed:g} km/h, elements {args.element_length:g} m, "
          f"step {args.time_step * 1e3:g} ms, {system.catenary.n_dofs} catenary DOFs")
    print(f"set-up (form-finding, factorisation): {setup:.2f} s")
    print(f"simulated {sim:.2f} s in {wall:.2f} s: real-time factor {sim / wall:.2f} "
          f"(target >= 1, aim 10)")


if __name__ == "__main__":
    main()

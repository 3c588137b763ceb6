"""FMI overhead: the EN 50318 300 km/h case through Catenary.fmu + Pantograph.fmu and the fmpy
predicted-implicit master, against the same cores driven in-process by the direct driver.

Prints both wall times (set-up included and excluded, the fastest of --repeat interleaved runs
each, since this machine's speed varies by 10-20 % from minute to minute) and their ratio
(target: at most 1.2), and the real-time factor of the FMU run (target at least 1, aim 10); also
the same FMUs' Python slaves driven in-process (`--driver in-process`), which isolates the cost
of the FMI C layer.
Builds the FMUs into a temporary folder first (not timed).

    python benchmarks/fmu_overhead.py
"""

import argparse
import tempfile
import time
from pathlib import Path

from orchestrator.build.fmus import build_fmus
from orchestrator.runs.drivers import run_scenario
from orchestrator.scenario import scenario_in_code

SPEED = 300 / 3.6


def _keep(best, name, wall, ts):
    if name not in best or wall < best[name][0]:
        best[name] = (wall, ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each, interleaved; the fastest of each is compared")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="ocl-bench-"))
    fmus = build_fmus(out)
    scenario = scenario_in_code(catenary={"line": "en50318-2002", "element_length_m": 1.0},
                                pantographs=[{"preset": "en50318-2002"}], speed_m_s=SPEED,
                                start_m=30.0, end_m=570.0, time_step_s=1e-3)
    best = {}
    for _ in range(args.repeat):  # interleaved, so all see the same machine load
        for name in ("direct", "fmu", "in-process"):
            t0 = time.perf_counter()
            ts = run_scenario(scenario, name, fmus).ts
            _keep(best, name, time.perf_counter() - t0, ts)
    (t_direct, direct), (t_fmu, via) = best["direct"], best["fmu"]
    t_inproc, inproc = best["in-process"]
    sim = float(via.time_s[-1])
    print(f"EN 50318, 300 km/h, {sim:.2f} s simulated, 1 ms steps, 1 m elements")
    print(f"{'':24} {'total [s]':>10} {'stepping [s]':>13} {'real-time factor':>17}")
    for name, total, ts in (("direct (in-process)", t_direct, direct), ("FMUs + fmpy", t_fmu, via),
                            ("FMU slaves in-process", t_inproc, inproc)):
        step = ts.info["wall_time_s"]
        print(f"{name:24} {total:10.2f} {step:13.2f} {sim / step:17.2f}")
    print(f"ratio FMU / direct: {t_fmu / t_direct:.2f} total, "
          f"{via.info['wall_time_s'] / direct.info['wall_time_s']:.2f} stepping (target <= 1.2)")
    print(f"ratio FMU / in-process slaves: "
          f"{via.info['wall_time_s'] / inproc.info['wall_time_s']:.2f} stepping (the cost of the "
          "FMI C layer and ctypes)")


if __name__ == "__main__":
    main()

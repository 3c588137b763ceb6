"""Full against the fast catenaries, modal and moving window (issue 12): real-time factors in the
direct driver, in one process.

For each line (EN 50318:2002, 10 spans of 60 m, and the same design with 20, 40 and 80 spans,
benchmarks/lines/), the EN 50318 pantograph at 300 km/h from x = 30 m to 570 m (6.48 s simulated,
1 ms steps, 1 m elements) runs with the full finite-element catenary and with each fast one
(--models, default modal and window);
printed: set-up time (form-finding, factorisation; for the modal core the modes, computed or read
from the cache, with how long that took), the coupled run's real-time factor (simulated / wall
time, set-up excluded) of both and their ratio, the catenary's CPU time per step inside the
coupled run (its predict, commit and support_uplift calls), and the catenary core's cost per
step alone (the same calls against a prescribed moving force of 120 +- 30 N, which keeps more
droppers slack than a pantograph does), in CPU microseconds of this process (robust to other
jobs on the machine) and as ratios. Pin BLAS to one thread for meaningful figures:

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/fast_catenary.py [--spans 10 20 40]
        [--models modal window] [--cutoff HZ] [--no-cache]
"""

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from catenary_fmu.core import MODAL_CUTOFF_HZ, create_catenary
from orchestrator.master.execution import Execution
from orchestrator.runs.systems import core_system
from orchestrator.scenario import scenario_in_code

HERE = Path(__file__).resolve().parent


def line_for(spans: int) -> str:
    return "en50318-2002" if spans == 10 else str(HERE / "lines" / f"en50318-2002-{spans}-spans.toml")


def coupled(line: str, extra: dict, speed_km_h: float) -> dict:
    scenario = scenario_in_code(catenary={"line": line, "element_length_m": 1.0, **extra},
                                pantographs=[{"preset": "en50318-2002"}],
                                speed_m_s=speed_km_h / 3.6, start_m=30.0, end_m=570.0,
                                time_step_s=1e-3)
    t0 = time.perf_counter()
    system, _ = core_system(scenario)
    execution = Execution(scenario, system)
    setup = time.perf_counter() - t0
    cat, spent = system.catenary, [0.0]
    for name in ("predict", "commit", "support_uplift"):  # the catenary's share of the run
        setattr(cat, name, _timed(getattr(cat, name), spent))
    ts = execution.run()
    sim = float(ts.time_s[-1])
    wall = ts.info["wall_time_s"]
    steps = ts.time_s.size - 1
    return {"setup_s": setup, "rtf": sim / wall, "wall_s": wall, "sim_s": sim,
            "modal": cat.info.get("modal"), "window": cat.info.get("window"), "steps": steps,
            "catenary_us": spent[0] / steps * 1e6}


def _timed(method, spent):
    def call(*args, **kwargs):
        t = time.process_time()
        try:
            return method(*args, **kwargs)
        finally:
            spent[0] += time.process_time() - t
    return call


def core_step_us(line: str, extra: dict, speed_km_h: float, n_steps: int = 1500) -> float:
    """The catenary alone: a 120 N +- 30 N (5 Hz) force moving at the speed from x = 100 m,
    predict + commit + support_uplift per 1 ms step (the calls a driver makes)."""
    cat = create_catenary({"line": line, "element_length_m": 1.0, **extra})
    dt, v = 1e-3, speed_km_h / 3.6
    x = np.array([100.0])
    f = np.array([120.0])
    cat.initialize(x, f)
    t0 = time.process_time()  # CPU time of this process: what other jobs on the machine take
    for i in range(n_steps):  # while it waits for a core does not count
        x1 = x + v * dt
        f1 = np.array([120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * (i + 1) * dt)])
        for k in range(8):
            if cat.commit(cat.predict(dt, x1, f, x), f1, force=k == 7):
                break
        cat.support_uplift()
        x, f = x1, f1
    return (time.process_time() - t0) / n_steps * 1e6


def _describe(name: str, run: dict) -> str:
    if name == "modal":
        m = run["modal"]
        return (f"modal: {m['modes']} coordinates (of {m['fe_dofs']} DOFs), modes "
                f"{m['mode_setup_s']:.2f} s from {m['mode_source'].split(' ')[0]}")
    if name == "window":
        w = run["window"]
        return (f"window: at most {w['coordinates']} coordinates (of {w['fe_dofs']} DOFs), "
                f"{w['windows_made']} windows made, {w['moves']} moves")
    return "full"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spans", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--models", nargs="+", choices=("modal", "window"),
                    default=["modal", "window"], help="fast models run against the full one")
    ap.add_argument("--cutoff", type=float, default=MODAL_CUTOFF_HZ,
                    help=f"modal cut-off frequency, Hz (default {MODAL_CUTOFF_HZ:g})")
    ap.add_argument("--speed", type=float, default=300.0, help="km/h")
    ap.add_argument("--no-cache", action="store_true",
                    help="compute the modes (OCL_COSIM_CACHE=off): shows the eigen set-up time")
    args = ap.parse_args()
    if args.no_cache:
        os.environ["OCL_COSIM_CACHE"] = "off"
    print(f"EN 50318 pantograph at {args.speed:g} km/h, x = 30..570 m, 1 ms steps, 1 m elements; "
          f"modal cut-off {args.cutoff:g} Hz; BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unpinned')}")
    configs = {"full": {}, "modal": {"model": "modal", "modal_cutoff_hz": args.cutoff},
               "window": {"model": "window"}}
    names = ["full", *args.models]
    rows = []
    for spans in args.spans:
        line = line_for(spans)
        print(f"\n{spans} spans ({spans * 60} m)")
        got = {}
        for name in names:
            run = coupled(line, configs[name], args.speed)
            run["alone_us"] = core_step_us(line, configs[name], args.speed)
            got[name] = run
            print(f"  {_describe(name, run)}; set-up {run['setup_s']:.2f} s; coupled real-time "
                  f"factor {run['rtf']:.2f}, catenary {run['catenary_us']:.0f} us per step in "
                  f"it; core alone {run['alone_us']:.0f} us per step", flush=True)
        rows.append((spans, got))
    head = "spans  " + "  ".join(f"{n:>16}" for n in names)
    print("\ncoupled real-time factor (ratio to full)\n" + head)
    for spans, got in rows:
        f = got["full"]["rtf"]
        print(f"{spans:5d}  " + "  ".join(f"{got[n]['rtf']:8.2f} ({got[n]['rtf'] / f:4.1f}x)"
                                          for n in names))
    print("\ncatenary core alone, us per step (full / fast)\n" + head)
    for spans, got in rows:
        f = got["full"]["alone_us"]
        print(f"{spans:5d}  " + "  ".join(
            f"{got[n]['alone_us']:8.0f} ({f / got[n]['alone_us']:4.1f}x)" for n in names))


if __name__ == "__main__":
    main()

"""FMI overhead: the EN 50318 300 km/h case through Catenary.fmu + Pantograph.fmu and the fmpy
master, the same FMUs' Python slaves driven in-process, and the model cores driven directly.

Per driver it prints the stepping cost per step in microseconds of CPU time (this process's,
BLAS pinned to one thread; the machine is shared, so CPU time, not wall time, and the fastest of
--repeat interleaved runs), the real-time factor that cost gives, and the layers of a step:

- catenary core: the catenary's own predict / commit / support uplift, timed inside the direct
  run (the FMU does the same work per step);
- FMI layer: FMU driver minus in-process driver (ctypes, fmpy and pythonfmu's C wrapper);
- master + pantograph + FMI: FMU driver minus the catenary core (what this benchmark's issue
  holds to <= 60 us per step).

`--compare PATH` runs the same measurement with the code of another checkout (a git worktree of
main, say) in a second process, interleaved run by run with this one, and prints both and the
change. FMUs are built into a temporary folder first (not timed).

    python benchmarks/fmu_overhead.py [--model modal|full] [--repeat 3] [--compare ../wt-main]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: before numpy is imported

SPEED = 300 / 3.6
DRIVERS = ("direct", "in-process", "fmu")
ROOT = Path(__file__).resolve().parents[1]


def _scenario(model: str, end_m: float):
    from orchestrator.scenario import scenario_in_code

    return scenario_in_code(catenary={"line": "en50318-2002", "element_length_m": 1.0,
                                      "model": model},
                            pantographs=[{"preset": "en50318-2002"}], speed_m_s=SPEED,
                            start_m=30.0, end_m=end_m, time_step_s=1e-3)


def _timed_catenary(catenary, spent: list) -> None:
    """The core's per-step methods timed (CPU) into spent[0]."""
    for name in ("predict", "commit", "support_uplift", "step"):
        method = getattr(catenary, name, None)
        if method is None:
            continue

        def timed(*args, _method=method, **kwargs):
            c0 = time.process_time()
            try:
                return _method(*args, **kwargs)
            finally:
                spent[0] += time.process_time() - c0

        setattr(catenary, name, timed)


def _one_run(scenario, driver: str, fmus) -> dict:
    """One run: CPU and wall time of the stepping loop per step; the catenary core's share
    (direct driver only)."""
    from orchestrator.master.execution import Execution
    from orchestrator.runs.systems import core_system, fmu_system

    spent = [0.0]
    if driver == "direct":
        system, _ = core_system(scenario)
        _timed_catenary(system.catenary, spent)
    else:
        system, _ = fmu_system(scenario, fmus, in_process=driver == "in-process")
    try:
        execution = Execution(scenario, system)
        c0, t0 = time.process_time(), time.perf_counter()
        ts = execution.run()
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    finally:
        system.close()
    n = len(ts.time_s) - 1
    out = {"cpu_us": 1e6 * cpu / n, "wall_us": 1e6 * wall / n, "steps": n,
           "simulated_s": float(ts.time_s[-1]), "master": ts.info.get("master", "")}
    if driver == "direct":
        out["catenary_us"] = 1e6 * spent[0] / n
    return out


def worker(model: str, end_m: float) -> None:
    """Reads one line per repetition on stdin, answers one JSON line of every driver's run."""
    import tempfile

    from orchestrator.build.fmus import build_fmus

    fmus = build_fmus(tempfile.mkdtemp(prefix="ocl-bench-"))
    scenario = _scenario(model, end_m)
    _one_run(_scenario(model, 60.0), "direct", fmus)  # the modes' cache, imports: not timed
    print(json.dumps({"ready": True}), flush=True)
    for _ in sys.stdin:
        print(json.dumps({d: _one_run(scenario, d, fmus) for d in DRIVERS}), flush=True)


class _Worker:
    def __init__(self, root: Path, args):
        env = dict(os.environ, PYTHONPATH=str(root))
        self.root = root
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", "--model", args.model,
             "--end-m", str(args.end_m)], cwd=root, env=env, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True)
        self._read()

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"the benchmark worker of {self.root} stopped (see its messages)")
        return json.loads(line)

    def run(self) -> dict:
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def _best(runs: list[dict]) -> dict:
    best = {d: min(r[d]["cpu_us"] for r in runs) for d in DRIVERS}
    best["catenary"] = min(r["direct"]["catenary_us"] for r in runs)
    best["simulated_s"] = runs[0]["fmu"]["simulated_s"]
    best["master"] = runs[0]["fmu"]["master"]
    best["fmi_layer"] = best["fmu"] - best["in-process"]
    best["overhead"] = best["fmu"] - best["catenary"]
    return best


def _table(name: str, b: dict) -> list[str]:
    rows = [f"{name}: EN 50318 300 km/h, {b['simulated_s']:.2f} s simulated, 1 ms steps "
            f"(FMU master: {b['master']})",
            f"  {'':30} {'us/step (CPU)':>14} {'real-time factor':>17}"]
    for label, key in (("direct (model cores)", "direct"), ("FMU slaves in-process", "in-process"),
                       ("FMUs + fmpy", "fmu")):
        rows.append(f"  {label:30} {b[key]:14.1f} {1e6 * 1e-3 / b[key]:17.2f}")
    rows += [f"  {'catenary core (in direct)':30} {b['catenary']:14.1f}",
             f"  {'FMI layer (fmu - in-process)':30} {b['fmi_layer']:14.1f}",
             f"  {'master + pantograph + FMI':30} {b['overhead']:14.1f}   (fmu - catenary "
             "core; target <= 60)"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each driver, interleaved; the fastest of each is reported")
    ap.add_argument("--model", choices=("modal", "full"), default="modal",
                    help="the catenary model (default modal: the fast path)")
    ap.add_argument("--end-m", type=float, default=570.0,
                    help="where the run ends (default 570 m: the whole EN 50318 run)")
    ap.add_argument("--compare", type=Path, metavar="PATH",
                    help="also measure the code of this checkout (e.g. a worktree of main), "
                         "interleaved with this one")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args.model, args.end_m)
    if args.repeat < 1:
        ap.error("--repeat: expected at least 1")
    if args.compare is not None and not (args.compare / "orchestrator").is_dir():
        ap.error(f"--compare: {args.compare} is not a checkout of ocl-cosim (no orchestrator/)")
    roots = {"this": ROOT} | ({"compare": args.compare.resolve()} if args.compare else {})
    print(f"building FMUs and warming up ({', '.join(str(r) for r in roots.values())}) ...",
          file=sys.stderr, flush=True)
    workers = {name: _Worker(root, args) for name, root in roots.items()}
    runs: dict[str, list] = {name: [] for name in roots}
    try:
        for rep in range(args.repeat):
            for name, w in workers.items():  # interleaved: both see the same machine load
                runs[name].append(w.run())
            print(f"  repetition {rep + 1}/{args.repeat} done", file=sys.stderr, flush=True)
    finally:
        for w in workers.values():
            w.close()
    best = {name: _best(r) for name, r in runs.items()}
    if args.json:
        print(json.dumps({name: {"root": str(roots[name]), **b} for name, b in best.items()},
                         indent=1))
        return
    print("\n".join(_table(f"this checkout ({ROOT})", best["this"])))
    if "compare" in best:
        print("\n".join(_table(f"compared with {roots['compare']}", best["compare"])))
        a, b = best["this"], best["compare"]
        print("change (this / compared):")
        for key, label in (("direct", "direct"), ("in-process", "in-process"), ("fmu", "FMUs"),
                           ("overhead", "master + pantograph + FMI"),
                           ("fmi_layer", "FMI layer")):
            print(f"  {label:30} {b[key]:8.1f} -> {a[key]:8.1f} us/step "
                  f"({a[key] / b[key]:.2f}x)" if b[key] > 0 else f"  {label}: -")


if __name__ == "__main__":
    main()

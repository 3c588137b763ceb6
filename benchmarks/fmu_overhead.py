"""FMI overhead: the EN 50318 300 km/h case through Catenary.fmu + Pantograph.fmu and the fmpy
master, the same FMUs' Python slaves driven in-process, and the model cores driven directly.

Per driver it prints the stepping cost per step in microseconds of CPU time (this process's,
BLAS pinned to one thread; the machine is shared, so CPU time, not wall time, and the fastest of
--repeat interleaved runs), the real-time factor that cost gives, and the layers of a step:

- catenary core: the catenary model's own methods (predict, commit, refine, step, support
  uplift, wire heights, states), timed inside each run (the FMU's Python runs in this process,
  so its bundled core is timed where it runs);
- the rest: master, pantograph, the slave adapters and, through fmpy, the FMI layer;
- FMI layer: the rest of the FMU driver minus the rest of the in-process driver (ctypes, fmpy
  and pythonfmu's C wrapper; the issue asks for it in microseconds);
- master + pantograph + FMI: the rest of the FMU driver (the issue's target: <= 60 us);
- FMI layer by call: the calls of a step (a set, a doStep and a get per FMU) timed one by one
  through fmpy and in-process after a short run, the difference summed per step: robust where
  the difference of two whole runs drowns in the machine's noise.

Only the stepping is timed (from the end of the first step to the last, by the progress
callback): the static start and, for the FMUs, the line's set-up inside initialisation are not.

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


CORE_METHODS = ("predict", "commit", "refine", "step", "support_uplift", "wire_height",
                "wire_velocity", "get_state", "set_state")
_spent = [0.0]  # CPU seconds inside the catenary model core (outermost calls only)
_depth = [0]


def _timed(method):
    def timed(*args, **kwargs):
        if _depth[0]:
            return method(*args, **kwargs)
        _depth[0] = 1
        c0 = time.process_time()
        try:
            return method(*args, **kwargs)
        finally:
            _spent[0] += time.process_time() - c0
            _depth[0] = 0
    timed.ocl_timed = True
    return timed


def _time_catenary_classes(classes) -> None:
    """Times the catenary core's per-step methods on `classes` and their bases (once per
    class object)."""
    for cls in {c for k in classes for c in k.__mro__}:
        for name in CORE_METHODS:
            method = cls.__dict__.get(name)
            if callable(method) and not getattr(method, "ocl_timed", False):
                setattr(cls, name, _timed(method))


def _bundled_core_classes() -> list:
    """The catenary core classes of the FMU's bundled copy of catenary_fmu, as loaded now: the
    FMU's Python runs in this process (both through fmpy and in-process), so its core is timed
    inside the very run it is part of. A new extraction may import the copy afresh: called
    after every FMU is opened."""
    names = {"ocl_catenary_core.dynamics": "CatenaryDynamics",
             "ocl_catenary_core.modal": "ModalCatenaryDynamics"}
    found = [getattr(sys.modules[m], c) for m, c in names.items() if m in sys.modules]
    if not found:
        raise SystemExit("the FMU's catenary core (ocl_catenary_core) is not loaded")
    return found


def _one_run(scenario, driver: str, fmus) -> dict:
    """One run: CPU and wall time of the stepping loop per step, and the catenary model core's
    share of the CPU time, timed inside the run."""
    from orchestrator.master.execution import Execution
    from orchestrator.runs.systems import core_system, fmu_system

    if driver == "direct":
        system, _ = core_system(scenario)
        _time_catenary_classes([type(system.catenary)])
    else:
        system, _ = fmu_system(scenario, fmus, in_process=driver == "in-process")
        _time_catenary_classes(_bundled_core_classes())
    try:
        execution = Execution(scenario, system)
        marks = []  # (CPU, wall, core) after the first step and at the end: the stepping only

        def progress(fraction):
            marks.append((time.process_time(), time.perf_counter(), _spent[0]))

        ts = execution.run(progress)
    finally:
        system.close()
    (c0, t0, s0), (c1, t1, s1) = marks[0], marks[-1]
    cpu, wall, n = c1 - c0, t1 - t0, len(ts.time_s) - 2
    _spent[0] = s1 - s0
    return {"cpu_us": 1e6 * cpu / n, "wall_us": 1e6 * wall / n, "steps": n,
            "catenary_us": 1e6 * _spent[0] / n, "simulated_s": float(ts.time_s[-1]),
            "master": ts.info.get("master", "")}


def fmi_calls(model: str, fmus, calls: int = 2000) -> dict:
    """The FMI layer per call, robust to the machine's load: the calls a predicted-implicit
    step makes (the catenary's input set and answer get, the pantograph's set, get and doStep),
    each timed over `calls` calls after a short run, through fmpy and in-process; the layer is
    the difference. The catenary's doStep is counted at the pantograph's wrapper cost (the same
    C path; its own step is the catenary core's)."""
    import timeit

    from orchestrator.master.execution import Execution
    from orchestrator.runs.systems import fmu_system

    scenario = _scenario(model, 40.0)
    per_call = {}
    for driver in ("fmu", "in-process"):
        system, _ = fmu_system(scenario, fmus, in_process=driver == "in-process")
        try:
            Execution(scenario, system).run()
            cat, pan = system.cat, system.pans[0]
            supports = [f"support_{j + 1}.uplift" for j in range(system.n_supports)]
            set_cat = cat.fast(["pantograph_1.x", "pantograph_1.speed", "pantograph_1.force",
                                "pantograph_1.force_rate"])[0]
            get_cat = cat.fast(["pantograph_1.wire_height", "pantograph_1.wire_velocity",
                                "pantograph_1.wire_height_free", "pantograph_1.compliance_1"]
                               + supports)[1]
            set_pan = pan.fast(["wire_height", "wire_velocity", "speed", "wire_height_free",
                                "wire_compliance"])[0]
            get_pan = pan.fast(["contact_force", "head_height"])[1]
            x = float(system.support_x_m[0]) + 40.0
            cat_in, pan_in = [x, SPEED, 120.0, 0.0], [5.3, 0.0, SPEED, 5.3, 0.0]
            set_pan(pan_in)
            t = [0.0]

            def step():
                pan.raw_step(t[0], 1e-3)
                t[0] += 1e-3

            timed = {"catenary set": lambda: set_cat(cat_in), "catenary get": get_cat,
                     "pantograph set": lambda: set_pan(pan_in), "pantograph get": get_pan,
                     "pantograph doStep": step}
            per_call[driver] = {name: 1e6 * min(timeit.repeat(fn, number=calls, repeat=3)) / calls
                                for name, fn in timed.items()}
        finally:
            system.close()
    layer = {name: per_call["fmu"][name] - per_call["in-process"][name]
             for name in per_call["fmu"]}
    layer["per step"] = sum(layer.values()) + layer["pantograph doStep"]  # + the catenary's
    return {"per_call": per_call, "layer": layer}


def worker(model: str, end_m: float) -> None:
    """Reads one line per repetition on stdin, answers one JSON line of every driver's run."""
    import tempfile

    from orchestrator.build.fmus import build_fmus

    try:  # the slots a run of this checkout builds (one per pantograph; before, at least 2)
        from orchestrator.runs.fmus import slot_count
        slots = slot_count(1)
    except ImportError:
        slots = 2
    fmus = build_fmus(tempfile.mkdtemp(prefix="ocl-bench-"), slots=slots)
    scenario = _scenario(model, end_m)
    warm = _scenario(model, 60.0)
    for driver in DRIVERS:  # the modes' cache, imports: not timed
        _one_run(warm, driver, fmus)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:  # one driver's run per line, or the FMI calls
        what = line.strip()
        print(json.dumps(fmi_calls(model, fmus) if what == "calls"
                         else _one_run(scenario, what, fmus)), flush=True)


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

    def run(self, driver: str) -> dict:
        self.proc.stdin.write(driver + "\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def _best(runs: list[dict]) -> dict:
    """The fastest of the repetitions, per driver: the whole step, the catenary core inside
    it and the rest (master, pantograph, slave adapters, FMI layer)."""
    best = {"simulated_s": runs[0]["fmu"]["simulated_s"], "master": runs[0]["fmu"]["master"]}
    for d in DRIVERS:
        best[d] = min(r[d]["cpu_us"] for r in runs)
        best[d + " catenary"] = min(r[d]["catenary_us"] for r in runs)
        best[d + " rest"] = min(r[d]["cpu_us"] - r[d]["catenary_us"] for r in runs)
    best["fmi_layer"] = best["fmu rest"] - best["in-process rest"]
    return best


def _table(name: str, b: dict) -> list[str]:
    rows = [f"{name}: EN 50318 300 km/h, {b['simulated_s']:.2f} s simulated, 1 ms steps "
            f"(FMU master: {b['master']})",
            f"  {'us per step (CPU)':30} {'whole step':>11} {'catenary core':>14} "
            f"{'the rest':>9} {'real-time factor':>17}"]
    for label, key in (("direct (model cores)", "direct"), ("FMU slaves in-process", "in-process"),
                       ("FMUs + fmpy", "fmu")):
        rows.append(f"  {label:30} {b[key]:11.1f} {b[key + ' catenary']:14.1f} "
                    f"{b[key + ' rest']:9.1f} {1e3 / b[key]:17.2f}")
    c = b["fmi_calls"]
    rows += [f"  FMI layer (the rest, fmu - in-process): {b['fmi_layer']:.1f} us per step",
             "  FMI layer by call (fmu - in-process, us per call): " + ", ".join(
                 f"{k} {c['per_call']['fmu'][k]:.1f} - {c['per_call']['in-process'][k]:.1f}"
                 for k in c["per_call"]["fmu"]),
             f"  FMI layer per step from the calls (a set, a doStep, a get per FMU): "
             f"{b['fmi_layer_calls']:.1f} us",
             f"  master + pantograph + FMI (the rest of the FMU step): {b['fmu rest']:.1f} us "
             "per step (target <= 60)"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5,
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
    calls: dict[str, dict] = {}
    try:
        for rep in range(args.repeat):
            results = {name: {} for name in workers}
            for driver in DRIVERS:  # interleaved run by run: both see the same machine load
                for name, w in workers.items():
                    results[name][driver] = w.run(driver)
            for name in workers:
                runs[name].append(results[name])
        for name, w in workers.items():
            calls[name] = w.run("calls")
            print(f"  repetition {rep + 1}/{args.repeat} done", file=sys.stderr, flush=True)
    finally:
        for w in workers.values():
            w.close()
    best = {name: _best(r) for name, r in runs.items()}
    for name in best:
        best[name]["fmi_calls"] = calls[name]
        best[name]["fmi_layer_calls"] = calls[name]["layer"]["per step"]
    if args.json:
        print(json.dumps({name: {"root": str(roots[name]), **b} for name, b in best.items()},
                         indent=1))
        return
    print("\n".join(_table(f"this checkout ({ROOT})", best["this"])))
    if "compare" in best:
        print("\n".join(_table(f"compared with {roots['compare']}", best["compare"])))
        a, b = best["this"], best["compare"]
        print("change (this / compared):")
        for key, label in (("direct", "direct, whole step"), ("in-process", "in-process, whole"),
                           ("fmu", "FMUs, whole step"), ("fmu catenary", "FMUs, catenary core"),
                           ("fmu rest", "master + pantograph + FMI"),
                           ("direct rest", "direct, the rest"), ("fmi_layer", "FMI layer"),
                           ("fmi_layer_calls", "FMI layer, by call")):
            print(f"  {label:30} {b[key]:8.1f} -> {a[key]:8.1f} us/step"
                  + (f" ({a[key] / b[key]:.2f}x)" if b[key] > 0 else ""))

if __name__ == "__main__":
    main()

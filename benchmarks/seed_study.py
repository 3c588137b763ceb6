"""The seed pre-sag study's wall time with the full and the modal catenary, in one command
(issue 12: today's 72-run grid, scenarios/sweeps/seed-presag.toml, is the target's yardstick).

Runs the grid as sweeps (direct driver, the given number of worker processes) once with
`run.catenary_model = "full"` and once with `"modal"`, each into its own temporary folder, and
prints both wall times, their ratio and, for the modal path, how much of it the modes took (the
eigen-analysis of each distinct line, one per tension class and pre-sag; cached on disk in
$OCL_COSIM_CACHE, so a second modal pass shows the cached cost: --modal-twice).

    OPENBLAS_NUM_THREADS=1 python benchmarks/seed_study.py [--grid quick|seed] [--workers 2]
        [--modal-twice] [--no-full] [--cold] [--compare ../checkout-before]
    (OCL_COSIM_NUMBA=0: the workers' modal step without its compiled kernels)

--compare PATH: then the same command with the code of another checkout (its own
benchmarks/seed_study.py, with PYTHONPATH=PATH so that its workers import its packages, not the
installed ones), and the ratio of the modal passes: the machine's speed moves from night to
night, so only figures of one command compare.

--cold: an empty cache of this command's own (a new temporary OCL_COSIM_CACHE, which the
workers inherit): the first time on a machine, the eigen-analyses and the kernels' compilation
included; with --modal-twice the second modal pass then shows the same grid cached.
--grid quick: base class, 200 and 330 km/h, pre-sag 0 / 0.2 / 0.5 (6 runs, a few minutes);
--grid seed: the shipped study file's 72 runs (about 14 min with the full model on 2 cores).
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# this checkout's packages, for this process and its workers (not whichever is installed)
sys.path.insert(0, str(ROOT))
os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get(
    "PYTHONPATH")])])

from catenary_fmu import modal_kernels  # noqa: E402
from orchestrator.studies.sweep import Sweep, load_sweep, run_sweep  # noqa: E402


def grid(name: str) -> Sweep:
    if name == "seed":
        return load_sweep(ROOT / "scenarios" / "sweeps" / "seed-presag.toml")
    return Sweep(name="seed-quick", origin="benchmark", base=ROOT / "scenarios" / "seed-base-330.toml",
                 driver="direct", axes=(("run.speed_km_h", (200.0, 330.0)),
                                        ("line.presag_per_mille", (0.0, 0.2, 0.5))))


def timed(sweep: Sweep, model: str, workers: int) -> tuple[float, list[dict]]:
    axes = tuple(a for a in sweep.axes if a[0] != "run.catenary_model")  # the file's choice
    s = Sweep(name=f"{sweep.name}-{model}", origin=sweep.origin, base=sweep.base,
              driver=sweep.driver, axes=(*axes, ("run.catenary_model", (model,))))
    out = Path(tempfile.mkdtemp(prefix=f"ocl-seed-bench-{model}-"))
    t0 = time.perf_counter()
    rows = run_sweep(s, out, workers, say=lambda m: None)
    return time.perf_counter() - t0, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", choices=("quick", "seed"), default="quick")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--modal-twice", action="store_true",
                    help="run the modal pass again with the modes cached")
    ap.add_argument("--cold", action="store_true",
                    help="start from an empty temporary mode cache (the first time on a machine)")
    ap.add_argument("--no-full", action="store_true",
                    help="only the modal pass(es): no full pass, no ratio")
    ap.add_argument("--compare", type=Path, metavar="PATH",
                    help="then the same with the code of this checkout (e.g. a worktree of main)")
    args = ap.parse_args()
    if args.compare is not None and not (args.compare / "benchmarks" / "seed_study.py").is_file():
        ap.error(f"--compare: {args.compare} is not a checkout of ocl-cosim (no "
                 "benchmarks/seed_study.py)")
    cache = os.environ.get("OCL_COSIM_CACHE")
    mine = run(args)
    if args.compare is None:
        return
    other = args.compare.resolve()
    print(f"\nthe same with {other}:", flush=True)
    argv = [sys.executable, str(other / "benchmarks" / "seed_study.py"), "--grid", args.grid,
            "--workers", str(args.workers)] + [f"--{k.replace('_', '-')}" for k in
                                               ("modal_twice", "cold", "no_full")
                                               if getattr(args, k)]
    env = {k: v for k, v in os.environ.items() if k != "OCL_COSIM_CACHE"}
    if cache is not None:
        env["OCL_COSIM_CACHE"] = cache
    env["PYTHONPATH"] = os.pathsep.join([str(other), *filter(None, [env.get("PYTHONPATH")])])
    done = subprocess.run(argv, env=env, cwd=other, capture_output=True, text=True)
    print(done.stdout.rstrip())
    if done.returncode:
        sys.exit(f"--compare: the other checkout's command failed:\n{done.stderr[-2000:]}")
    theirs = [float(t) for t in re.findall(r"^modal.*?:\s+([0-9.]+) s wall", done.stdout, re.M)]
    for k, (a, b) in enumerate(zip(mine, theirs)):
        print(f"modal{' (modes cached)' if k else ''}: this {a:.1f} s, compared {b:.1f} s: "
              f"this / compared {a / b:.2f}x")


def run(args) -> list[float]:
    """This checkout's passes, printed; the modal passes' wall times."""
    if args.cold:
        os.environ["OCL_COSIM_CACHE"] = tempfile.mkdtemp(prefix="ocl-seed-bench-cache-")
    sweep = grid(args.grid)
    n = len(sweep.points())
    print(f"seed study grid {args.grid!r}: {n} runs, {args.workers} workers, BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unpinned')}, mode cache "
          f"{os.environ.get('OCL_COSIM_CACHE', '~/.cache/ocl-cosim')}")
    print(f"compiled modal kernels in the workers (OCL_COSIM_NUMBA): "
          f"{os.environ.get(modal_kernels.SWITCH, 'unset: on, as every sweep worker sets it')}")
    if not args.no_full:
        t_full, rows_full = timed(sweep, "full", args.workers)
    passes = [timed(sweep, "modal", args.workers)]
    if args.modal_twice:
        passes.append(timed(sweep, "modal", args.workers))
    if args.no_full:
        for k, (t, rows) in enumerate(passes):
            ok = sum(r.get("status") == "ok" for r in rows)
            print(f"modal{' (modes cached)' if k else ''}: {t:8.1f} s wall ({ok}/{n} ok)",
                  flush=True)
        return [t for t, _ in passes]
    ok = sum(r.get("status") == "ok" for r in rows_full)
    print(f"full:  {t_full:8.1f} s wall ({ok}/{n} ok)")
    for k, (t, rows) in enumerate(passes):
        print(f"modal{' (modes cached)' if k else ''}: {t:8.1f} s wall, ratio full / modal "
              f"{t_full / t:.2f}; largest differences modal - full over the grid: "
              + _differences(rows_full, rows), flush=True)
    return [t for t, _ in passes]


def _differences(rows_a, rows_b) -> str:
    """The largest difference of each EN 50367 statistic between two passes' rows (std in %
    of the first, uplift in mm, the others in N), over the points both ran."""
    worst: dict[str, float] = {}
    for a, b in zip(rows_a, rows_b):
        if not a.get("status") == b.get("status") == "ok":
            continue
        for q, va in a["metrics"][0].items():
            vb = b["metrics"][0][q]
            if isinstance(va, bool) or not isinstance(va, (int, float)):
                continue
            d = 100.0 * (vb - va) / va if q == "std" else vb - va
            if abs(d) > abs(worst.get(q, 0.0)):
                worst[q] = d
    units = {"std": " %", "max_uplift_at_support_mm": " mm"}
    return ", ".join(f"{q} {d:+.2f}{units.get(q, ' N')}" for q, d in worst.items())

if __name__ == "__main__":
    main()

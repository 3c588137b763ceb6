"""The whole command's time: `ocl-cosim run` of the EN 50318 300 km/h scenario as a user runs it
(a new process each time: interpreter, imports, FMUs loaded, models made, static start, stepping,
time series, statistics, plots, exit), beside its stepping time, from this checkout and,
interleaved run by run, from another one (`--compare PATH`, a git worktree of main, say).

Per catenary model it prints the process's wall time measured from outside, the command's own
report (run.json: command_wall_time_s and its split, where the checkout records them), the
stepping time and the real-time factors of both, the fastest of --repeat runs, and the ratio of
the two checkouts. FMUs are built into a temporary folder per checkout and the modes' cache is
warmed by a first run of each (neither is timed).

    OPENBLAS_NUM_THREADS=1 python benchmarks/command_time.py [--models full modal]
        [--driver fmu|direct] [--repeat 3] [--compare ../wt-before]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "scenarios/en50318-2002-300.toml"


def one_run(root: Path, model: str, driver: str, fmu_dir: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    argv = [sys.executable, "-m", "orchestrator.cli", "run", SCENARIO, "--driver", driver,
            "--out", str(out), "--fmu-dir", str(fmu_dir), "--set",
            f"run.catenary_model={model}"]
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{root}: {' '.join(argv[1:])} failed:\n{done.stderr[-2000:]}")
    record = json.loads((out / "run.json").read_text())
    return {"process_s": wall, "reported_s": record.get("command_wall_time_s"),
            "stepping_s": record["stepping_wall_time_s"], "times_s": record.get("times_s"),
            "simulated_s": record["simulated_time_s"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["full", "modal"],
                    choices=["full", "modal", "window"])
    ap.add_argument("--driver", default="fmu", choices=["fmu", "direct", "in-process"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare", type=Path, metavar="PATH")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat: expected at least 1")
    if args.compare is not None and not (args.compare / "orchestrator").is_dir():
        ap.error(f"--compare: {args.compare} is not a checkout of ocl-cosim (no orchestrator/)")
    roots = {"this": ROOT} | ({"compare": args.compare.resolve()} if args.compare else {})
    tmp = Path(tempfile.mkdtemp(prefix="ocl-command-"))
    best: dict = {}
    for model in args.models:
        for name, root in roots.items():  # FMUs built, modes cached: not timed
            one_run(root, model, args.driver, tmp / f"fmus-{name}", tmp / f"out-{name}")
        runs: dict[str, list] = {name: [] for name in roots}
        for rep in range(args.repeat):
            for name, root in roots.items():  # interleaved: both see the same machine load
                runs[name].append(one_run(root, model, args.driver, tmp / f"fmus-{name}",
                                          tmp / f"out-{name}"))
            print(f"  {model}: repetition {rep + 1}/{args.repeat}", file=sys.stderr, flush=True)
        for name, r in runs.items():
            fastest = min(r, key=lambda x: x["process_s"])
            best[(model, name)] = {**fastest, "stepping_s": min(x["stepping_s"] for x in r)}
    print(f"EN 50318 300 km/h, driver {args.driver}, BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', '1')}, fastest of {args.repeat}")
    for model in args.models:
        for name, root in roots.items():
            b = best[(model, name)]
            sim = b["simulated_s"]
            split = ""
            if b.get("times_s"):
                split = ", ".join(f"{k} {v:.2f}" for k, v in b["times_s"].items()
                                  if v is not None)
            print(f"  {model:6} {name:8} process {b['process_s']:6.2f} s "
                  f"({sim / b['process_s']:.2f}x real time), stepping {b['stepping_s']:5.2f} s "
                  f"({sim / b['stepping_s']:.2f}x), reported "
                  f"{b['reported_s'] if b['reported_s'] is None else round(b['reported_s'], 2)}"
                  f" s{f' ({split})' if split else ''}  [{root}]")
        if "compare" in roots:
            a, c = best[(model, "this")], best[(model, "compare")]
            print(f"  {model:6} compare / this: whole command "
                  f"{c['process_s'] / a['process_s']:.2f}x, "
                  f"stepping {c['stepping_s'] / a['stepping_s']:.2f}x")


if __name__ == "__main__":
    main()

"""Sweep throughput with 1 and 2 worker processes (target: at least 1.8 x on 2 cores).

Runs the same 8-run grid (EN 50318 line, short runs over span 2, direct driver) with --workers 1
and --workers 2 into fresh folders and prints runs per second and their ratio.

    python benchmarks/sweep_throughput.py
"""

import tempfile
import time
from pathlib import Path

from orchestrator.studies.sweep import load_sweep, run_sweep

BASE = """
[line]
preset = "en50318-2002"
[[pantograph]]
preset = "en50318-2002"
[run]
speed_km_h = 300.0
start_m = 55.0
end_m = 125.0
element_length_m = 1.0
[evaluation]
spans = [2, 2]
"""
SWEEP = """
[sweep]
name = "throughput"
base = "base.toml"
driver = "direct"
[axes]
"run.speed_km_h" = [240.0, 260.0, 280.0, 300.0]
"line.presag_per_mille" = [0.0, 0.5]
"""


def main():
    root = Path(tempfile.mkdtemp(prefix="ocl-sweep-bench-"))
    (root / "base.toml").write_text(BASE)
    (root / "sweep.toml").write_text(SWEEP)
    sweep = load_sweep(root / "sweep.toml")
    n = len(sweep.points())
    rate = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        run_sweep(sweep, root / f"out{workers}", workers, say=lambda *a, **k: None)
        rate[workers] = n / (time.perf_counter() - t0)
        print(f"{workers} worker(s): {n} runs, {rate[workers]:.2f} runs/s")
    print(f"throughput ratio 2 / 1 workers: {rate[2] / rate[1]:.2f} (target >= 1.8)")


if __name__ == "__main__":
    main()

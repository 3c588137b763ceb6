"""One step of the catenary core (issue 12), modal (default) or full (`--model full`): the fast
step against the step it replaced, in one process.

For each line (the EN 50318:2002 design with 5 spans: one window's size of the moving modal
window, m ~ 1,050 coordinates, 45 droppers; with 10 spans: today's EN 50318 line, m ~ 2,100,
90 droppers; optionally 20 and 40), the modal core alone is stepped against prescribed moving
forces, one pantograph (120 N +- 30 N at 5 Hz, 300 km/h: keeps about one dropper slack, as a
pantograph does) or two 40 m apart: predict + commit (with the active-set retries) +
support_uplift per 1 ms step, the calls a driver makes. Both cores are built from one form-found
line and run alternately, several times; printed: the CPU time per step (time.process_time of
this process: robust to other jobs on the machine, not to their use of the caches) of the fast
step and of the reference (modal_reference.py; for the full model dynamics_reference.py, the step
of commit cd6d264), as the median over the runs and as the fastest
chunk of 50 steps (what the step costs when nothing else disturbs the caches), and their ratio.
Pin BLAS to one thread:

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/modal_step.py [--spans 5 10]
        [--steps 1500] [--repeat 3] [--model modal|full]
"""

import argparse
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

from catenary_fmu import modal_kernels
from catenary_fmu.catenary import MeshOptions
from catenary_fmu.core import MODAL_CUTOFF_HZ
from catenary_fmu.dynamics import CatenaryDynamics, DynamicsOptions
from catenary_fmu.dynamics_reference import ReferenceCatenaryDynamics
from catenary_fmu.line import load_line
from catenary_fmu.modal import ModalCatenaryDynamics
from catenary_fmu.modal_reference import ReferenceModalCatenaryDynamics
from catenary_fmu.statics import form_find

HERE = Path(__file__).resolve().parent
CHUNK = 50


def line_for(spans: int) -> str:
    return "en50318-2002" if spans == 10 else str(HERE / "lines" / f"en50318-2002-{spans}-spans.toml")


def run(cat, offsets, n_steps: int, speed_m_s: float = 300 / 3.6, dt: float = 1e-3):
    """(CPU us per step over the run, over its fastest chunk of CHUNK steps, mean number of
    slack droppers)."""
    x = 100.0 + np.asarray(offsets, float)
    f = np.full(x.size, 120.0)
    cat.initialize(x, f)
    chunks, slack = [], 0
    t_run = t_chunk = time.process_time()
    for i in range(n_steps):
        x1 = x + speed_m_s * dt
        f1 = np.full(x.size, 120.0 + 30.0 * math.sin(2 * math.pi * 5.0 * (i + 1) * dt))
        for k in range(8):
            if cat.commit(cat.predict(dt, x1, f, x), f1, force=k == 7):
                break
        cat.support_uplift()
        slack += int(cat.slack.sum())
        x, f = x1, f1
        if (i + 1) % CHUNK == 0:
            t = time.process_time()
            chunks.append(t - t_chunk)
            t_chunk = t
    total = time.process_time() - t_run
    return total / n_steps * 1e6, min(chunks) / CHUNK * 1e6, slack / n_steps


def modal_cores(statics) -> dict:
    cores = {"fast": ModalCatenaryDynamics.from_statics(statics, DynamicsOptions(),
                                                        cutoff_hz=MODAL_CUTOFF_HZ)}
    cores["fast"].use_kernels = False
    if modal_kernels.INSTALLED:
        cores["compiled"] = ModalCatenaryDynamics.from_statics(
            statics, DynamicsOptions(), cutoff_hz=MODAL_CUTOFF_HZ)
        cores["compiled"].use_kernels = True
        run(cores["compiled"], (0.0,), CHUNK)  # compiles the kernels (or loads them)
    cores["reference"] = ReferenceModalCatenaryDynamics.from_statics(
        statics, DynamicsOptions(), cutoff_hz=MODAL_CUTOFF_HZ)
    return cores


def full_cores(statics) -> dict:
    cores = {"fast": CatenaryDynamics.from_statics(statics, DynamicsOptions())}
    cores["fast"].use_kernels = False
    if modal_kernels.INSTALLED:
        cores["compiled"] = CatenaryDynamics.from_statics(statics, DynamicsOptions())
        cores["compiled"].use_kernels = True
    cores["reference"] = ReferenceCatenaryDynamics.from_statics(
        statics, DynamicsOptions(load_response_budget_mb=0.0))
    return cores


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spans", type=int, nargs="+", default=[5, 10])
    ap.add_argument("--steps", type=int, default=1500, help="steps per run (default 1500)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each core (default 3)")
    ap.add_argument("--model", choices=("modal", "full"), default="modal",
                    help="the catenary model whose step is measured (default modal)")
    args = ap.parse_args()
    if args.steps < CHUNK or args.repeat < 1:
        ap.error(f"--steps: expected at least {CHUNK}; --repeat: at least 1")
    what = (f"modal core alone, cut-off {MODAL_CUTOFF_HZ:g} Hz" if args.model == "modal"
            else "full (finite-element) core alone")
    print(f"{what}, 1 ms steps, 300 km/h; BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unpinned')}; CPU us per step "
          f"(median of {args.repeat} runs of {args.steps} steps / fastest {CHUNK}-step chunk)")
    rows = []
    for spans in args.spans:
        statics = form_find(load_line(line_for(spans)), MeshOptions(element_length_m=1.0, dim=2))
        cores = modal_cores(statics) if args.model == "modal" else full_cores(statics)
        for cat in cores.values():
            cat.initialize()
            cat.operator(1e-3)  # set-up (factorisation, precomputed responses) not timed
        m, D = getattr(cores["fast"], "n_modes", cores["fast"].n_dofs), cores["fast"].k_d.size
        for label, offsets in (("1 load", (0.0,)), ("2 loads", (0.0, 40.0))):
            got = {name: [] for name in cores}
            for _ in range(args.repeat):  # alternately: all see the same machine load
                for name, cat in cores.items():
                    got[name].append(run(cat, offsets, args.steps))
            med = {k: statistics.median(r[0] for r in v) for k, v in got.items()}
            low = {k: min(r[1] for r in v) for k, v in got.items()}
            text = ", ".join(f"{k} {med[k]:.1f} / {low[k]:.1f} us" for k in cores)
            print(f"{spans:3d} spans, m = {m}, D = {D}, {label} (mean slack droppers "
                  f"{got['fast'][0][2]:.2f}): {text}; reference / fast "
                  f"{med['reference'] / med['fast']:.1f} / {low['reference'] / low['fast']:.1f}",
                  flush=True)
            rows.append((spans, m, D, label, med, low))
    names = list(rows[0][4]) if rows else []
    print("\nCPU us per step, median of the runs / fastest chunk (m: modes, or DOFs of the full "
          "model)")
    print("spans      m    D  loads    | " + " | ".join(f"{k:>17s}" for k in names)
          + " | reference / fast")
    for spans, m, D, label, med, low in rows:
        print(f"{spans:5d}  {m:5d}  {D:3d}  {label:8s} | "
              + " | ".join(f"{med[k]:8.1f} / {low[k]:6.1f}" for k in names)
              + f" | {med['reference'] / med['fast']:5.1f} / {low['reference'] / low['fast']:4.1f}")

if __name__ == "__main__":
    main()

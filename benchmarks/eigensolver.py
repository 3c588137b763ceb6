"""The modal catenary's eigen-analysis (catenary_fmu/eigen.py): the banded solver against the
sliced shift-invert Lanczos one on the same pencil, in one process (BLAS on one thread).

For each line: its full model's (K, M) (form-found, 1 m elements), the modes up to the cut-off
from both solvers one after the other (--repeat times, the fastest kept), their wall times and
ratio, and how far apart the two answers are: the largest relative eigenvalue difference, the
largest backward error of each (eigen.mode_residuals) and how far each banded mode lies outside
the span of the sliced ones (1 - ||Phi_s^T M phi_b||).

    OPENBLAS_NUM_THREADS=1 python benchmarks/eigensolver.py [--lines en50318-2002 seed-base]
        [--cutoff-hz 120] [--repeat 1] [--threads 1 2]

--factorisations: the banded solver with its inverse iteration's factorisations as the compiled
LDL^T (eigen_numba.py, the default where numba is installed) and as LAPACK's pivoted LU alone
(OCL_COSIM_NUMBA=0), interleaved --repeat times: both times, their ratio, how many shifts took
the LU on the LDL^T path, and how far apart the modes are (eigenvalues, 1 - |phi_lu^T M
phi_ldlt| per mode: a mode's sign is arbitrary); the sliced solver is then skipped.

--threads: the banded solver's inverse iteration on each number of threads (OCL_COSIM_THREADS;
BLAS stays on one), its wall times and their ratio to the first count's, and whether the modes
are the same bit for bit (they must be); the sliced solver is then skipped.

The sliced solver takes ~15 min on benchmarks/lines/en50318-2002-40-spans.toml: name it only
when that is what you want to measure (--banded-only skips the sliced one).
"""

from __future__ import annotations

import argparse
import math
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: before numpy is imported

import numpy as np  # noqa: E402


def pencil(line: str):
    from catenary_fmu.core import create_catenary

    dyn = create_catenary({"line": line, "element_length_m": 1.0, "model": "full"})
    return dyn.K, dyn.M


def timed(K, M, omega2_max, method: str, repeat: int):
    from catenary_fmu.eigen import eigenmodes

    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        lam, Phi = eigenmodes(K, M, omega2_max, method=method)
        best = min(best, time.perf_counter() - t0)
    return best, lam, Phi


def factorisations(line: str, K, M, omega2_max: float, repeat: int) -> None:
    from catenary_fmu import eigen
    from catenary_fmu.eigen import mode_residuals

    made = []
    real = eigen._band_factors
    eigen._band_factors = lambda *a: (made.extend(real(*a)), made[-a[-1]:])[1]
    best, got = {"ldlt": math.inf, "lu": math.inf}, {}
    try:
        for _ in range(repeat):
            for path, switch in (("lu", "0"), ("ldlt", "1")):
                os.environ["OCL_COSIM_NUMBA"] = switch
                made.clear()
                t, lam, Phi = timed(K, M, omega2_max, "banded", 1)
                best[path] = min(best[path], t)
                got[path] = (lam, Phi, sum(getattr(f, "lu", 0) for f in made))
    finally:
        eigen._band_factors = real
        os.environ.pop("OCL_COSIM_NUMBA", None)
    (l0, P0, _), (l1, P1, on_lu) = got["lu"], got["ldlt"]
    if not isinstance(made[0], eigen._BandLDLT):
        print(f"{line}: the LDL^T kernels could not be had (numba?): nothing to compare")
        return
    overlap = np.abs(np.einsum("ij,ij->j", P0, M @ P1))
    print(f"{line}: {K.shape[0]:,} DOFs, {l0.size:,} modes; banded with LU {best['lu']:.2f} s, "
          f"with LDL^T {best['ldlt']:.2f} s ({best['ldlt'] / best['lu']:.2f}x; {on_lu} of its "
          f"shifts on the LU); eigenvalues within {np.max(np.abs(l1 / l0 - 1)):.1e}, "
          f"1 - |phi_lu^T M phi_ldlt| <= {np.max(1 - overlap):.1e}; backward error LU "
          f"{mode_residuals(K, M, l0, P0).max():.1e}, LDL^T {mode_residuals(K, M, l1, P1).max():.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", nargs="+", default=["en50318-2002", "seed-base"])
    ap.add_argument("--cutoff-hz", type=float, default=120.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--banded-only", action="store_true")
    ap.add_argument("--factorisations", action="store_true",
                    help="the banded solver with the compiled LDL^T against LAPACK's LU alone "
                         "(no sliced solver)")
    ap.add_argument("--threads", type=int, nargs="+",
                    help="the banded solver on these numbers of threads (no sliced solver)")
    args = ap.parse_args()
    if args.threads and min(args.threads) < 1:
        ap.error("--threads: expected whole numbers >= 1")
    from catenary_fmu.eigen import half_bandwidth, mode_residuals

    omega2_max = (2 * math.pi * args.cutoff_hz) ** 2
    print(f"modes up to {args.cutoff_hz:g} Hz, BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}, fastest of {args.repeat}")
    for line in args.lines:
        K, M = pencil(line)
        if args.factorisations:
            factorisations(line, K, M, omega2_max, args.repeat)
            continue
        if args.threads:
            runs = []
            for count in args.threads:
                os.environ["OCL_COSIM_THREADS"] = str(count)
                runs.append((count, *timed(K, M, omega2_max, "banded", args.repeat)))
            c0, t0, l0, P0 = runs[0]
            text = ", ".join(f"{c} thread{'s' * (c > 1)} {t:.2f} s ({t0 / t:.2f}x)"
                             for c, t, _, _ in runs)
            same = all(np.array_equal(l, l0) and np.array_equal(P, P0) for _, _, l, P in runs)
            print(f"{line}: {K.shape[0]:,} DOFs, {l0.size:,} modes; banded {text}; the same "
                  f"modes bit for bit: {'yes' if same else 'NO'}")
            continue
        tb, lb, Pb = timed(K, M, omega2_max, "banded", args.repeat)
        rb = mode_residuals(K, M, lb, Pb).max()
        head = (f"{line}: {K.shape[0]:,} DOFs (half bandwidth {half_bandwidth(K, M)}), "
                f"{lb.size:,} modes; banded {tb:.1f} s (backward error {rb:.1e})")
        if args.banded_only:
            print(head)
            continue
        ts, ls, Ps = timed(K, M, omega2_max, "sliced", args.repeat)
        rs = mode_residuals(K, M, ls, Ps).max()
        if ls.size != lb.size:
            print(f"{head}; sliced {ts:.1f} s found {ls.size:,} modes: THE SOLVERS DISAGREE")
            continue
        eig = float(np.max(np.abs(lb - ls) / ls))
        outside = float(np.max(1.0 - np.linalg.norm(Ps.T @ (M @ Pb), axis=0)))
        print(f"{head}; sliced {ts:.1f} s (backward error {rs:.1e}): sliced / banded "
              f"{ts / tb:.2f}x; eigenvalues within {eig:.1e}, banded modes outside the sliced "
              f"ones' span {outside:.1e}")


if __name__ == "__main__":
    main()

"""Form-finding time of the seed's 15-span line (target: under 2 s).

Prints the wall time of form-finding (and of the verification re-solve) for the 2D model used by
the dynamics and the 3D model with stagger, at the default element length, each the best of a few
repeats, and the ratio to the 2 s target.

    python benchmarks/formfinding.py [--repeat N] [--element-length M]
"""

import argparse
import time

from catenary_fmu.catenary import MeshOptions
from catenary_fmu.line import load_line
from catenary_fmu.statics import form_find

TARGET_S = 2.0


def best_of(repeat, fn):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--element-length", type=float, default=0.5)
    args = ap.parse_args()
    line = load_line("seed-base")
    print(f"seed-base: {line.n_spans} spans x {line.span_lengths_m[0]:g} m, pre-sag "
          f"{line.presag.per_mille:g} per mille, elements <= {args.element_length:g} m")
    print(f"{'model':>6} {'DOFs':>7} {'form-finding [s]':>17} {'/ target':>9} {'+ re-solve [s]':>15}")
    for dim in (2, 3):
        opts = MeshOptions(element_length_m=args.element_length, dim=dim)
        t_ff, st = best_of(args.repeat, lambda: form_find(line, opts))
        t_v, _ = best_of(args.repeat, st.verify)
        print(f"{dim:>5}D {st.structure.n_dofs:>7} {t_ff:>17.3f} {t_ff / TARGET_S:>9.2f} "
              f"{t_v:>15.3f}")


if __name__ == "__main__":
    main()

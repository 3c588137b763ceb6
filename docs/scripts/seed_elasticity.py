"""Elasticity along a span of the seed line for its three tension classes -> docs/img/.

    python docs/scripts/seed_elasticity.py [--presag PER_MILLE]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from catenary_fmu.catenary import MeshOptions  # noqa: E402
from catenary_fmu.line import load_line  # noqa: E402
from catenary_fmu.statics import form_find, uniformity  # noqa: E402
from orchestrator.cli.progress import say  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "img"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--presag", type=float, default=None)
    args = ap.parse_args()
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    rows = []
    for i, name in enumerate(("seed-low", "seed-base", "seed-high"), 1):
        say(f"line {i}/3: {name}: form-finding and elasticity ...")
        line = load_line(name)
        if args.presag is not None:
            line = line.with_presag(args.presag)
        st = form_find(line, MeshOptions(element_length_m=0.5, dim=3))
        x, e = st.elasticity_profile(points_per_span=201)
        x0 = line.support_x_m[line.n_spans // 2]
        t = f"{line.contact_wire.tension_N / 1e3:g}/{line.messenger_wire.tension_N / 1e3:g} kN"
        ax.plot(x - x0, e * 1e3, label=f"{name} ({t}), non-uniformity {uniformity(e) * 100:.1f} %")
        rows.append((name, t, e.min() * 1e3, e.max() * 1e3, uniformity(e) * 100))
    for xd in line.dropper_positions_m[0]:
        ax.axvline(xd, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("x in the middle span (span 8 of 15) [m]; grey: droppers")
    ax.set_ylabel("elasticity [mm/N]")
    ax.set_title(f"Seed catenary: elasticity along a span, pre-sag {line.presag.per_mille:g} per mille")
    ax.legend()
    ax.grid(alpha=0.3)
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "seed_elasticity.png", dpi=120)
    print(f"{'line':>10} {'tension':>10} {'min mm/N':>9} {'max mm/N':>9} {'non-unif %':>10}")
    for r in rows:
        print(f"{r[0]:>10} {r[1]:>10} {r[2]:9.3f} {r[3]:9.3f} {r[4]:10.1f}")
    print(f"wrote {OUT / 'seed_elasticity.png'}")


if __name__ == "__main__":
    main()

"""`ocl-cosim validate seed-presag`: the seed paper's pre-sag study (Mei and Song 2022, Sec. 3-4).

For each tension class (scenarios/seed-{low,base,high}-330.toml, DSA380 stand-in pantograph),
a sweep over speed x pre-sag (direct driver, every run stored and reused under --out/runs), then
the optimal pre-sag per speed (optimize's bounded search from the sweep's grid). Writes the
seed's Figures 5, 7, 8 (std against speed for each pre-sag, one per class) and 9 (optimal pre-sag
against speed) as PNG, the tables as CSV, and checks each finding of
shared/reference/seed_catenary.toml quantitatively (findings.json); the pass/fail table says where
the results disagree with the paper.
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .optimize import optimise_case
from .sweep import Sweep, _toml, run_sweep

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
CLASSES = ("low", "base", "high")
SPEEDS = (160.0, 200.0, 250.0, 300.0, 330.0, 360.0)
PRESAGS = (0.0, 0.2, 0.5, 1.0)
QUICK_SPEEDS = (200.0, 330.0)
QUICK_PRESAGS = (0.0, 0.2, 0.5)


def study(out: Path, workers: int | None, quick: bool = False, say=print) -> dict:
    speeds = QUICK_SPEEDS if quick else SPEEDS
    presags = QUICK_PRESAGS if quick else PRESAGS
    classes = ("base",) if quick else CLASSES
    std: dict[str, np.ndarray] = {}
    sweeps = {}
    for c in classes:
        sweep = Sweep(name=f"seed-{c}", origin="seed-presag", base=SCENARIOS / f"seed-{c}-330.toml",
                      driver="direct", axes=(("run.speed_km_h", speeds),
                                             ("line.presag_per_mille", presags)))
        sweeps[c] = sweep
        rows = run_sweep(sweep, out / c, workers, say=say)
        std[c] = np.array([r["metrics"][0]["std"] if r.get("status") == "ok" else np.nan
                           for r in rows]).reshape(len(speeds), len(presags))
    # optimal pre-sag per class and speed, from the grid already run
    jobs = [(sweeps[c], out / c / "runs", (f"run.speed_km_h={_toml(v)}",), list(presags), 0.02)
            for c in classes for v in speeds]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        opt = list(pool.map(optimise_case, *zip(*jobs)))
    best = {c: np.array([o["best_presag_per_mille"] for o in opt[i * len(speeds):
                                                                  (i + 1) * len(speeds)]])
            for i, c in enumerate(classes)}
    result = {"speeds_km_h": list(speeds), "presags_per_mille": list(presags),
              "std_N": {c: std[c].tolist() for c in classes},
              "optimal_presag_per_mille": {c: best[c].tolist() for c in classes}}
    result["findings"] = findings(speeds, presags, std, best)
    write_outputs(out, result, std, best, speeds, presags)
    return result


def _spread(std_row: np.ndarray) -> float:
    """How much the pre-sag changes the std at one speed, relative to its mean."""
    return float((np.nanmax(std_row) - np.nanmin(std_row)) / np.nanmean(std_row))


def findings(speeds, presags, std, best) -> list[dict]:
    """Each finding of seed_catenary.toml as a number and a verdict."""
    sp = list(speeds)
    out = []

    def row(c, v):
        return std[c][sp.index(v)]

    lo_v = max(v for v in sp if v <= 220.0)
    hi_v = max(sp)
    if "base" in std:
        a, b = _spread(row("base", lo_v)), _spread(row("base", hi_v))
        out.append({"finding": "base class: pre-sag barely changes the std below ~220 km/h, "
                               "it matters above ~250 km/h",
                    "measure": f"relative spread across pre-sags at {lo_v:g} km/h = {a:.2f}, "
                               f"at {hi_v:g} km/h = {b:.2f}", "holds": a < b})
        at = row("base", hi_v)
        if 0.2 in presags and 0.0 in presags:
            large = max(presags)
            out.append({"finding": "at high speed a slight pre-sag helps, a large one hurts",
                        "measure": f"std at {hi_v:g} km/h: 0 -> {at[presags.index(0.0)]:.2f}, "
                                   f"0.2 -> {at[presags.index(0.2)]:.2f}, {large:g} -> "
                                   f"{at[presags.index(large)]:.2f} N",
                        "holds": bool(at[presags.index(0.2)] < at[presags.index(0.0)]
                                      < at[presags.index(large)])})
    if all(c in std for c in ("low", "base", "high")):
        s = {c: _spread(row(c, hi_v)) for c in ("low", "base", "high")}
        out.append({"finding": "higher tension lowers the sensitivity to pre-sag",
                    "measure": "relative spread at {:g} km/h: low {:.2f}, base {:.2f}, high "
                               "{:.2f}".format(hi_v, s["low"], s["base"], s["high"]),
                    "holds": s["low"] > s["base"] > s["high"]})
        low200 = _spread(row("low", lo_v))
        high300 = _spread(row("high", 300.0)) if 300.0 in sp else float("nan")
        out.append({"finding": "low class insensitive below ~200 km/h; high class sensitive "
                               "only above ~300 km/h",
                    "measure": f"relative spread: low at {lo_v:g} km/h {low200:.2f}, high at "
                               f"300 km/h {high300:.2f}, high at {hi_v:g} km/h {s['high']:.2f}",
                    "holds": bool(low200 < s["low"] and high300 < s["high"])})
    for c in best:
        b = best[c]
        out.append({"finding": f"{c} class: optimal pre-sag large at low speed, small at high "
                               "speed" + (" (none at high speed)" if c == "high" else ""),
                    "measure": "optimal pre-sag by speed: " + ", ".join(
                        f"{v:g}: {p:.2f}" for v, p in zip(speeds, b)),
                    "holds": bool(b[0] > b[-1] and (c != "high" or b[-1] < 0.05))})
    return out


def write_outputs(out: Path, result, std, best, speeds, presags) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    figure_no = {"base": 5, "low": 7, "high": 8}
    for c, table in std.items():
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        for j, p in enumerate(presags):
            ax.plot(speeds, table[:, j], "o-", label=f"pre-sag {p:g} per mille")
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel("contact-force std [N]")
        ax.set_title(f"seed Fig. {figure_no[c]}: {c} tension class (DSA380 stand-in pantograph)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.savefig(out / f"fig{figure_no[c]}_std_{c}.png", dpi=110)
        plt.close(fig)
        pd.DataFrame(table, index=pd.Index(speeds, name="speed_km_h"),
                     columns=[f"presag_{p:g}" for p in presags]).to_csv(out / f"std_{c}.csv")
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for c, b in best.items():
        ax.plot(speeds, b, "o-", label=f"{c} class")
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel("optimal pre-sag [per mille]")
    ax.set_title("seed Fig. 9: pre-sag minimising the contact-force std")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(out / "fig9_optimal_presag.png", dpi=110)
    plt.close(fig)
    pd.DataFrame(best, index=pd.Index(speeds, name="speed_km_h")).to_csv(out / "optimal.csv")
    (out / "findings.json").write_text(json.dumps(result, indent=2))


def main(args) -> int:
    out = Path(args.out or "results/validate-seed-presag")
    result = study(out, getattr(args, "workers", None), quick=getattr(args, "quick", False),
                   say=lambda *a, **k: print(*a, **{**k, "file": sys.stderr}))
    if args.json:
        print(json.dumps({"passed": all(f["holds"] for f in result["findings"]),
                          "findings": result["findings"]}, indent=2))
    else:
        print("\nSeed pre-sag study (DSA380 stand-in for WBL 85; trends, not the paper's numbers)")
        for f in result["findings"]:
            print(f"  {'holds' if f['holds'] else 'DIFFERS':7}  {f['finding']}\n"
                  f"           {f['measure']}")
        print(f"\nfigures and tables in {out}")
    return 0 if all(f["holds"] for f in result["findings"]) else 1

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
import logging
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from .optimize import optimise_case
from .sweep import Sweep, run_sweep, toml_value

log = logging.getLogger(__name__)

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
# the full study as run and written up (why.md): what quick mode's verdicts are compared with
FULL_STUDY = Path(__file__).resolve().parents[2] / "docs" / "seed-presag" / "findings.json"
CLASSES = ("low", "base", "high")
SPEEDS = (160.0, 200.0, 250.0, 300.0, 330.0, 360.0)
PRESAGS = (0.0, 0.2, 0.5, 1.0)
QUICK_SPEEDS = (200.0, 330.0)
QUICK_PRESAGS = (0.0, 0.2, 0.5)


def study(out: Path, workers: int | None, quick: bool = False, say=log.info) -> dict:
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
    jobs = [(sweeps[c], out / c / "runs", (f"run.speed_km_h={toml_value(v)}",), list(presags), 0.02)
            for c in classes for v in speeds]
    say(f"optimal pre-sag: {len(jobs)} cases (each a bounded search from the grid, reusing "
        "its runs)")
    opt: list = [None] * len(jobs)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(optimise_case, *job): i for i, job in enumerate(jobs)}
        for n, fut in enumerate(as_completed(futures), 1):
            i = futures[fut]
            opt[i] = fut.result()
            say(f"  [{n}/{len(jobs)}] {jobs[i][0].name} {' '.join(opt[i]['case'])}: best "
                f"pre-sag {opt[i]['best_presag_per_mille']:.3f} per mille")
    best = {c: np.array([o["best_presag_per_mille"] for o in opt[i * len(speeds):
                                                                  (i + 1) * len(speeds)]])
            for i, c in enumerate(classes)}
    result = {"speeds_km_h": list(speeds), "presags_per_mille": list(presags),
              "std_N": {c: std[c].tolist() for c in classes},
              "optimal_presag_per_mille": {c: best[c].tolist() for c in classes}}
    result["findings"] = findings(speeds, presags, std, best)
    if quick:
        result["quick"] = quick_against_full(result["findings"], speeds, presags, classes)
    write_outputs(out, result, std, best, speeds, presags)
    return result


def quick_against_full(found: list[dict], speeds, presags, classes, full_path=FULL_STUDY) -> dict:
    """Quick mode's verdicts are on a reduced grid, so they need not be the study's: each quick
    finding gets the full study's verdict (`full_study_holds`, from docs/seed-presag/findings.json)
    and, where the two differ, `differs_from_full_study` with the speeds and pre-sags the quick
    grid leaves out. Returns the grid and the findings that differ."""
    try:
        full = json.loads(Path(full_path).read_text())
    except (OSError, ValueError):
        full = None
    grid = {"classes": list(classes), "speeds_km_h": list(speeds), "presags_per_mille":
            list(presags), "full_study": str(full_path) if full else None}
    if full is None:
        grid["differ"] = []
        return grid
    verdicts = {f["finding"]: f["holds"] for f in full["findings"]}
    missing_v = [v for v in full["speeds_km_h"] if v not in speeds]
    missing_p = [p for p in full["presags_per_mille"] if p not in presags]
    differ = []
    for f in found:
        if f["finding"] not in verdicts:
            continue
        f["full_study_holds"] = verdicts[f["finding"]]
        if f["holds"] != verdicts[f["finding"]]:
            f["differs_from_full_study"] = (
                f"the full study {'holds' if verdicts[f['finding']] else 'DIFFERS'} on speeds "
                f"{'/'.join(f'{v:g}' for v in full['speeds_km_h'])} km/h and pre-sags "
                f"{'/'.join(f'{p:g}' for p in full['presags_per_mille'])} per mille; the quick "
                f"grid leaves out {'/'.join(f'{v:g}' for v in missing_v) or 'no'} km/h"
                + (f" and {'/'.join(f'{p:g}' for p in missing_p)} per mille" if missing_p
                   else ""))
            differ.append(f["finding"])
    grid["differ"] = differ
    return grid


PAPER_PRESAGS = (0.0, 0.2, 0.5)  # the pre-sags the paper names (Fig. 6)
LOW_SPEEDS_KM_H = 220.0  # "below about 220 km/h" (base class)
HIGH_SPEEDS_KM_H = 250.0  # "above about 250 km/h"
NO_PRESAG_PER_MILLE = 0.05  # an optimum below this is "no pre-sag"
WHY = "docs/seed-presag/why.md"


def _relative_spread(std_row: np.ndarray) -> float:
    """(max - min) / mean of the std over all pre-sags of the grid (session 1's measure)."""
    return float((np.nanmax(std_row) - np.nanmin(std_row)) / np.nanmean(std_row))


def _spread(std_row: np.ndarray, presags) -> float:
    """How much the pre-sag changes the std at one speed: max - min in N over the paper's
    pre-sags (0, 0.2, 0.5 per mille) where the grid has them, else over the whole grid. The
    paper judges curves of std in N by eye (Figs. 5, 7, 8), so an absolute spread; the 1.0 per
    mille curve, a 50 mm dip, would dominate any spread that includes it (why.md, H1)."""
    cols = [j for j, p in enumerate(presags) if p in PAPER_PRESAGS]
    row = std_row[cols] if len(cols) >= 2 else std_row
    return float(np.nanmax(row) - np.nanmin(row))


def findings(speeds, presags, std, best) -> list[dict]:
    """Each finding of seed_catenary.toml as numbers and a verdict, with where the reason for a
    disagreement is written up (docs/seed-presag/why.md). Sensitivity = the spread of the std
    in N over the paper's pre-sags (`_spread`). The speed bands are the paper's words taken
    literally: "below 220" = speeds < 220 km/h, "above 250" = speeds > 250 km/h; "insensitive
    below v1, sensitive above v2" holds when every speed of the first band has a smaller spread
    than every speed of the second; the optimum's trend compares the mean optimum at <= 250 and
    > 250 km/h (single speeds scatter: why.md, finding 5). Finding 2 is checked in its two
    parts, as the paper states them. The relative spread over every pre-sag (the first
    version's measure) is reported beside finding 1."""
    sp = list(speeds)
    presags = list(presags)
    out = []

    def spreads(c):
        return np.array([_spread(std[c][i], presags) for i in range(len(sp))])

    def band(values, above=None, below=None):
        """The values at speeds strictly above / below the given ones (the paper's "above
        250 km/h", "slower than 200 km/h")."""
        idx = [i for i, v in enumerate(sp)
               if (above is None or v > above) and (below is None or v < below)]
        return np.asarray(values)[idx], [sp[i] for i in idx]

    def fmt(values, speeds_):
        return ", ".join(f"{v:g}: {x:.1f}" for v, x in zip(speeds_, values))

    if "base" in std:
        s = spreads("base")
        lo, lo_v = band(s, below=LOW_SPEEDS_KM_H)
        hi, hi_v = band(s, above=HIGH_SPEEDS_KM_H)
        rel = [_relative_spread(std["base"][i]) for i in range(len(sp))]
        out.append({"finding": "base class: pre-sag barely changes the std below ~220 km/h, "
                               "it matters above ~250 km/h",
                    "measure": f"spread [N] over pre-sags {_paper_label(presags)} by speed: "
                               f"{fmt(lo, lo_v)} (< 220) vs {fmt(hi, hi_v)} (> 250); "
                               "relative spread over all pre-sags: "
                               + ", ".join(f"{v:g}: {r:.2f}" for v, r in zip(sp, rel)),
                    "holds": bool(lo.size and hi.size and lo.max() < hi.min()),
                    "why": f"{WHY}#finding-1-the-200-kmh-point-is-a-resonance"})
        large = [p for p in presags if p >= 0.5]
        rows = [(v, std["base"][i]) for i, v in enumerate(sp) if v > HIGH_SPEEDS_KM_H]
        if 0.0 in presags and large and rows:
            hurts = [v for v, r in rows if all(r[presags.index(q)] > r[presags.index(0.0)]
                                               for q in large)]
            out.append({"finding": "above ~250 km/h a large pre-sag hurts",
                        "measure": f"{'/'.join(f'{q:g}' for q in large)} per mille worse than "
                                   f"0 at {hurts or 'no'} of {[v for v, _ in rows]} km/h",
                        "holds": len(hurts) == len(rows),
                        "why": f"{WHY}#finding-2-slight-helps-large-hurts"})
        if all(p in presags for p in PAPER_PRESAGS) and 330.0 in sp:
            r = std["base"][sp.index(330.0)]
            three = [r[presags.index(p)] for p in PAPER_PRESAGS]
            out.append({"finding": "at 330 km/h 0.2 per mille is the best and 0.5 the worst of "
                                   "0, 0.2, 0.5 (Fig. 6: a slight pre-sag helps)",
                        "measure": "std at 330 km/h: " + ", ".join(
                            f"{p:g} -> {x:.2f}" for p, x in zip(PAPER_PRESAGS, three)) + " N",
                        "holds": bool(three[1] < three[0] < three[2]),
                        "why": f"{WHY}#finding-2-slight-helps-large-hurts"})
    if all(c in std for c in ("low", "base", "high")):
        s = {c: spreads(c) for c in ("low", "base", "high")}
        hv = band(s["base"], above=HIGH_SPEEDS_KM_H)[1]
        mean_hi = {c: float(band(s[c], above=HIGH_SPEEDS_KM_H)[0].mean()) for c in s}
        out.append({"finding": "higher tension lowers the sensitivity to pre-sag",
                    "measure": f"mean spread [N] at {hv} km/h: " + ", ".join(
                        f"{c} {mean_hi[c]:.1f}" for c in ("low", "base", "high")),
                    "holds": mean_hi["low"] > mean_hi["base"] > mean_hi["high"],
                    "why": f"{WHY}#finding-3-tension-and-sensitivity"})
        low_lo, low_lo_v = band(s["low"], below=200.0)
        low_hi, low_hi_v = band(s["low"], above=199.9)
        high_lo, high_lo_v = band(s["high"], below=300.1)
        high_hi, high_hi_v = band(s["high"], above=300.0)
        out.append({"finding": "low class: insensitive below ~200 km/h",
                    "measure": f"spread [N]: {fmt(low_lo, low_lo_v)} (< 200) vs "
                               f"{fmt(low_hi, low_hi_v)} (>= 200)",
                    "holds": bool(low_lo.size and low_hi.size and low_lo.max() < low_hi.min()),
                    "why": f"{WHY}#finding-4-low-and-high-class-limits"})
        out.append({"finding": "high class: sensitive only above ~300 km/h",
                    "measure": f"spread [N]: {fmt(high_lo, high_lo_v)} (<= 300) vs "
                               f"{fmt(high_hi, high_hi_v)} (> 300)",
                    "holds": bool(high_lo.size and high_hi.size
                                  and high_lo.max() < high_hi.min()),
                    "why": f"{WHY}#finding-4-low-and-high-class-limits"})
    for c in best:
        b = np.asarray(best[c], float)
        slow, slow_v = band(b, below=LOW_SPEEDS_KM_H + 30.1)  # <= 250 km/h
        fast, fast_v = band(b, above=HIGH_SPEEDS_KM_H)
        if not (slow.size and fast.size):
            slow, fast, slow_v, fast_v = b[:1], b[-1:], sp[:1], sp[-1:]
        holds = slow.mean() > fast.mean()
        if c == "high":
            holds = holds and fast.mean() < NO_PRESAG_PER_MILLE
        out.append({"finding": f"{c} class: optimal pre-sag large at low speed, small at high "
                               "speed" + (" (none at high speed)" if c == "high" else ""),
                    "measure": f"mean optimum {slow.mean():.2f} per mille at {slow_v} km/h vs "
                               f"{fast.mean():.2f} at {fast_v} km/h; by speed: " + ", ".join(
                                   f"{v:g}: {p:.2f}" for v, p in zip(sp, b)),
                    "holds": bool(holds),
                    "why": f"{WHY}#finding-5-optimum-against-speed"})
    return out


def _paper_label(presags) -> str:
    used = [p for p in presags if p in PAPER_PRESAGS]
    return "/".join(f"{p:g}" for p in (used if len(used) >= 2 else presags))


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

"""Why the seed pre-sag study (docs/seed-presag) disagrees with the paper: the numbers.

    python docs/scripts/presag_investigation.py [STAGE ...]   (default: all stages)

Stages (each writes CSV tables to docs/seed-presag/investigation/):
  measures  H1, no runs: the findings under other sensitivity measures, from std_*.csv
  statics   H3/H5, no runs: the static trajectory the pantograph has to follow (contact-wire
            height under a constant uplift force) for each pre-sag, tension class and force
  runs      H2-H5: dynamic runs with the direct driver, ONE at a time (seed scenarios with
            `--set` overrides: pantograph preset, speed, pre-sag), each evaluated under several
            choices (spans, filter, single spans); every run is stored in
            results/presag-investigation/runs/<key>.json and reused
  tables    the tables of the runs (needs `runs`), and the pantographs' modes on the line
  harmonics 16 runs again keeping the force profile: span-periodic part and span harmonics
  variants  H5: pre-sag through the end droppers, steady arm without static load (line files
            extending seed-base, written under results/presag-investigation/variants/)

Everything goes through the project's modules (orchestrator.scenario.load_run_scenario,
run_scenario, orchestrator.analysis.evaluation.evaluate, catenary_fmu.statics.form_find); no model
code is copied. A fresh checkout reruns every dynamic run (148, about 30 min on one core).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from orchestrator.analysis.evaluation import evaluate  # noqa: E402
from orchestrator.cli.progress import progress_printer  # noqa: E402
from orchestrator.runs.drivers import run_scenario  # noqa: E402
from orchestrator.scenario import load_run_scenario  # noqa: E402

OUT = ROOT / "docs" / "seed-presag" / "investigation"
STUDY = ROOT / "docs" / "seed-presag" / "coarse"  # the coarse study these stages examine
CACHE = ROOT / "results" / "presag-investigation" / "runs"
SCEN = ROOT / "scenarios"
CLASSES = ("low", "base", "high")
PAPER_PRESAGS = (0.0, 0.2, 0.5)  # seed Fig. 6 (and the range of Fig. 9)
ALL_PRESAGS = (0.0, 0.2, 0.5, 1.0)  # our study's grid
STUDY_SPEEDS = (160.0, 200.0, 250.0, 300.0, 330.0, 360.0)


# -- H1: sensitivity measures (no runs) ----------------------------------------------------------
MEASURES = {
    "rel_all": ("(max-min)/mean over 0, 0.2, 0.5, 1.0 per mille (the study's measure)",
                ALL_PRESAGS, True),
    "rel_paper": ("(max-min)/mean over 0, 0.2, 0.5 per mille", PAPER_PRESAGS, True),
    "abs_all": ("max-min [N] over 0, 0.2, 0.5, 1.0 per mille", ALL_PRESAGS, False),
    "abs_paper": ("max-min [N] over 0, 0.2, 0.5 per mille", PAPER_PRESAGS, False),
}


def study_table(cls: str) -> pd.DataFrame:
    t = pd.read_csv(STUDY / f"std_{cls}.csv", index_col=0)
    t.columns = [float(c.split("_", 1)[1]) for c in t.columns]
    return t


def sensitivity(t: pd.DataFrame, measure: str) -> pd.Series:
    _, presags, relative = MEASURES[measure]
    s = t[list(presags)]
    spread = s.max(axis=1) - s.min(axis=1)
    return spread / s.mean(axis=1) if relative else spread


def finding_verdicts(S: dict, speeds) -> list[dict]:
    """The paper's sensitivity findings (1, 3, 4) for one measure S[class] (Series by speed)."""
    sp = np.asarray(speeds)
    lo = lambda c, v: S[c][sp[sp <= v]].max()   # noqa: E731  most sensitive point at or below v
    hi = lambda c, v: S[c][sp[sp >= v]].min()   # noqa: E731  least sensitive point at or above v
    out = [
        ("1 base: insensitive below 220, sensitive above 250 (study's check: S(200) < S(360))",
         bool(S["base"][200.0] < S["base"][360.0])),
        ("1 base: strict: every speed <= 220 below every speed >= 250",
         bool(lo("base", 220.0) < hi("base", 250.0))),
        ("3 tension lowers sensitivity at 360: S_low > S_base > S_high",
         bool(S["low"][360.0] > S["base"][360.0] > S["high"][360.0])),
        ("3 tension lowers sensitivity, mean of S over 300-360: low > base > high",
         bool(S["low"][sp[sp >= 300]].mean() > S["base"][sp[sp >= 300]].mean()
              > S["high"][sp[sp >= 300]].mean())),
        ("4a low: every speed <= 200 below every speed >= 250",
         bool(lo("low", 200.0) < hi("low", 250.0))),
        ("4b high: every speed <= 300 below every speed >= 330",
         bool(lo("high", 300.0) < hi("high", 330.0))),
    ]
    return [{"finding": f, "holds": h} for f, h in out]


def stage_measures() -> None:
    tables = {c: study_table(c) for c in CLASSES}
    speeds = list(tables["base"].index)
    rows, verdicts = [], []
    for m, (desc, _, _) in MEASURES.items():
        S = {c: sensitivity(tables[c], m) for c in CLASSES}
        for c in CLASSES:
            rows.append({"measure": m, "class": c, **{f"{v:g}": round(float(S[c][v]), 3)
                                                       for v in speeds}})
        for f in finding_verdicts(S, speeds):
            verdicts.append({"measure": m, **f})
    pd.DataFrame(rows).to_csv(OUT / "h1_sensitivity.csv", index=False)
    pd.DataFrame(verdicts).pivot(index="finding", columns="measure", values="holds") \
        .to_csv(OUT / "h1_findings.csv")
    # finding 2 and the optimum restricted to the paper's pre-sags (argmin of the grid)
    best = []
    for c in CLASSES:
        t = tables[c]
        for v in speeds:
            r = t.loc[v]
            best.append({"class": c, "speed_km_h": v,
                         "argmin_paper": float(r[list(PAPER_PRESAGS)].idxmin()),
                         "argmin_all": float(r[list(ALL_PRESAGS)].idxmin()),
                         "f2_0.2<0<0.5": bool(r[0.2] < r[0.0] < r[0.5]),
                         "f2_0.2<0<1.0": bool(r[0.2] < r[0.0] < r[1.0]),
                         **{f"std_{p:g}": round(float(r[p]), 2) for p in ALL_PRESAGS}})
    pd.DataFrame(best).to_csv(OUT / "h1_best_and_f2.csv", index=False)
    # finding 5 (optimal pre-sag large at low speed, small at high speed) from optimal.csv:
    # the study's check compares only the end points 160 and 360 km/h
    opt = pd.read_csv(STUDY / "optimal.csv", index_col=0)
    f5 = []
    for c in CLASSES:
        b = opt[c]
        low, high = b[b.index <= 250.0], b[b.index >= 300.0]
        f5.append({"class": c, "optimum_160": b[160.0], "optimum_360": b[360.0],
                   "study_check_160_gt_360": bool(b[160.0] > b[360.0]),
                   "mean_le_250": round(float(low.mean()), 3),
                   "mean_ge_300": round(float(high.mean()), 3),
                   "mean_check_le250_gt_ge300": bool(low.mean() > high.mean()),
                   "max_ge_300": round(float(high.max()), 3)})
    pd.DataFrame(f5).to_csv(OUT / "h1_f5_optimum_trend.csv", index=False)
    print(pd.DataFrame(f5).to_string(index=False))
    print(pd.DataFrame(rows).to_string(index=False))
    print(pd.read_csv(OUT / "h1_findings.csv").to_string(index=False))
    print(pd.DataFrame(best).to_string(index=False))


# -- H3/H5: the static trajectory (no runs) ------------------------------------------------------
# Mean contact forces of the runs: DSA380 (70 N static + aerodynamic force rising with v^2) at
# 50/160/200/250/300/330/360 km/h (std_*.csv study and our 50 km/h runs), and the constant 120 N
# of the en50318-2002 and benchmark-3mass presets.
STATIC_FORCES_N = {"dsa380@50": 72.2, "dsa380@160": 94.3, "dsa380@200": 108.1,
                   "dsa380@250": 129.7, "dsa380@300": 155.8, "dsa380@330": 173.6,
                   "dsa380@360": 193.6, "const120": 120.0}
STATIC_PRESAGS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0)


def static_trajectories(cls: str, presag: float, points: int = 201, line_ref: str | None = None):
    """(x, unloaded contact-wire height, elasticity) along the middle span, heights relative
    to the supports [m, m, m/N], with the dynamic runs' mesh (2D, 1 m elements). `line_ref`: a
    line preset or file instead of seed-<cls>."""
    from catenary_fmu.catenary import MeshOptions
    from catenary_fmu.line import load_line
    from catenary_fmu.statics import form_find

    line = load_line(line_ref or f"seed-{cls}").with_presag(presag)
    st = form_find(line, MeshOptions(element_length_m=1.0, dim=2))
    x, e = st.elasticity_profile(points_per_span=points)
    h0 = np.interp(x, st.model.x, st.contact_wire_profile()) - line.contact_wire_height_m
    return x, h0, e


def stage_statics() -> None:
    """Height of the contact wire under a constant force F along a span: h0(x) + e(x) F (the
    linear, small-force estimate). A pantograph that follows slowly moves along this line; its
    peak-to-peak is the geometry the pre-sag changes."""
    rows = []
    for cls in CLASSES:
        for p in STATIC_PRESAGS:
            x, h0, e = static_trajectories(cls, p)
            rec = {"class": cls, "presag_per_mille": p, "dip_mm": 1e3 * float(-h0.min()),
                   "e_min_mm_per_N": 1e3 * float(e.min()), "e_max_mm_per_N": 1e3 * float(e.max())}
            for name, F in STATIC_FORCES_N.items():
                h = h0 + e * F
                rec[f"ptp_mm_{name}"] = round(1e3 * float(np.ptp(h)), 2)
                rec[f"std_mm_{name}"] = round(1e3 * float(h.std()), 3)
                # signed cosine coefficients of the span harmonics n = 1, 2 (x from the support;
                # the span is symmetric): h = a0 + sum a_n cos(2 pi n x / L)
                ph = 2 * np.pi * (x - x[0]) / (x[-1] - x[0])
                for n in (1, 2):
                    a = 2 * np.trapezoid(h * np.cos(n * ph), ph) / (2 * np.pi)
                    rec[f"a{n}_mm_{name}"] = round(1e3 * float(a), 2)
            rows.append(rec)
            print(cls, p, "dip", round(rec["dip_mm"], 1), "ptp@108N", rec["ptp_mm_dsa380@200"],
                  "ptp@174N", rec["ptp_mm_dsa380@330"], flush=True)
    t = pd.DataFrame(rows)
    t.to_csv(OUT / "static_trajectory.csv", index=False)
    # the pre-sag that makes the static trajectory flattest (least std), per class and force
    flat = []
    for cls in CLASSES:
        tc = t[t["class"] == cls]
        rec = {"class": cls}
        for name in STATIC_FORCES_N:
            col = tc[f"std_mm_{name}"].to_numpy()
            i = int(np.argmin(col))
            # parabola through the grid minimum and its neighbours
            j = min(max(i, 1), len(col) - 2)
            pp = tc["presag_per_mille"].to_numpy()[j - 1:j + 2]
            a, b, _ = np.polyfit(pp, col[j - 1:j + 2], 2)
            vertex = float(-b / (2 * a)) if a > 0 else float(pp[1])
            rec[f"flattest_presag_{name}"] = round(vertex, 3)
        flat.append(rec)
    pd.DataFrame(flat).to_csv(OUT / "static_flattest_presag.csv", index=False)
    print(pd.DataFrame(flat).T.to_string())


# -- dynamic runs ------------------------------------------------------------------------------
def case_key(base: Path, overrides: tuple[str, ...]) -> str:
    h = hashlib.sha256(b"presag-investigation-v1\0" + base.read_bytes())
    for o in overrides:
        h.update(b"\0" + o.encode())
    return h.hexdigest()[:20]


def overrides_of(speed, presag, pantograph=None, extra=()) -> tuple[str, ...]:
    o = [f"run.speed_km_h={float(speed)!r}", f"line.presag_per_mille={float(presag)!r}"]
    if pantograph and pantograph != "dsa380":
        o.append(f'pantograph.1.preset="{pantograph}"')
    return tuple(o) + tuple(extra)


def run_case(cls: str, speed: float, presag: float, pantograph: str = "dsa380",
             extra: tuple[str, ...] = (), base: Path | None = None) -> dict:
    """One run (cached): the seed scenario of the class (or `base`) with the overrides, direct
    driver, and the EN 50367 statistics under several evaluation choices."""
    base = base or SCEN / f"seed-{cls}-330.toml"
    ov = overrides_of(speed, presag, pantograph, extra)
    path = CACHE / f"{case_key(base, ov)}.json"
    if path.exists():
        return json.loads(path.read_text())
    t0 = time.perf_counter()
    scenario, _ = load_run_scenario(base, ov)
    outcome = run_scenario(scenario, "direct", progress=progress_printer(
        f"{cls} {pantograph} {speed:g} km/h {presag:g} per mille {' '.join(extra)}".strip()))
    rec = {"class": cls, "speed_km_h": float(speed), "presag_per_mille": float(presag),
           "pantograph": pantograph, "extra": list(extra), "overrides": list(ov)}
    if outcome.error:
        rec["status"] = "failed"
        rec["error"] = outcome.error
    else:
        ts, v = outcome.ts, scenario.speed_m_s
        spans, fc = scenario.evaluation_spans, scenario.cutoff_hz

        def ev(sp, cut):
            return evaluate(ts, tuple(sp), cut, v)[0]

        std = ev(spans, fc)
        rec.update(status="ok", mean=std["mean"], std=std["std"],
                   contact_loss_percent=std["contact_loss_percent"],
                   max_uplift_at_support_mm=std["max_uplift_at_support_mm"],
                   actual_min=std["actual_min"], actual_max=std["actual_max"],
                   std_spans_3_13=ev((3, 13), fc)["std"],
                   std_cut_10hz=ev(spans, 10.0)["std"],
                   std_cut_200hz=ev(spans, 200.0)["std"],
                   std_per_span=[ev((k, k), fc)["std"] for k in range(spans[0], spans[1] + 1)])
        # the trajectory of the head in the evaluation section, on a 0.25 m grid
        x0, x1 = std["section_m"]
        x = ts.x_m[:, 0]
        grid = np.arange(x0, x1, 0.25)
        head = np.interp(grid, x, ts.head_height_m[:, 0])
        rec.update(head_ptp_mm=1e3 * float(np.ptp(head)), head_std_mm=1e3 * float(head.std()),
                   head_profile_x0_m=float(x0), head_profile_mm=[1e3 * float(h) for h in head])
    rec["wall_time_s"] = time.perf_counter() - t0
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec))
    tmp.replace(path)
    return rec


def run_plan() -> list[tuple]:
    """Every dynamic run of the investigation, cheapest-most-informative first."""
    plan = []
    # H2: the pantograph. Base class, the study's speeds and pre-sags, three presets.
    for pan in ("dsa380", "en50318-2002", "benchmark-3mass"):
        for v in (200.0, 330.0, 160.0, 250.0, 300.0, 360.0):
            for p in ALL_PRESAGS:
                plan.append(("base", v, p, pan, ()))
    # H3: low speeds (the pantograph follows the static geometry), base class, DSA380
    for v in (100.0, 50.0):
        for p in ALL_PRESAGS:
            plan.append(("base", v, p, "dsa380", ()))
    # H4: smoothness in speed between 300 and 360 km/h, base class, DSA380, paper's pre-sags
    for v in (310.0, 320.0, 340.0, 350.0):
        for p in PAPER_PRESAGS:
            plan.append(("base", v, p, "dsa380", ()))
    # H2 continued: tension classes with a constant-uplift pantograph (EN 50318 set)
    for cls in ("low", "high"):
        for v in (200.0, 300.0, 360.0):
            for p in ALL_PRESAGS:
                plan.append((cls, v, p, "en50318-2002", ()))
    # H5: is std(pre-sag) smooth and single-minimum? finer pre-sags, base class, DSA380
    for v in (200.0, 330.0):
        for p in (0.1, 0.3, 0.4, 0.7):
            plan.append(("base", v, p, "dsa380", ()))
    return plan


def stage_runs(limit: int | None = None) -> None:
    plan = run_plan()
    for i, (cls, v, p, pan, extra) in enumerate(plan[:limit]):
        rec = run_case(cls, v, p, pan, extra)
        print(f"[{i + 1}/{len(plan)}] {cls} {pan} {v:g} km/h {p:g} per mille: "
              + (f"std {rec['std']:.2f} N, mean {rec['mean']:.1f} N, "
                 f"{rec['wall_time_s']:.1f} s" if rec["status"] == "ok" else rec["error"]),
              flush=True)


def all_runs() -> pd.DataFrame:
    rows = []
    for f in sorted(CACHE.glob("*.json")):
        r = json.loads(f.read_text())
        if r.get("status") == "ok":
            rows.append({k: v for k, v in r.items() if k not in ("head_profile_mm",)})
    return pd.DataFrame(rows)


# -- H5: pre-sag shape and steady-arm static load (line variants of seed-base) -------------------
VARIANTS = {
    # the pre-sag parabola through the first and last droppers instead of the supports
    "end-droppers": '[presag]\nshape = "end_droppers"\n',
    # the steady arm carries no static vertical load (the wire height at the support is a result)
    "free-steady-arm": "[steady_arm]\nholds_contact_wire_height = false\n",
}
VARIANT_DIR = ROOT / "results" / "presag-investigation" / "variants"


def variant_files(name: str) -> tuple[Path, Path]:
    """A line file extending seed-base with the variant, and seed-base-330.toml using it."""
    VARIANT_DIR.mkdir(parents=True, exist_ok=True)
    line = VARIANT_DIR / f"seed-base-{name}.toml"
    line.write_text(f'[line]\nextends = "seed-base"\nname = "seed-base-{name}"\n'
                    + VARIANTS[name])
    text = (SCEN / "seed-base-330.toml").read_text()
    assert text.count('preset = "seed-base"') == 1
    scen = VARIANT_DIR / f"seed-base-{name}-330.toml"
    scen.write_text(text.replace('preset = "seed-base"', f'file = "{line.name}"'))
    return line, scen


def stage_variants() -> None:
    rows = []
    for name in (None, *VARIANTS):
        line, scen = variant_files(name) if name else (None, None)
        for p in (0.0, 0.2, 0.5):
            x, h0, e = static_trajectories("base", p, line_ref=str(line) if line else None)
            rec = {"variant": name or "study (supports, steady arm holds height)",
                   "presag_per_mille": p, "dip_mm": round(-1e3 * float(h0.min()), 1),
                   "height_at_first_dropper_mm":
                       round(1e3 * float(np.interp(x[0] + 5.0, x, h0)), 1),
                   "e_min_mm_per_N": round(1e3 * float(e.min()), 3),
                   "e_max_mm_per_N": round(1e3 * float(e.max()), 3),
                   "static_ptp_mm_108N": round(1e3 * float(np.ptp(h0 + 108.1 * e)), 1),
                   "static_ptp_mm_174N": round(1e3 * float(np.ptp(h0 + 173.6 * e)), 1)}
            for v in (200.0, 330.0):
                if name and p == 0.2 and name == "free-steady-arm":
                    continue  # run budget: 0 and 0.5 for this variant
                if name and p == 0.0 and name == "end-droppers":
                    continue  # identical to the study's line at zero pre-sag
                r = run_case("base", v, p, base=scen) if name else run_case("base", v, p)
                rec[f"std_{v:g}"] = round(r["std"], 2)
            rows.append(rec)
            print(rec, flush=True)
    pd.DataFrame(rows).to_csv(OUT / "h5_line_variants.csv", index=False)


# -- tables of the runs ----------------------------------------------------------------------------
def pantograph_modes() -> pd.DataFrame:
    """Undamped vertical modes of each pantograph preset standing on the static stiffness of the
    contact wire (1/elasticity, in series with the penalty contact stiffness), at mid-span and at
    the support, and the speeds at which the n-th harmonic of the span-passing frequency v/L
    meets the lowest mode (v_n = f1 L / n)."""
    from pantograph_fmu import load_preset

    rows = []
    for cls in CLASSES:
        x, h0, e = static_trajectories(cls, 0.0)
        L = float(x[-1] - x[0])
        for pan in ("dsa380", "en50318-2002", "benchmark-3mass"):
            pp = load_preset(pan)
            m = np.asarray(pp.masses_kg)
            k = np.asarray(pp.stiffness_N_per_m)
            for where, ew in (("mid-span", float(e.max())), ("support", float(e.min())),
                              ("span mean", float(e.mean()))):
                kc = 1.0 / (ew + 1.0 / pp.contact_stiffness_N_per_m)
                n = m.size
                K = np.zeros((n, n))
                for i in range(n):  # spring i joins mass i to mass i+1 (the last to the roof)
                    K[i, i] += k[i]
                    if i + 1 < n:
                        K[i + 1, i + 1] += k[i]
                        K[i, i + 1] -= k[i]
                        K[i + 1, i] -= k[i]
                K[0, 0] += kc
                w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag(m), K)).real)
                f = np.sqrt(w2) / (2 * np.pi)
                rows.append({"class": cls, "pantograph": pan, "where": where,
                             "k_catenary_N_per_m": round(kc, 0), "total_mass_kg": float(m.sum()),
                             **{f"f{i + 1}_hz": round(float(fi), 2) for i, fi in enumerate(f)},
                             **{f"v{j}_km_h": round(3.6 * float(f[0]) * L / j, 0)
                                for j in (1, 2, 3)}})
    return pd.DataFrame(rows)


def spread(t: pd.DataFrame, presags, relative: bool) -> pd.Series:
    s = t[list(presags)]
    d = s.max(axis=1) - s.min(axis=1)
    return d / s.mean(axis=1) if relative else d


def sens_rows(t: pd.DataFrame, label: dict) -> list[dict]:
    out = []
    for m, (_, presags, rel) in MEASURES.items():
        if not all(p in t.columns for p in presags):
            continue
        S = spread(t, presags, rel)
        out.append({**label, "measure": m, **{f"{v:g}": round(float(S[v]), 3) for v in S.index}})
    return out


def grid(df: pd.DataFrame, value: str = "std", **where) -> pd.DataFrame:
    sel = df
    for k, v in where.items():
        sel = sel[sel[k] == v]
    return sel.pivot_table(index="speed_km_h", columns="presag_per_mille", values=value)


def stage_tables() -> None:
    df = all_runs()
    df = df[df["extra"].apply(len) == 0]
    base = df[df["class"] == "base"]
    # consistency: our reruns against the study's table
    study = study_table("base")
    d = grid(base, pantograph="dsa380")
    common = [(v, p) for v in study.index for p in study.columns
              if v in d.index and p in d.columns and not np.isnan(d.loc[v, p])]
    dev = max(abs(d.loc[v, p] - study.loc[v, p]) for v, p in common)
    print(f"reruns vs docs/seed-presag/coarse/std_base.csv: {len(common)} points, largest difference "
          f"{dev:.2e} N")

    # H2: the pantograph (base class)
    rows, sens, best = [], [], []
    for pan in ("dsa380", "en50318-2002", "benchmark-3mass"):
        t = grid(base, pantograph=pan)
        tm = grid(base, "mean", pantograph=pan)
        t = t.loc[[v for v in STUDY_SPEEDS if v in t.index]]
        for v in t.index:
            rows.append({"pantograph": pan, "speed_km_h": v,
                         "mean_N": round(float(tm.loc[v].mean()), 1),
                         **{f"std_{p:g}": round(float(t.loc[v, p]), 2) for p in t.columns}})
            r = t.loc[v]
            best.append({"pantograph": pan, "speed_km_h": v,
                         "argmin_paper": float(r[list(PAPER_PRESAGS)].idxmin()),
                         "argmin_all": float(r.idxmin())})
        sens += sens_rows(t, {"pantograph": pan, "class": "base"})
    pd.DataFrame(rows).to_csv(OUT / "h2_pantographs_std.csv", index=False)
    pd.DataFrame(best).to_csv(OUT / "h2_argmin.csv", index=False)
    # H2: tension classes with the constant-uplift EN 50318 pantograph
    en = df[df["pantograph"] == "en50318-2002"]
    trow = []
    for cls in CLASSES:
        t = grid(en[en["class"] == cls])
        t = t.loc[[v for v in (200.0, 300.0, 360.0) if v in t.index]]
        sens += sens_rows(t, {"pantograph": "en50318-2002", "class": cls})
        for v in t.index:
            trow.append({"class": cls, "speed_km_h": v,
                         **{f"std_{p:g}": round(float(t.loc[v, p]), 2) for p in t.columns}})
    pd.DataFrame(trow).to_csv(OUT / "h2_en50318_classes_std.csv", index=False)
    pd.DataFrame(sens).to_csv(OUT / "h2_sensitivity.csv", index=False)

    # H3: low speeds (base, DSA380)
    ds = base[base["pantograph"] == "dsa380"]
    low = []
    for v in (50.0, 100.0, 160.0, 200.0, 250.0):
        for p in ALL_PRESAGS:
            r = ds[(ds["speed_km_h"] == v) & (ds["presag_per_mille"] == p)]
            if r.empty:
                continue
            r = r.iloc[0]
            low.append({"speed_km_h": v, "presag_per_mille": p, "mean_N": round(r["mean"], 1),
                        "std_N": round(r["std"], 2),
                        "std_per_v2_N_at_200": round(r["std"] * (200.0 / v) ** 2, 1),
                        "head_ptp_mm": round(r["head_ptp_mm"], 1),
                        "head_std_mm": round(r["head_std_mm"], 2)})
    pd.DataFrame(low).to_csv(OUT / "h3_low_speed.csv", index=False)

    # H4: speed grid 300-360 and evaluation choices (base, DSA380)
    fine = []
    for v in sorted(ds["speed_km_h"].unique()):
        if v < 300:
            continue
        for p in PAPER_PRESAGS:
            r = ds[(ds["speed_km_h"] == v) & (ds["presag_per_mille"] == p)]
            if r.empty:
                continue
            r = r.iloc[0]
            ps = np.asarray(r["std_per_span"])
            fine.append({"speed_km_h": v, "presag_per_mille": p, "std_N": round(r["std"], 2),
                         "per_span_min": round(float(ps.min()), 2),
                         "per_span_max": round(float(ps.max()), 2),
                         "std_spans_3_13": round(r["std_spans_3_13"], 2)})
    fine = pd.DataFrame(fine)
    fine.to_csv(OUT / "h4_speed_grid.csv", index=False)
    ev = []
    for col in ("std", "std_spans_3_13", "std_cut_10hz", "std_cut_200hz"):
        t = grid(ds, col)
        t = t.loc[[v for v in STUDY_SPEEDS if v in t.index]]
        for m in ("abs_paper", "rel_all"):
            _, presags, rel = MEASURES[m]
            S = spread(t, presags, rel)
            ev.append({"evaluation": col, "measure": m,
                       **{f"{v:g}": round(float(S[v]), 3) for v in S.index}})
    pd.DataFrame(ev).to_csv(OUT / "h4_evaluation.csv", index=False)

    scan = grid(ds).loc[[200.0, 330.0]].round(2)
    scan.to_csv(OUT / "h5_presag_scan.csv")

    modes = pantograph_modes()
    modes.to_csv(OUT / "pantograph_modes.csv", index=False)
    for f in sorted(OUT.glob("h[2-5]*.csv")) + [OUT / "pantograph_modes.csv"]:
        print(f"\n== {f.name}")
        print(pd.read_csv(f).to_string(index=False))


# -- where in frequency the pre-sag acts (a few runs again, the force profile kept) --------------
HARMONIC_CASES = [("base", v, p, pan) for pan in ("dsa380", "en50318-2002")
                  for v in (200.0, 330.0) for p in ALL_PRESAGS]


def force_profile(cls, speed, presag, pantograph="dsa380"):
    """The filtered contact force (EN 50367 filter of orchestrator.metrics) on a 0.25 m grid of
    the evaluation section, cached."""
    from orchestrator.analysis.metrics import lowpass_zero_phase

    base = SCEN / f"seed-{cls}-330.toml"
    ov = overrides_of(speed, presag, pantograph)
    path = CACHE / f"{case_key(base, ov + ('profile',))}.json"
    if path.exists():
        return json.loads(path.read_text())
    scenario, _ = load_run_scenario(base, ov)
    outcome = run_scenario(scenario, "direct", progress=progress_printer(
        f"profile: {cls} {pantograph} {speed:g} km/h {presag:g} per mille"))
    ts = outcome.ts
    std = evaluate(ts, scenario.evaluation_spans, scenario.cutoff_hz, scenario.speed_m_s)[0]
    x0, x1 = std["section_m"]
    f = lowpass_zero_phase(ts.contact_force_N[:, 0], 1.0 / scenario.time_step_s,
                           scenario.cutoff_hz)
    g = np.arange(x0, x1, 0.25)
    rec = {"x0_m": x0, "dx_m": 0.25, "std": std["std"],
           "force_N": [float(v) for v in np.interp(g, ts.x_m[:, 0], f)]}
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec))
    return rec


def stage_harmonics() -> None:
    """Split each force record of HARMONIC_CASES into its span-periodic part (the mean over the
    five evaluation spans at the same place in the span: the steady response to the line's
    periodic geometry and elasticity) and the rest (waves, transients), and the periodic part
    into span harmonics n = 1..10 (n/L cycles per m; n = 5 is the dropper spacing)."""
    rows = []
    for cls, v, p, pan in HARMONIC_CASES:
        rec = force_profile(cls, v, p, pan)
        f = np.asarray(rec["force_N"])
        per_span = int(round(50.0 / rec["dx_m"]))
        spans = f[: per_span * (f.size // per_span)].reshape(-1, per_span)
        periodic = spans.mean(axis=0)
        rest = spans - periodic
        c = np.fft.rfft(periodic - periodic.mean()) / per_span
        amp = 2 * np.abs(c)  # amplitude of each span harmonic [N]
        rows.append({"pantograph": pan, "speed_km_h": v, "presag_per_mille": p,
                     "std_N": round(float(spans.std()), 2),
                     "std_periodic_N": round(float(periodic.std()), 2),
                     "std_rest_N": round(float(rest.std()), 2),
                     **{f"amp_n{n}_N": round(float(amp[n]), 2) for n in range(1, 11)},
                     **{f"hz_n{n}": round(v / 3.6 * n / 50.0, 2) for n in (1, 2, 5)}})
        print(rows[-1], flush=True)
    pd.DataFrame(rows).to_csv(OUT / "harmonics.csv", index=False)


if __name__ == "__main__":
    stages = sys.argv[1:] or ["measures", "statics", "runs", "tables", "harmonics", "variants"]
    OUT.mkdir(parents=True, exist_ok=True)
    for s in stages:
        if s == "runs":
            stage_runs()
        else:
            globals()[f"stage_{s}"]()

"""The seed paper's pre-sag study made robust (issue 13): the fine grid of the measures file, each
built-in pantograph, the modelling choices the seed leaves open as variants, every std with its
span-to-span scatter, and each finding judged holds / differs / undecided under the measures
fixed before the grid was run (references/seed_measures.toml, seed_measures.py), beside the
earliest measures on the 4-point pre-sag subset.

A study is a set of cases (pantograph, variant) x tension class; each is a sweep over speed x
pre-sag (direct driver, sweep.py: stored as each run ends, resumable: the same call runs only
what is missing). `run_study(plan, out)` runs them and writes under `out`:

- `cases/<pantograph>/<variant>/<class>/`: the sweep (its runs, its table);
- `std_<pantograph>_<variant>_<class>.csv`: std and span scatter per speed and pre-sag;
  `span_std_<pantograph>_<variant>_<class>.csv`: the std of each evaluated span (the paired
  verdicts are computed from these);
- `fig5_std_base.png`, `fig7_std_low.png`, `fig8_std_high.png` per pantograph (reference
  variant) with the span-to-span band, `fig9_optimal_presag_<pantograph>.png` with the band of
  pre-sags not established worse than the optimum;
- `verdicts.json` (every verdict with its numbers) and `verdicts.md` (the tables: finding x
  pantograph with the overall verdict, finding x variant).

Variants (line options, written as line files that extend each class's preset):
`presag-end-droppers` (the pre-sag parabola between the end droppers, not the supports),
`steady-arm-no-load` (the steady arm carries no static vertical load), `straight-contact-wire`
(the contact wire straight between droppers, as simpler models have it).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .seed_measures import (DIFFERS, HOLDS, UNDECIDED, Tables, earliest, judge, load_measures,
                            optimum)
from .sweep import Sweep, run_sweep, toml_value

log = logging.getLogger(__name__)

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PANTOGRAPHS = ("dsa380", "en50318-2002", "benchmark-3mass")
# variant -> (line-file sections over the class's preset, scenario [line] keys, what it is)
VARIANTS = {
    "reference": ({}, {}, "the line presets as they are (pre-sag parabola through the supports, "
                          "steady arm holding the design height, contact wire sagging between "
                          "droppers)"),
    "presag-end-droppers": ({"presag": {"shape": "end_droppers"}}, {},
                            "the pre-sag parabola between the end droppers of each span"),
    "steady-arm-no-load": ({"steady_arm": {"holds_contact_wire_height": False}}, {},
                           "the steady arm carries no static vertical load"),
    "straight-contact-wire": ({}, {"contact_wire_shape": "straight"},
                              "the contact wire straight between droppers"),
}
QUICK = {"classes": ("base",), "speeds": (200.0, 330.0), "presags": (0.0, 0.2, 0.5),
         "pantographs": ("dsa380",), "variants": ("reference",)}


@dataclass(frozen=True)
class Plan:
    classes: tuple[str, ...]
    speeds: tuple[float, ...]
    presags: tuple[float, ...]
    pantographs: tuple[str, ...] = PANTOGRAPHS
    variants: tuple[str, ...] = tuple(VARIANTS)
    variant_pantograph: str = "dsa380"  # the variants are run with this pantograph
    measures: dict = field(default_factory=load_measures, compare=False)

    def cases(self) -> list[tuple[str, str, str]]:
        """(pantograph, variant, class), the base class first (every pantograph, then every
        variant), then the other classes: a study stopped part-way has judged cases across
        pantographs and variants rather than one pantograph in every class."""
        order = sorted(self.classes, key=lambda c: (c != "base", self.classes.index(c)))
        out = []
        for c in order:
            out += [(p, "reference", c) for p in self.pantographs]
            out += [(self.variant_pantograph, v, c) for v in self.variants if v != "reference"]
        return out

    @property
    def n_runs(self) -> int:
        return len(self.cases()) * len(self.speeds) * len(self.presags)


def full_plan() -> Plan:
    m = load_measures()
    g = m["grid"]
    return Plan(classes=tuple(g["classes"]), speeds=tuple(float(v) for v in g["speeds_km_h"]),
                presags=tuple(float(p) for p in g["presags_per_mille"]), measures=m)


def quick_plan() -> Plan:
    return Plan(classes=QUICK["classes"], speeds=QUICK["speeds"], presags=QUICK["presags"],
                pantographs=QUICK["pantographs"], variants=QUICK["variants"])


def subset_plan(plan: Plan, classes=None, pantographs=None, variants=None) -> Plan:
    """The part of `plan` with only the named classes, pantographs and variants (None: all of
    the plan's); a name the plan does not have is a StudyError naming what it has."""
    picked = {}
    for key, names in (("classes", classes), ("pantographs", pantographs),
                       ("variants", variants)):
        have = getattr(plan, key)
        if names is None:
            continue
        names = tuple(dict.fromkeys(names))
        bad = [n for n in names if n not in have]
        if bad or not names:
            raise StudyError(f"--{key}: {', '.join(map(repr, bad)) or 'nothing given'}: expected "
                             f"a comma-separated choice of {', '.join(have)}")
        picked[key] = tuple(n for n in have if n in names)  # the plan's order
    if not picked:
        return plan
    out = Plan(classes=picked.get("classes", plan.classes), speeds=plan.speeds,
               presags=plan.presags, pantographs=picked.get("pantographs", plan.pantographs),
               variants=picked.get("variants", plan.variants),
               variant_pantograph=plan.variant_pantograph, measures=plan.measures)
    if not out.cases():
        raise StudyError("--pantographs / --variants: no case left (the variants run with "
                         f"the pantograph {plan.variant_pantograph!r})")
    return out


def case_scenario(out: Path, pantograph: str, variant: str, cls: str) -> Path:
    """The base scenario of one case (the class's shipped scenario with the pantograph and the
    variant's line), written under out/bases (its sources say where each value comes from)."""
    import tomllib

    src = SCENARIOS / f"seed-{cls}-330.toml"
    data = tomllib.loads(src.read_text(encoding="utf-8"))
    sections, line_keys, what = VARIANTS[variant]
    bases = out / "bases"
    bases.mkdir(parents=True, exist_ok=True)
    line = dict(data["line"])
    if sections:
        lf = bases / f"line-{cls}-{variant}.toml"
        text = [f"# {what} (ocl-cosim pre-sag study variant {variant!r})", "[line]",
                f"extends = {toml_value(line.pop('preset'))}"]
        for sec, kv in sections.items():
            text.append(f"[{sec}]")
            text += [f"{k} = {toml_value(v)}" for k, v in kv.items()]
        text += ["[sources]"] + [f'"{sec}.{k}" = "chosen: the study variant {variant}: {what}"'
                                 for sec, kv in sections.items() for k in kv]
        lf.write_text("\n".join(text) + "\n", encoding="utf-8")
        line["file"] = lf.name
    line.update(line_keys)
    pan = [dict(p) for p in data["pantograph"]]
    pan[0]["preset"] = pantograph
    sources = dict(data.get("sources", {}))
    sources["pantograph.preset"] = (f"chosen: the study's pantograph {pantograph!r} (built-in "
                                    "preset, pantograph_fmu/presets.toml)")
    for k in line_keys:
        sources[f"line.{k}"] = f"chosen: the study variant {variant}: {what}"
    if sections:
        sources["line.file"] = f"chosen: the study variant {variant}: {what}"
        sources.pop("line.preset", None)
    name = f"seed-{cls}-{pantograph}-{variant}"
    lines = ["[scenario]", f"name = {toml_value(name)}", "", "[line]"]
    lines += [f"{k} = {toml_value(v)}" for k, v in line.items()]
    for p in pan:
        lines += ["", "[[pantograph]]"] + [f"{k} = {toml_value(v)}" for k, v in p.items()]
    for sec in ("run", "evaluation"):
        lines += ["", f"[{sec}]"] + [f"{k} = {toml_value(v)}" for k, v in data[sec].items()]
    lines += ["", "[sources]"] + [f"{toml_value(k)} = {toml_value(v)}" for k, v in sources.items()]
    path = bases / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _tables(rows: list[dict], plan: Plan, label: str) -> Tables:
    n_v, n_p = len(plan.speeds), len(plan.presags)
    std = np.full((n_v, n_p), np.nan)
    spans = None
    for k, r in enumerate(rows):
        i, j = divmod(k, n_p)
        if r.get("status") != "ok":
            raise StudyError(f"{label}: run {' '.join(r.get('overrides', []))} {r.get('status')}"
                             f" ({r.get('error', 'not run')}): the verdicts need every run; run "
                             "the same command again to redo it")
        m = r["metrics"][0]
        if "span_std" not in m:
            raise StudyError(f"{label}: a stored run without span_std (made by an older "
                             "version): delete its folder's runs/ to run it again")
        if spans is None:
            spans = np.full((n_v, n_p, len(m["span_std"])), np.nan)
        std[i, j] = m["std"]
        spans[i, j] = m["span_std"]
    return Tables(speeds=plan.speeds, presags=plan.presags, span_std=spans, std=std)


class StudyError(ValueError):
    """A study that cannot be judged (runs failed or missing); the message says which."""


CATENARY_MODELS = ("full", "modal")


def run_study(plan: Plan, out: Path, workers: int | None = None, say=log.info,
              stop=None, catenary_model: str = "full") -> dict | None:
    """Every case's sweep (resumable), then the verdicts, tables and figures; None when `stop`
    ended it first (nothing judged; the same call resumes). `catenary_model`: "full" (the
    reference, the study's runs as they were made) or "modal" (the fast path: each run with
    run.catenary_model = "modal", so its stored runs are other runs than the full model's)."""
    if catenary_model not in CATENARY_MODELS:
        raise StudyError(f"catenary model: expected one of {', '.join(CATENARY_MODELS)}, got "
                         f"{catenary_model!r}")
    axes_extra = () if catenary_model == "full" else (("run.catenary_model", (catenary_model,)),)
    out.mkdir(parents=True, exist_ok=True)
    cases = plan.cases()
    say(f"pre-sag study: {len(cases)} cases x {len(plan.speeds)} speeds x {len(plan.presags)} "
        f"pre-sags = {plan.n_runs} runs")
    tables: dict[tuple[str, str], dict[str, Tables]] = {}
    for n, (pan, var, cls) in enumerate(cases, 1):
        base = case_scenario(out, pan, var, cls)
        sweep = Sweep(name=f"{pan}/{var}/{cls}", origin="seed-presag study", base=base,
                      driver="direct", axes=(("run.speed_km_h", plan.speeds),
                                             ("line.presag_per_mille", plan.presags),
                                             *axes_extra))
        say(f"case {n}/{len(cases)}: pantograph {pan}, variant {var}, {cls} class")
        rows = run_sweep(sweep, out / "cases" / pan / var / cls, workers, say=say, stop=stop)
        if stop is not None and stop():
            return None
        tables.setdefault((pan, var), {})[cls] = _tables(rows, plan, sweep.name)
    result = judge_study(plan, tables)
    result["catenary_model"] = catenary_model
    write_outputs(out, plan, tables, result)
    return result


def overall(verdicts: list[str]) -> str:
    """Across pantographs: holds / differs when all agree, 'depends on the pantograph' when
    some hold and some differ, else undecided ('not judged' when the grid lacks its class)."""
    if verdicts and all(v == HOLDS for v in verdicts):
        return HOLDS
    if verdicts and all(v == DIFFERS for v in verdicts):
        return DIFFERS
    if HOLDS in verdicts and DIFFERS in verdicts:
        return "depends on the pantograph"
    return UNDECIDED if verdicts else "not judged"


def judge_study(plan: Plan, tables: dict) -> dict:
    measures = plan.measures
    subset = [p for p in measures["earliest"]["presags_per_mille"] if p in plan.presags]
    cases = {}
    for (pan, var), t in tables.items():
        early = earliest(t, presags=tuple(subset)) if len(subset) >= 2 else []
        cases[f"{pan}/{var}"] = {"pantograph": pan, "variant": var,
                                 "verdicts": judge(t, measures), "earliest": early,
                                 "optimum": {c: _optima(tt, plan) for c, tt in t.items()}}
    ids = [f["id"] for f in measures["finding"]]
    by_pan = {pan: {f["id"]: f["verdict"] for f in cases[f"{pan}/reference"]["verdicts"]}
              for pan in plan.pantographs if f"{pan}/reference" in cases}
    table = {i: {"by_pantograph": {p: v.get(i) for p, v in by_pan.items()},
                 "overall": overall([v[i] for v in by_pan.values() if i in v])} for i in ids}
    ref = cases.get(f"{plan.variant_pantograph}/reference")
    if ref:
        ref_v = {f["id"]: f["verdict"] for f in ref["verdicts"]}
        for var in plan.variants:
            if var == "reference" or f"{plan.variant_pantograph}/{var}" not in cases:
                continue
            vv = {f["id"]: f["verdict"] for f in cases[f"{plan.variant_pantograph}/{var}"]
                  ["verdicts"]}
            for i in ids:
                if i in table and i in vv:
                    table[i].setdefault("by_variant", {})[var] = vv[i]
                    table[i].setdefault("changed_by", [])
                    if vv[i] != ref_v.get(i):
                        table[i]["changed_by"].append(var)
    return {"grid": {"classes": list(plan.classes), "speeds_km_h": list(plan.speeds),
                     "presags_per_mille": list(plan.presags)},
            "pantographs": list(plan.pantographs), "variants": list(plan.variants),
            "cases": cases, "table": table}


def _optima(t: Tables, plan: Plan) -> list[dict]:
    conf = float(plan.measures["grid"].get("confidence", 0.95))
    out = []
    for v in t.speeds:
        best, lo, hi = optimum(t, v, conf)
        out.append({"speed_km_h": v, "optimum_per_mille": best, "band": [lo, hi]})
    return out


def write_outputs(out: Path, plan: Plan, tables: dict, result: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    figure_no = {"base": 5, "low": 7, "high": 8}
    for (pan, var), t in tables.items():
        for cls, tt in t.items():
            sd = np.std(tt.span_std, axis=2, ddof=1)
            frame = {}
            for j, p in enumerate(tt.presags):
                frame[f"std_{p:g}"] = tt.std[:, j]
                frame[f"span_sd_{p:g}"] = sd[:, j]
            pd.DataFrame(frame, index=pd.Index(tt.speeds, name="speed_km_h")).to_csv(
                out / f"std_{pan}_{var}_{cls}.csv")
            # the std of every evaluated span: what the paired verdicts are computed from
            spans = tt.span_std.reshape(-1, tt.span_std.shape[2])
            grid = pd.MultiIndex.from_product([tt.speeds, tt.presags],
                                              names=["speed_km_h", "presag_per_mille"])
            pd.DataFrame(spans, index=grid, columns=[f"span_{k + 1}_std" for k in
                                                     range(spans.shape[1])]).to_csv(
                out / f"span_std_{pan}_{var}_{cls}.csv")
            if var != "reference":
                continue
            fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
            cmap = plt.get_cmap("viridis")
            for j, p in enumerate(tt.presags):
                color = cmap(j / max(len(tt.presags) - 1, 1))
                ax.plot(tt.speeds, tt.std[:, j], "o-", ms=3, color=color,
                        label=f"{p:g} per mille")
                ax.fill_between(tt.speeds, tt.std[:, j] - sd[:, j], tt.std[:, j] + sd[:, j],
                                color=color, alpha=0.12, lw=0)
            ax.set_xlabel("speed [km/h]")
            ax.set_ylabel("contact-force std [N]")
            ax.set_title(f"seed Fig. {figure_no.get(cls, '')}: {cls} class, pantograph {pan} "
                         "(band: span-to-span sd)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, ncol=2, title="pre-sag")
            fig.savefig(out / f"fig{figure_no.get(cls, 0)}_std_{cls}"
                              f"{'' if pan == plan.pantographs[0] else '_' + pan}.png", dpi=110)
            plt.close(fig)
    for pan in plan.pantographs:
        case = result["cases"].get(f"{pan}/reference")
        if not case:
            continue
        fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
        for cls, opt in case["optimum"].items():
            v = [o["speed_km_h"] for o in opt]
            ax.plot(v, [o["optimum_per_mille"] for o in opt], "o-", label=f"{cls} class")
            ax.fill_between(v, [o["band"][0] for o in opt], [o["band"][1] for o in opt],
                            alpha=0.15, lw=0)
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel("optimal pre-sag [per mille]")
        ax.set_title(f"seed Fig. 9: pre-sag of least std, pantograph {pan} (band: not "
                     "established worse, paired)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.savefig(out / f"fig9_optimal_presag{'' if pan == plan.pantographs[0] else '_' + pan}"
                          ".png", dpi=110)
        plt.close(fig)
    (out / "verdicts.json").write_text(json.dumps(result, indent=1, default=float))
    (out / "verdicts.md").write_text(verdicts_markdown(plan, result), encoding="utf-8")


def verdicts_markdown(plan: Plan, result: dict) -> str:
    names = {f["id"]: f["seed"] for f in plan.measures["finding"]}
    pans = [p for p in plan.pantographs if f"{p}/reference" in result["cases"]]
    variants = [v for v in plan.variants if v != "reference"]
    head = ["finding", *pans, "overall", *[f"{plan.variant_pantograph}, {v}" for v in variants]]
    lines = [f"Catenary model: {result.get('catenary_model', 'full')}"
             + (" (the fast path: docs/seed-presag/README.md says how it compares)"
                if result.get("catenary_model", "full") != "full" else " (the reference)")
             + ".", "",
             f"Grid: classes {', '.join(plan.classes)}; speeds {', '.join(f'{v:g}' for v in plan.speeds)} km/h; "
             f"pre-sags {', '.join(f'{p:g}' for p in plan.presags)} per mille. Measures: "
             "orchestrator/studies/references/seed_measures.toml (fixed before the grid ran).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, row in result["table"].items():
        cells = [names.get(i, i)] + [row["by_pantograph"].get(p) or "not judged" for p in pans]
        cells.append(f"**{row['overall']}**")
        cells += [row.get("by_variant", {}).get(v, "-") for v in variants]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    # how each verdict came about: at how many of the speeds (or classes) it is judged on each
    # finding was established (h), contradicted (d) or within the paired scatter (u)
    keys = [f"{p}/reference" for p in pans] + [f"{plan.variant_pantograph}/{v}" for v in variants
                                               if f"{plan.variant_pantograph}/{v}" in result["cases"]]
    lines += ["", "Per speed (or class) judged: holds / differs / undecided", "",
              "| finding | " + " | ".join(k.replace("/", ", ") for k in keys) + " |",
              "|" + "---|" * (len(keys) + 1)]
    for i in result["table"]:
        cells = []
        for k in keys:
            f = next((f for f in result["cases"][k]["verdicts"] if f["id"] == i), None)
            per = [q["verdict"] for q in (f or {}).get("per", [])]
            cells.append(f"{per.count(HOLDS)} / {per.count(DIFFERS)} / {per.count(UNDECIDED)}"
                         if per else "-")
        lines.append(f"| {names.get(i, i)} | " + " | ".join(cells) + " |")
    early = {p: result["cases"][f"{p}/reference"].get("earliest") or [] for p in pans}
    if any(early.values()):
        subset = [p for p in plan.measures["earliest"]["presags_per_mille"] if p in plan.presags]
        ids = list(dict.fromkeys(e["id"] for rows in early.values() for e in rows))
        lines += ["", f"The earliest measures (commit {plan.measures['earliest'].get('commit', '?')}: "
                  "relative spread, end points) on the pre-sags "
                  f"{', '.join(f'{p:g}' for p in subset)} per mille, beside the verdicts above "
                  "(holds: True / False; the numbers in verdicts.json):", "",
                  "| finding | " + " | ".join(pans) + " |", "|" + "---|" * (len(pans) + 1)]
        for i in ids:
            got = {p: next((e for e in early[p] if e["id"] == i), None) for p in pans}
            lines.append(f"| {i} | " + " | ".join(
                "-" if got[p] is None else str(got[p]["holds"]) for p in pans) + " |")
        lines += ["", "Their numbers:", "", "| finding | pantograph | numbers |", "|---|---|---|"]
        lines += [f"| {e['id']} | {p} | {e['numbers']} |" for p in pans for e in early[p]]
    return "\n".join(lines) + "\n"

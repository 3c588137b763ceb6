"""Accuracy of the fast catenaries (modal, moving window) against the full model on the long
cases (issue 12).

Runs every case of the acceptance (EN 50318:2002 at 250 and 300 km/h, the two-pantograph train,
the seed line seed-low/base/high at 200, 300, 360 km/h with pre-sag 0, 0.5, 1.0 per mille, the
40-span line) with the full and the modal catenary in the direct driver, and the convergence of
the modal model in its cut-off frequency on the EN 50318 300 km/h case; writes the tables into
docs/fast_catenary.md (between the markers) and every number into docs/fast_catenary.json.
Results of the full model are kept in the JSON and reused (they do not depend on the fast path):
--rerun-full computes them again.

    OPENBLAS_NUM_THREADS=1 python docs/scripts/fast_catenary_accuracy.py [--only NAME ...]
        [--skip-convergence] [--rerun-full]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from catenary_fmu.core import MODAL_CUTOFF_HZ, WINDOW_MID_M
from orchestrator.analysis.evaluation import evaluate
from orchestrator.cli.progress import progress_printer
from orchestrator.runs.drivers import run_scenario
from orchestrator.scenario import parse_scenario, read_scenario_data

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "fast_catenary.md"
DATA = ROOT / "docs" / "fast_catenary.json"
STATS = ("mean", "std", "statistical_max", "statistical_min", "actual_max", "actual_min",
         "max_uplift_at_support_mm")
SHORT = {"mean": "mean", "std": "std", "statistical_max": "stat max", "statistical_min": "stat min",
         "actual_max": "act max", "actual_min": "act min", "max_uplift_at_support_mm": "uplift"}
CONVERGENCE_HZ = (40.0, 50.0, 60.0, 80.0, 100.0, 120.0)
MID_ZONES_M = (0.0, 150.0, 300.0, 600.0, 900.0)  # the window's middle zone, each side
WINDOW_CASES = ("seed-low 200 km/h pre-sag 0", "en50318-2002 40 spans 300 km/h")


def cases() -> list[tuple[str, dict]]:
    out = []
    for name in ("en50318-2002-250", "en50318-2002-300", "en50318-2002-two-pantographs"):
        out.append((name, read_scenario_data(ROOT / "scenarios" / f"{name}.toml")))
    for cls in ("low", "base", "high"):
        base = read_scenario_data(ROOT / "scenarios" / f"seed-{cls}-330.toml")
        for v in (200.0, 300.0, 360.0):
            for p in (0.0, 0.5, 1.0):
                d = json.loads(json.dumps(base))
                d["run"]["speed_km_h"] = v
                d["line"]["presag_per_mille"] = p
                out.append((f"seed-{cls} {v:g} km/h pre-sag {p:g}", d))
    d = read_scenario_data(ROOT / "scenarios" / "en50318-2002-300.toml")
    d["line"] = {"file": str(ROOT / "benchmarks" / "lines" / "en50318-2002-40-spans.toml")}
    d["run"]["end_m"] = 2370.0
    d["evaluation"]["spans"] = [15, 25]
    out.append(("en50318-2002 40 spans 300 km/h", d))
    return out


def run(data: dict, extra: dict, label: str = "run") -> dict:
    sc = parse_scenario(data, origin="fast_catenary_accuracy", base_dir=ROOT / "scenarios")
    sc = dataclasses.replace(sc, catenary={**dict(sc.catenary), **extra})
    t0 = time.perf_counter()
    ts = run_scenario(sc, "direct", progress=progress_printer(label)).ts
    total = time.perf_counter() - t0
    metrics = evaluate(ts, sc.evaluation_spans, sc.cutoff_hz, sc.speed_m_s)
    return {"stats": [{k: m[k] for k in STATS} for m in metrics],
            "wall_s": ts.info["wall_time_s"], "total_s": total, "sim_s": float(ts.time_s[-1]),
            "modal": ts.info["catenary"].get("modal"), "window": ts.info["catenary"].get("window")}


def verdict(full: dict, fast: dict) -> tuple[bool, dict]:
    diffs, ok = {}, True
    for k in STATS:
        d = fast[k] - full[k]
        diffs[k] = d
        if k == "std":
            ok &= abs(d) <= 0.01 * full[k]
        elif k == "max_uplift_at_support_mm":
            ok &= abs(d) <= 1.0
        else:
            ok &= abs(d) <= 1.0
    return ok, diffs


def accuracy_table(results: dict, model: str = "modal") -> str:
    head = ("| case | pantograph | " + " | ".join(f"{SHORT[k]} full" for k in STATS[:2])
            + " | " + " | ".join(f"d {SHORT[k]}" for k in STATS) + " | within |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in results.items():
        if "full" not in r or model not in r:
            continue
        for k, (a, b) in enumerate(zip(r["full"]["stats"], r[model]["stats"])):
            ok, d = verdict(a, b)
            cells = [f"{a['mean']:.1f}", f"{a['std']:.2f}"]
            cells += [f"{d[s]:+.2f}" if s != "std" else f"{d[s]:+.3f} ({100 * d[s] / a[s]:+.2f} %)"
                      for s in STATS]
            lines.append(f"| {name} | {k + 1} | " + " | ".join(cells)
                         + f" | {'yes' if ok else '**no**'} |")
    return "\n".join(lines)


def _difference_row(cells: list[str], full: dict, run: dict) -> str:
    """A convergence table's row: its own cells, then the run's statistics minus the full
    model's (first pantograph) and whether they are within the acceptance."""
    ok, d = verdict(full["stats"][0], run["stats"][0])
    return ("| " + " | ".join(cells) + " | " + " | ".join(f"{d[s]:+.3f}" for s in STATS)
            + f" | {'yes' if ok else 'no'} |")


def convergence_table(conv: dict, full: dict) -> str:
    lines = ["| cut-off (Hz) | coordinates | " + " | ".join(f"d {SHORT[k]}" for k in STATS)
             + " | within |", "|" + "---|" * (len(STATS) + 3)]
    for hz, r in sorted(conv.items(), key=lambda kv: float(kv[0])):
        lines.append(_difference_row([f"{float(hz):g}", str(r["modal"]["modes"])], full, r))
    return "\n".join(lines)


def window_convergence_table(conv: dict, results: dict) -> str:
    lines = ["| case | middle zone (m) | coordinates | " + " | ".join(f"d {SHORT[k]}" for k in STATS)
             + " | within |", "|" + "---|" * (len(STATS) + 4)]
    for name, runs in conv.items():
        full = results.get(name, {}).get("full")
        if not full:
            continue
        for mid, r in sorted(runs.items(), key=lambda kv: float(kv[0])):
            lines.append(_difference_row(
                [name, f"{float(mid):g}", f"{r['window']['coordinates']:,}"], full, r))
    return "\n".join(lines)


def write_doc(results, conv, wconv=None):
    text = DOC.read_text() if DOC.exists() else ""
    blocks = {"ACCURACY": accuracy_table(results),
              "WINDOW_ACCURACY": accuracy_table(results, "window")}
    if wconv:
        blocks["WINDOW_CONVERGENCE"] = window_convergence_table(wconv, results)
    full300 = results.get("en50318-2002-300", {}).get("full")
    if conv and full300:
        blocks["CONVERGENCE"] = convergence_table(conv, full300)
    for tag, body in blocks.items():
        start, end = f"<!-- {tag} -->", f"<!-- /{tag} -->"
        if start in text and end in text:
            a, b = text.index(start) + len(start), text.index(end)
            text = text[:a] + "\n" + body + "\n" + text[b:]
    DOC.write_text(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("modal", "window"), default="modal",
                    help="the fast catenary compared with the full one")
    ap.add_argument("--only", nargs="*", default=None, help="case names (substrings)")
    ap.add_argument("--skip-convergence", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--rerun-full", action="store_true")
    ap.add_argument("--full-only", action="store_true",
                    help="only the full model's runs (e.g. while the modes are computed elsewhere)")
    args = ap.parse_args()
    data = json.loads(DATA.read_text()) if DATA.exists() else {}
    results = data.setdefault("cases", {})
    conv = data.setdefault("convergence", {})
    wconv = data.setdefault("window_convergence", {})
    data["modal_cutoff_hz"] = MODAL_CUTOFF_HZ
    data["window_mid_m"] = WINDOW_MID_M  # the default
    model = args.model

    def save():
        DATA.write_text(json.dumps(data, indent=1))
        write_doc(results, conv, wconv)

    todo = [] if args.skip_accuracy else cases()
    if args.only:
        todo = [(n, d) for n, d in todo if any(o in n for o in args.only)]
    for i, (name, d) in enumerate(todo, 1):
        r = results.setdefault(name, {})
        if args.rerun_full or "full" not in r:
            r["full"] = run(d, {}, f"case {i}/{len(todo)} {name}: full")
        if args.full_only:
            print(f"{name}: full {r['full']['wall_s']:.1f} s", flush=True)
            save()
            continue
        r[model] = run(d, {"model": model}, f"case {i}/{len(todo)} {name}: {model}")
        ok = all(verdict(a, b)[0] for a, b in zip(r["full"]["stats"], r[model]["stats"]))
        print(f"{name}: full {r['full']['wall_s']:.1f} s, {model} {r[model]['wall_s']:.1f} s "
              f"(+{r[model]['total_s'] - r[model]['wall_s']:.1f} s set-up), "
              f"{'within' if ok else 'NOT within'}", flush=True)
        save()
    if not args.skip_convergence and model == "window":
        every = dict(cases())
        for name in WINDOW_CASES:
            r = results.setdefault(name, {})
            if "full" not in r:
                r["full"] = run(every[name], {}, f"convergence: {name}: full")
            for mid in MID_ZONES_M:
                wconv.setdefault(name, {})[str(mid)] = run(
                    every[name], {"model": "window", "window_mid_m": mid},
                    f"convergence: {name}: window, middle zone {mid:g} m")
                save()
    elif not args.skip_convergence:
        d = dict(cases())["en50318-2002-300"]
        r = results.setdefault("en50318-2002-300", {})
        if "full" not in r:
            r["full"] = run(d, {}, "convergence: full")
        for hz in CONVERGENCE_HZ:
            conv[str(hz)] = run(d, {"model": "modal", "modal_cutoff_hz": hz},
                                f"convergence: modal, cut-off {hz:g} Hz")
            print(f"cut-off {hz:g} Hz: {conv[str(hz)]['modal']['modes']} coordinates", flush=True)
            save()
    save()


if __name__ == "__main__":
    main()

"""`ocl-cosim validate seed-presag`: the seed paper's pre-sag study (`studies/seed_study.py`),
its findings printed."""

from __future__ import annotations

import json
from pathlib import Path

from ..studies.seed_study import study
from .progress import say


def main(args) -> int:
    out = Path(args.out or "results/validate-seed-presag")
    result = study(out, getattr(args, "workers", None), quick=getattr(args, "quick", False),
                   say=say)
    quick = result.get("quick")
    if args.json:
        report = {"passed": all(f["holds"] for f in result["findings"]),
                  "findings": result["findings"]}
        if quick:
            report["quick"] = quick
        print(json.dumps(report, indent=2))
    else:
        print("\nSeed pre-sag study (DSA380 stand-in for WBL 85; trends, not the paper's numbers)")
        if quick:
            print(f"  QUICK MODE: verdicts on a reduced grid ({_grid(quick)}), not the study's "
                  "(ocl-cosim validate seed-presag; docs/seed-presag/why.md)")
        for f in result["findings"]:
            why = "" if f["holds"] else f"\n           why: {f['why']}"
            other = (f"\n           NOT the full study's verdict: {f['differs_from_full_study']}"
                     f" (why: {f['why']})" if "differs_from_full_study" in f else "")
            print(f"  {'holds' if f['holds'] else 'DIFFERS':7}  {f['finding']}\n"
                  f"           {f['measure']}{why}{other}")
        print(f"\nfigures and tables in {out}")
    differ = [f for f in result["findings"] if not f["holds"]]
    if quick and quick["differ"]:
        say(f"quick mode: {len(quick['differ'])} verdict(s) differ from the full study's, "
            f"because of the reduced grid: {'; '.join(quick['differ'])}")
    if differ:  # the exit code says so; so does the message
        say(f"exit code 1: {len(differ)} of {len(result['findings'])} findings differ from the "
            "seed paper (each with its reason in docs/seed-presag/why.md)"
            + (" on the quick grid" if quick else "") + "; the study itself ran to the end")
    return 0 if not differ else 1


def _grid(quick: dict) -> str:
    return (f"{'/'.join(quick['classes'])} class; {'/'.join(f'{v:g}' for v in quick['speeds_km_h'])}"
            f" km/h; pre-sags {'/'.join(f'{p:g}' for p in quick['presags_per_mille'])} per mille")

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
    if args.json:
        print(json.dumps({"passed": all(f["holds"] for f in result["findings"]),
                          "findings": result["findings"]}, indent=2))
    else:
        print("\nSeed pre-sag study (DSA380 stand-in for WBL 85; trends, not the paper's numbers)")
        for f in result["findings"]:
            why = "" if f["holds"] else f"\n           why: {f['why']}"
            print(f"  {'holds' if f['holds'] else 'DIFFERS':7}  {f['finding']}\n"
                  f"           {f['measure']}{why}")
        print(f"\nfigures and tables in {out}")
    differ = [f for f in result["findings"] if not f["holds"]]
    if differ:  # the exit code says so; so does the message
        say(f"exit code 1: {len(differ)} of {len(result['findings'])} findings differ from the "
            "seed paper (each with its reason in docs/seed-presag/why.md); the study itself "
            "ran to the end")
    return 0 if not differ else 1

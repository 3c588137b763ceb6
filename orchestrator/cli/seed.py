"""`ocl-cosim validate seed-presag`: the seed paper's pre-sag study made robust
(`studies/presag_study.py`): the measures file's grid (speeds 160-360 km/h every 10, pre-sag
0-1.0 per mille every 0.1, three tension classes), each built-in pantograph, the modelling
variants; each finding holds / differs / is undecided under the measures fixed before the grid
was run. Resumable (the same command runs only what is missing), Ctrl-C keeps every stored run.
`--quick`: a small grid (base class, 200 and 330 km/h, 0 / 0.2 / 0.5 per mille, one pantograph)."""

from __future__ import annotations

import json
from pathlib import Path

from ..studies.presag_study import StudyError, full_plan, quick_plan, run_study, subset_plan
from ..studies.seed_measures import DIFFERS
from .progress import error, say
from .signals import StopRequest


def _names(text: str | None) -> tuple[str, ...] | None:
    return None if text is None else tuple(t.strip() for t in text.split(",") if t.strip())


def main(args) -> int:
    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        error(f"--workers: expected at least 1, got {workers}")
        return 2
    quick = getattr(args, "quick", False)
    plan = quick_plan() if quick else full_plan()
    try:
        plan = subset_plan(plan, **{k: _names(getattr(args, k, None))
                                    for k in ("classes", "pantographs", "variants")})
    except StudyError as exc:
        error(str(exc))
        return 2
    out = Path(args.out or "results/validate-seed-presag")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        error(f"--out: cannot create {out}: {exc.strerror or exc}")
        return 2
    if not quick:
        say(f"the study is {plan.n_runs} runs (hours); it is resumable: the same command "
            "runs only what is missing; --quick runs a small grid")
    with StopRequest() as stop:
        try:
            result = run_study(plan, out, workers, say=say, stop=stop,
                               catenary_model=getattr(args, "catenary_model", None) or "full")
        except StudyError as exc:
            error(str(exc))
            return 1
    if result is None:
        error(f"interrupted ({stop.signal}): every finished run is stored under {out / 'cases'}; "
              "the same command resumes")
        return 130
    names = {f["id"]: f["seed"] for f in plan.measures["finding"]}
    table = result["table"]
    if args.json:
        print(json.dumps({"quick": quick, "catenary_model": result["catenary_model"],
                          "grid": result["grid"], "table": table,
                          "findings": [{"id": i, "finding": names[i], **row}
                                       for i, row in table.items()]}, indent=2, default=float))
    else:
        model = result["catenary_model"]
        print("\nSeed pre-sag study" + (" (QUICK: a small grid; verdicts on it only)" if quick
                                        else "")
              + ("" if model == "full" else f" with the {model} catenary")
              + ": verdicts under the fixed measures "
              "(orchestrator/studies/references/seed_measures.toml)")
        for i, row in table.items():
            by = ", ".join(f"{p} {v}" for p, v in row["by_pantograph"].items() if v)
            changed = (f"; changed by {', '.join(row['changed_by'])}" if row.get("changed_by")
                       else "")
            print(f"  {row['overall']:>26}  {names[i]}" + (f"\n{'':28}({by}{changed})" if by
                                                           else ""))
        print(f"\ntables, figures, verdicts.md and verdicts.json in {out}")
    differ = [i for i, row in table.items() if row["overall"] == DIFFERS]
    if differ:
        say(f"exit code 1: {len(differ)} of {len(table)} findings differ from the seed paper "
            "for every pantograph (docs/seed-presag/why.md); the study itself ran to the end")
    return 1 if differ else 0

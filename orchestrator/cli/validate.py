"""`ocl-cosim validate [CASE] [--json] [--out DIR]`: scripted validation runs with a pass/fail table.

Cases:
- `seed-presag`: the seed paper's pre-sag study (studies/presag_study.py).
- `en50318-2002`: the EN 50318:2002 reference model at 250 and 300 km/h (scenarios/
  en50318-2002-250.toml and -300.toml) against the verified acceptance ranges
  (studies/references/en50318_2002.toml); every statistic of both speeds must lie in its range.

The runs use the direct coupled driver (in-process cores, monolithic coupling per step). Plots of
the contact force against distance, the metrics and the checks are written to --out.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..scenario import ScenarioError
from ..studies.validate import CASES, CaseFailed, validate_case
from .progress import error, progress_printer
from .signals import StopRequest


def register(sub) -> None:
    p = sub.add_parser("validate", help="scripted validation runs with a pass/fail table",
                       description="Scripted validation: en50318-2002 runs the EN 50318:2002 "
                                   "reference cases at 250 and 300 km/h against the verified "
                                   "acceptance ranges; seed-presag runs the seed paper's pre-sag "
                                   "study and checks its findings. Exit 0 when every check "
                                   "passes, 1 otherwise.")
    p.add_argument("case", nargs="?", default="en50318-2002",
                   choices=sorted([*CASES, "seed-presag"]),
                   help="validation case (default en50318-2002); seed-presag: the seed paper's "
                        "pre-sag study with its figures")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="seed-presag: worker processes (default: the CPU count)")
    p.add_argument("--quick", action="store_true",
                   help="seed-presag: a small grid (base class, 200 and 330 km/h, 3 pre-sags, one pantograph)")
    for name, what in (("classes", "tension classes (low, base, high)"),
                       ("pantographs", "pantographs (dsa380, en50318-2002, benchmark-3mass)"),
                       ("variants", "variants (reference, presag-end-droppers, "
                                    "steady-arm-no-load, straight-contact-wire)")):
        p.add_argument(f"--{name}", default=None, metavar="A,B",
                       help=f"seed-presag: only these {what}, comma-separated (default all): "
                            "a part of the study, judged on what it has")
    p.add_argument("--catenary-model", default=None, choices=("full", "modal"),
                   help="seed-presag: the catenary of every run (default full, the reference; "
                        "modal: the fast path, about 3.4x less time; on the dsa380 / reference "
                        "/ base case every run's statistics within 0.24 %% std and 0.5 N of the "
                        "full model's, docs/seed-presag/README.md)")
    p.add_argument("--json", action="store_true",
                   help='print {"passed": ..., "checks": [...]} as JSON')
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where plots and metrics go (default results/validate-CASE)")
    p.set_defaults(handler=main)



def main(args) -> int:
    case = args.case
    if case == "seed-presag":
        from .seed import main as seed_main
        return seed_main(args)
    given = [f"--{n.replace('_', '-')}" for n in ("classes", "pantographs", "variants",
                                                  "workers", "catenary_model")
             if getattr(args, n, None) is not None] + (["--quick"] if args.quick else [])
    if given:
        error(f"{', '.join(given)}: only for the seed-presag study, not for {case}")
        return 2
    out = Path(args.out or f"results/validate-{case}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        error(f"--out: cannot create {out}: {exc.strerror or exc}")
        return 2
    with StopRequest() as stop:
        try:
            report = validate_case(case, out, progress_printer, stop)
        except ScenarioError as exc:
            error(str(exc))
            return 2
        except CaseFailed as exc:
            error(str(exc))
            return 130 if stop() else 1
    if args.json:
        print(json.dumps({"passed": report["passed"], "checks": report["checks"]}, indent=2))
    else:
        print_table(report, out)
    return 0 if report["passed"] else 1


def print_table(report: dict, out) -> None:
    case, checks, results = report["case"], report["checks"], report["runs"]
    print(f"\nValidation {case}: ranges {report['ranges_status']} ({report['ranges_source']})")
    print("Model parameters: reproduced from third-party material, open values chosen with their "
          "reasons (see the presets); none tuned to the ranges.")
    print(f"\n  {'case':5} {'quantity':26} {'value':>9} {'range':>18}  result")
    for c in checks:
        rng = f"[{c['low']:g}, {c['high']:g}]"
        print(f"  {c['case']:5} {c['quantity']:26} {c['value']:9.2f} {rng:>18}  "
              f"{'pass' if c['passed'] else 'FAIL'}")
    for label, r in results.items():
        m = r["metrics"]
        rtf = r["simulated_time_s"] / r["wall_time_s"] if r["wall_time_s"] else float("nan")
        print(f"  {label}: spans {m['spans']} = x {m['section_m']} m, v/c = {m['v_over_c']:.3f}, "
              f"real-time factor {rtf:.2f}")
    n_pass = sum(c['passed'] for c in checks)
    print(f"\n{n_pass} of {len(checks)} checks passed; plots and metrics in {out}")

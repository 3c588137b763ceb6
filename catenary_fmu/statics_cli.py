"""`ocl-cosim statics LINE`: form-finding and static analysis of a line, as a report or JSON.

Registered with the `ocl-cosim` command through the `ocl_cosim.commands` entry point, so the
orchestrator's command line never imports this package. `register(subparsers)` adds the parser;
the parser's handler returns the process exit code.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from .catenary import CW, MW, MeshOptions
from .formfinding import FormFindingError
from .line import LineDefinitionError, load_line, preset_names
from .statics import CatenaryStatics, StaticSolveError, form_find, uniformity


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "statics", help="form-finding and static analysis of a line",
        description="Form-finding (nodal coordinates and unstrained lengths with the designed "
                    "tensions and pre-sag) and static analysis: dropper lengths, contact-wire "
                    "heights, tensions and the elasticity along a span.")
    p.add_argument("line", help=f"a preset ({', '.join(preset_names())}) or a line definition "
                                "TOML file")
    p.add_argument("--presag", type=float, metavar="PER_MILLE",
                   help="parabolic pre-sag in per mille of the span at mid-span (overrides the "
                        "line's pre-sag)")
    p.add_argument("--tension", type=_tension_pair, metavar="CW,MW",
                   help="contact and messenger wire tensions in N (0 keeps the line's value)")
    p.add_argument("--element-length", type=_positive, default=0.5, metavar="M",
                   help="largest wire element length in m (default 0.5)")
    p.add_argument("--dim", type=int, choices=(2, 3), default=3,
                   help="3: wires in 3D with stagger (default); 2: vertical plane only, as the "
                        "dynamic model")
    p.add_argument("--span", type=int, metavar="K",
                   help="span (1-based) for the elasticity profile (default: the middle one)")
    p.add_argument("--points", type=int, default=101, metavar="N",
                   help="points of the elasticity profile along the span (default 101)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a report")
    p.add_argument("--plot", metavar="FILE.png", help="write geometry and elasticity plots")
    p.set_defaults(handler=run)


def _tension_pair(text: str) -> tuple[float, float]:
    try:
        cw, mw = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected two numbers in N separated by a comma, e.g. 27000,20000; got {text!r}")
    if not (math.isfinite(cw) and math.isfinite(mw)) or cw < 0 or mw < 0:
        raise argparse.ArgumentTypeError(f"expected tensions >= 0 N, got {text!r}")
    return cw, mw


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def run(args) -> int:
    try:
        line = load_line(args.line)
        if args.presag is not None:
            line = line.with_presag(args.presag)
        if args.tension is not None:
            line = line.with_tensions(*args.tension)
    except LineDefinitionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.span is not None and not 1 <= args.span <= line.n_spans:
        print(f"error: --span: expected a span between 1 and {line.n_spans}, got {args.span}",
              file=sys.stderr)
        return 2
    if args.points < 2:
        print(f"error: --points: expected at least 2, got {args.points}", file=sys.stderr)
        return 2
    try:
        statics = form_find(line, MeshOptions(element_length_m=args.element_length, dim=args.dim))
        check = statics.verify()
    except (FormFindingError, StaticSolveError) as exc:
        print(f"error: {line.name}: {exc}", file=sys.stderr)
        return 1
    span = (args.span - 1) if args.span is not None else line.n_spans // 2
    x, e = statics.elasticity_profile(span, args.points)
    report = build_report(statics, check, span, x, e)
    if args.plot:
        try:
            write_plot(statics, span, x, e, args.plot)
        except OSError as exc:
            print(f"error: --plot: cannot write {args.plot}: {exc.strerror or exc}",
                  file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print_report(report)
        if args.plot:
            print(f"\nplot written to {args.plot}")
    return 0


def build_report(statics: CatenaryStatics, check, span: int, x: np.ndarray,
                 e: np.ndarray) -> dict:
    line = statics.line
    tensions = statics.tensions()
    m = statics.model
    report = {
        "line": line.name,
        "origin": line.origin,
        "spans": line.n_spans,
        "presag": ({"per_mille": line.presag.per_mille, "shape": line.presag.shape}
                   if line.presag.heights_at_droppers_m is None else
                   {"heights_at_droppers_m": list(line.presag.heights_at_droppers_m)}),
        "dim": m.structure.dim,
        "element_length_m": m.options.element_length_m,
        "dropper_x_m": line.dropper_x_m(),
        "dropper_lengths_m": statics.dropper_lengths(),
        "contact_wire_height_at_droppers_m": statics.contact_wire_heights(),
        "target_height_at_droppers_m": statics.target_heights(),
        "max_height_error_m": check.max_height_error_m,
        "tension_N": {"contact_wire": tensions["contact_wire"]["horizontal_N"],
                      "messenger_wire": tensions["messenger_wire"]["horizontal_N"]},
        "tension_detail_N": tensions,
        "design_tension_N": {"contact_wire": line.contact_wire.tension_N,
                             "messenger_wire": line.messenger_wire.tension_N},
        "form_finding": {"iterations": statics.iterations,
                         "residual_history_N": list(statics.residual_history),
                         "max_residual_N": statics.residual_history[-1]},
        "verification": {"description": "static equilibrium solved again from the found "
                                        "unstrained lengths alone",
                         "iterations": check.iterations,
                         "max_residual_N": check.max_residual_N,
                         "max_coordinate_change_m": check.max_coordinate_change_m},
        "support_forces_N": _support_forces(statics),
        "elasticity": {"span": span + 1, "x_m": x.tolist(), "mm_per_N": (e * 1e3).tolist(),
                       "min_mm_per_N": float(e.min() * 1e3), "max_mm_per_N": float(e.max() * 1e3),
                       "mean_mm_per_N": float(e.mean() * 1e3)},
        "uniformity": uniformity(e),
    }
    return report


def _support_forces(statics: CatenaryStatics) -> dict:
    m = statics.model
    f = dict(zip(statics.support_force_dofs.tolist(), statics.support_forces.tolist()))
    out = {"steady_arm_vertical": [f.get(int(d), 0.0) for d in m.dof(CW, m.support_index, m.z)],
           "messenger_support_vertical": [f.get(int(d), 0.0)
                                          for d in m.dof(MW, m.support_index, m.z)]}
    if m.structure.dim == 3:
        out["registration_lateral"] = [f.get(int(d), 0.0) for d in m.dof(CW, m.support_index, 1)]
    return out


def print_report(r: dict) -> None:
    t = r["tension_N"]
    dt = r["design_tension_N"]
    ps = r["presag"]
    presag = (f"{ps['per_mille']:g} per mille (parabola through the {ps['shape'].replace('_', ' ')})"
              if "per_mille" in ps else "explicit heights at the droppers")
    ff, ver = r["form_finding"], r["verification"]
    print(f"Line {r['line']}  ({r['origin']})")
    print(f"  {r['spans']} spans, pre-sag {presag}, {r['dim']}D model, elements <= "
          f"{r['element_length_m']:g} m")
    print(f"Form-finding: {ff['iterations']} Newton iterations, largest residual "
          f"{ff['max_residual_N']:.2e} N")
    print(f"Verification: re-solved from the unstrained lengths alone in {ver['iterations']} "
          f"iterations; heights within {r['max_height_error_m'] * 1e3:.2e} mm of the targets, "
          f"coordinates within {ver['max_coordinate_change_m'] * 1e3:.2e} mm of the found ones")
    print("Tensions (horizontal section force):")
    for k, name in (("contact_wire", "contact wire"), ("messenger_wire", "messenger wire")):
        print(f"  {name:15s} {t[k]:10.1f} N   design {dt[k]:10.1f} N   "
              f"({(t[k] / dt[k] - 1) * 100:+.4f} %)")
    print("\nDroppers (unstrained length; contact-wire height relative to the supports)")
    print(f"  {'span':>4} {'x [m]':>9} {'length [m]':>11} {'height [mm]':>12} {'target [mm]':>12}")
    for k, (xs, ls, hs, ts) in enumerate(zip(r["dropper_x_m"], r["dropper_lengths_m"],
                                             r["contact_wire_height_at_droppers_m"],
                                             r["target_height_at_droppers_m"])):
        for x, length, h, tg in zip(xs, ls, hs, ts):
            print(f"  {k + 1:>4} {x:9.2f} {length:11.4f} {h * 1e3:12.2f} {tg * 1e3:12.2f}")
    el = r["elasticity"]
    x = np.asarray(el["x_m"])
    e = np.asarray(el["mm_per_N"])
    print(f"\nElasticity along span {el['span']} (static uplift per upward force)")
    print(f"  {'x [m]':>9} {'[mm/N]':>8}")
    for i in np.unique(np.linspace(0, x.size - 1, min(x.size, 21)).round().astype(int)):
        print(f"  {x[i]:9.2f} {e[i]:8.4f}")
    print(f"  min {el['min_mm_per_N']:.4f}, max {el['max_mm_per_N']:.4f}, mean "
          f"{el['mean_mm_per_N']:.4f} mm/N; non-uniformity (max-min)/(max+min) = "
          f"{r['uniformity'] * 100:.1f} %")


def write_plot(statics: CatenaryStatics, span: int, x: np.ndarray, e: np.ndarray,
               path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m, line = statics.model, statics.line
    xs = line.support_x_m
    lo, hi = xs[max(span - 1, 0)], xs[min(span + 2, line.n_spans)]
    sel = (m.x >= lo) & (m.x <= hi)
    zc = statics.contact_wire_profile()[sel] - line.contact_wire_height_m
    zm = statics.messenger_heights()[sel] - line.contact_wire_height_m
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), constrained_layout=True)
    a1.plot(m.x[sel], zm, label="messenger wire")
    a1.plot(m.x[sel], zc, label="contact wire")
    xd = m.x[m.dropper_index]
    dsel = (xd >= lo) & (xd <= hi)
    for xi in xd[dsel]:
        j = np.searchsorted(m.x, xi - 1e-9)
        a1.plot([xi, xi], [statics.contact_wire_profile()[j] - line.contact_wire_height_m,
                           statics.messenger_heights()[j] - line.contact_wire_height_m],
                color="0.6", lw=0.8)
    a1.set_xlabel("x along the line [m]")
    a1.set_ylabel("height above the contact wire\nat the supports [m]")
    a1.set_title(f"{line.name}: form-found geometry")
    a1.legend()
    a2.plot(x - xs[span], e * 1e3)
    a2.set_xlabel(f"x in span {span + 1} [m]")
    a2.set_ylabel("elasticity [mm/N]")
    a2.set_title(f"elasticity, non-uniformity {uniformity(e) * 100:.1f} %")
    a2.grid(alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)

"""Why the model passes the EN 50318:2002 minimum at 250 km/h: the contact wire's own sag between
droppers, shown by straightening it (`line.contact_wire_shape = "straight"`, docs/statics.md).

    python docs/scripts/contact_wire_shape_study.py

Runs the validation scenarios (scenarios/en50318-2002-250.toml and -300.toml, the direct driver
as `ocl-cosim validate en50318-2002` runs them) with the contact wire as form-found ("sagging",
the default) and straight between droppers, evaluates them as the validation does and checks
them against the verified ranges (orchestrator/studies/references/en50318_2002.toml). Writes
docs/validation/contact_wire_shape.json and docs/validation/contact_wire_shape.png (the static
contact-wire profile in span 5 and the contact force through spans 5-6 at 250 km/h) and prints
the table of docs/validation/contact_wire_shape.md. Four runs, about a minute each on one core.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from catenary_fmu.catenary import MeshOptions  # noqa: E402
from catenary_fmu.line import load_line  # noqa: E402
from catenary_fmu.statics import form_find  # noqa: E402
from orchestrator.cli.progress import progress_printer, say  # noqa: E402
from orchestrator.studies.validate import CASES, ranges, run_case  # noqa: E402
from orchestrator.scenario import load_run_scenario  # noqa: E402

OUT = ROOT / "docs" / "validation"
SHAPES = ("sagging", "straight")
QUANTITIES = ("mean", "std", "statistical_max", "statistical_min", "actual_max", "actual_min",
              "max_uplift_at_support_mm", "contact_loss_percent")


def runs() -> tuple[dict, dict]:
    """{label: {shape: statistics}} and the 250 km/h force traces {shape: (x, force)}."""
    results, traces = {}, {}
    todo = [(label, file, shape) for label, file in CASES["en50318-2002"].items()
            for shape in SHAPES]
    for i, (label, file, shape) in enumerate(todo, 1):
        scenario, _ = load_run_scenario(ROOT / "scenarios" / file,
                                        [f"line.contact_wire_shape={shape}"])
        ts, metrics = run_case(scenario, progress_printer(
            f"run {i}/{len(todo)}: {label} contact wire {shape}"))
        results.setdefault(label, {})[shape] = {q: float(metrics[0][q]) for q in QUANTITIES}
        if label == "v250":  # the leading pantograph's force along the line, as recorded
            traces[shape] = (ts.x_m[:, 0].copy(), ts.contact_force_N[:, 0].copy())
    return results, traces


def profiles() -> dict:
    """Static contact-wire height relative to the supports along span 5, per shape (the
    validation scenarios' mesh, 1 m elements, and a fine one, 0.25 m, for the figure)."""
    out = {}
    for shape in SHAPES:
        line = load_line("en50318-2002").with_contact_wire_shape(shape)
        statics = form_find(line, MeshOptions(element_length_m=0.25, dim=2))
        m = statics.model
        xs = line.support_x_m
        inside = (m.x >= xs[4]) & (m.x <= xs[5])
        z = statics.contact_wire_profile() - line.contact_wire_height_m
        held = np.unique(np.concatenate([m.support_index, m.dropper_index]))
        chord = np.interp(m.x, m.x[held], z[held])  # straight between droppers and supports
        elasticity = statics.elasticity(m.x[inside])
        out[shape] = (m.x[inside], z[inside], np.asarray(line.dropper_x_m()[4]),
                      chord[inside], elasticity)
    return out


def figure(traces: dict, prof: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 7), constrained_layout=True)
    for shape, style in zip(SHAPES, ("-", "--")):
        x, z, drops, _, _ = prof[shape]
        a.plot(x, 1e3 * z, style, label=f"contact wire {shape}")
    for xd in prof["sagging"][2]:
        a.axvline(xd, color="0.8", lw=0.8, zorder=0)
    a.set_xlabel("x along the line [m] (span 5; grey: droppers)")
    a.set_ylabel("static height − support height [mm]")
    a.set_title("EN 50318:2002 line: static contact wire in span 5")
    a.legend()
    ref = ranges()["ranges"]["v250"]["actual_min"]
    xs = load_line("en50318-2002").support_x_m
    for shape, style in zip(SHAPES, ("-", "--")):
        x, f = traces[shape]
        keep = (x >= xs[4]) & (x <= xs[6])
        b.plot(x[keep], f[keep], style, lw=0.8, label=f"contact wire {shape}")
    b.axhspan(*ref, color="tab:green", alpha=0.15, label="actual-minimum range (verified)")
    b.set_xlabel("x of the pantograph [m] (spans 5-6, the evaluation section)")
    b.set_ylabel("contact force [N] (unfiltered)")
    b.set_title("250 km/h, EN 50318 pantograph, direct driver")
    b.legend(loc="upper right", fontsize=8)
    fig.savefig(path, dpi=120)


def table(results: dict) -> str:
    ref = ranges()["ranges"]
    rows = ["| case | quantity | range | sagging (default) | straight |", "|---|---|---|---|---|"]
    for label in results:
        for q in QUANTITIES:
            low, high = ref[label][q]
            cells = []
            for shape in SHAPES:
                v = results[label][shape][q]
                cells.append(f"{v:.1f}" + ("" if low <= v <= high else " **out**"))
            rows.append(f"| {label} | {q} | {low:g} .. {high:g} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    results, traces = runs()
    say("static profiles ...")
    prof = profiles()
    sag = {shape: float(1e3 * (chord - z).max()) for shape, (x, z, d, chord, e) in prof.items()}
    x, _, drops, _, e = prof["sagging"]
    at_droppers = np.interp(drops, x, e)
    elasticity = {"at_droppers_mm_per_N": [float(1e3 * v) for v in at_droppers],
                  "largest_mm_per_N": float(1e3 * e.max()), "smallest_mm_per_N": float(1e3 * e.min())}
    (OUT / "contact_wire_shape.json").write_text(json.dumps(
        {"runs": results, "largest_sag_between_droppers_span5_mm": sag,
         "elasticity_span5_sagging": elasticity,
         "ranges": {k: ranges()["ranges"][k] for k in results}}, indent=1) + "\n")
    figure(traces, prof, OUT / "contact_wire_shape.png")
    print(table(results))
    print("\nlargest sag below the chord between droppers, span 5 [mm]: "
          + ", ".join(f"{k} {v:.2f}" for k, v in sag.items()))


if __name__ == "__main__":
    main()

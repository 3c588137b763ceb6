"""`ocl-cosim validate [CASE] [--json] [--out DIR]`: scripted validation runs with a pass/fail table.

Cases:
- `seed-presag`: the seed paper's pre-sag study (orchestrator/studies/presag_study.py).
- `en50318-2002`: the EN 50318:2002 reference model at 250 and 300 km/h (scenarios/
  en50318-2002-250.toml and -300.toml) against the verified acceptance ranges
  (references/en50318_2002.toml); every statistic of both speeds must lie in its range.

The runs use the direct coupled driver (in-process cores, monolithic coupling per step). Plots of
the contact force against distance, the metrics and the checks are written to --out.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..analysis.evaluation import evaluate, evaluation_section
from ..analysis.plots import plot_contact_force
from ..analysis.quantities import QUANTITIES
from ..runs.drivers import run_scenario
from ..scenario import Scenario, load_scenario

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
CASES = {"en50318-2002": {"v250": "en50318-2002-250.toml", "v300": "en50318-2002-300.toml"}}


@dataclass(frozen=True)
class Check:
    case: str
    quantity: str
    value: float
    low: float
    high: float

    @property
    def passed(self) -> bool:
        return self.low - 1e-9 <= self.value <= self.high + 1e-9

    def as_dict(self) -> dict:
        return {"case": self.case, "quantity": self.quantity, "value": self.value,
                "low": self.low, "high": self.high, "passed": self.passed}


def ranges() -> dict:
    text = (resources.files("orchestrator.studies") / "references" / "en50318_2002.toml"
            ).read_text()
    return tomllib.loads(text)


class CaseFailed(RuntimeError):
    """A validation run did not complete; the message says why."""


def run_case(scenario: Scenario, progress=None, stop=None):
    """(time series, statistics) of one validation run (direct driver); CaseFailed when it did
    not complete."""
    outcome = run_scenario(scenario, "direct", progress=progress, stop=stop)
    if outcome.status != "done":
        raise CaseFailed(f"{scenario.name}: {outcome.error}")
    ts = outcome.ts
    metrics = evaluate(ts, scenario.evaluation_spans, scenario.cutoff_hz, scenario.speed_m_s)
    return ts, metrics


def validate_case(case: str, out: Path, progress_for=None, stop=None) -> dict:
    """Runs a validation case (CASES) into `out` and returns its report (also written as
    out/validation.json): {"passed", "case", "checks", "ranges_status", "ranges_source",
    "runs"}. Raises ScenarioError or CaseFailed."""
    ref = ranges()
    checks: list[Check] = []
    results = {}
    for label, fname in CASES[case].items():
        scenario = load_scenario(SCENARIO_DIR / fname)
        progress = progress_for(scenario.name) if progress_for else None
        ts, metrics = run_case(scenario, progress, stop)
        m = metrics[0]
        results[label] = {"scenario": f"scenarios/{fname}", "metrics": m,
                          "wall_time_s": ts.info.get("wall_time_s"),
                          "simulated_time_s": float(ts.time_s[-1])}
        for q in QUANTITIES:
            low, high = ref["ranges"][label][q]
            checks.append(Check(label, q, float(m[q]), float(low), float(high)))
        section = evaluation_section(ts.support_x_m, scenario.evaluation_spans)
        plot_contact_force(ts, section, f"{scenario.name}: contact force, "
                           f"{scenario.speed_km_h:g} km/h, std {m['std']:.1f} N",
                           out / f"contact_force_{label}.png", scenario.cutoff_hz)
    passed = all(c.passed for c in checks)
    report = {"passed": passed, "case": case, "checks": [c.as_dict() for c in checks],
              "ranges_status": ref["status"], "ranges_source": ref["source"], "runs": results}
    (out / "validation.json").write_text(json.dumps(report, indent=2))
    return report

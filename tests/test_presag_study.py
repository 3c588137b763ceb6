"""The robust pre-sag study (orchestrator/studies/presag_study.py, issue 13): its cases' scenarios
are the shipped ones with the pantograph and the variant applied, and the study's table says per
finding what each pantograph gives, the overall verdict, and which variants change it."""

import numpy as np
import pytest

from orchestrator.scenario import load_run_scenario
from orchestrator.studies.presag_study import (VARIANTS, Plan, StudyError, case_scenario, full_plan,
                                               judge_study, overall, subset_plan,
                                               verdicts_markdown)
from orchestrator.studies.seed_measures import DIFFERS, HOLDS, UNDECIDED, Tables

SPEEDS = (160.0, 200.0, 250.0, 300.0, 330.0, 360.0)
PRESAGS = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0)


def _tables(effect):
    span = np.empty((len(SPEEDS), len(PRESAGS), 5))
    for i, v in enumerate(SPEEDS):
        for j, p in enumerate(PRESAGS):
            span[i, j] = (10.0 + v / 10.0) * (1.0 + effect(v, p)) + np.array(
                [0.1, -0.1, 0.05, -0.05, 0.0]) * (p > 0)
    return Tables(speeds=SPEEDS, presags=PRESAGS, span_std=span, std=span.mean(axis=2))


def test_overall_verdict_across_pantographs():
    assert overall([HOLDS, HOLDS]) == HOLDS
    assert overall([DIFFERS, DIFFERS]) == DIFFERS
    assert overall([HOLDS, DIFFERS, UNDECIDED]) == "depends on the pantograph"
    assert overall([HOLDS, UNDECIDED]) == UNDECIDED
    assert overall([]) == "not judged"


def test_study_table_by_pantograph_overall_and_variants():
    flat_then_sensitive = lambda v, p: 0.0005 * p if v < 220 else 0.3 * p  # noqa: E731
    sensitive_everywhere = lambda v, p: 0.3 * p  # noqa: E731
    plan = Plan(classes=("base",), speeds=SPEEDS, presags=PRESAGS,
                pantographs=("dsa380", "en50318-2002"), variants=("reference", "steady-arm-no-load"))
    tables = {("dsa380", "reference"): {"base": _tables(flat_then_sensitive)},
              ("en50318-2002", "reference"): {"base": _tables(sensitive_everywhere)},
              ("dsa380", "steady-arm-no-load"): {"base": _tables(sensitive_everywhere)}}
    result = judge_study(plan, tables)
    row = result["table"]["base-insensitive-low-speed"]
    assert row["by_pantograph"] == {"dsa380": HOLDS, "en50318-2002": DIFFERS}
    assert row["overall"] == "depends on the pantograph"
    assert row["by_variant"] == {"steady-arm-no-load": DIFFERS}
    assert row["changed_by"] == ["steady-arm-no-load"]
    assert result["table"]["base-sensitive-high-speed"]["overall"] == HOLDS
    assert result["table"]["base-sensitive-high-speed"]["changed_by"] == []
    assert result["table"]["low-insensitive-low-speed"]["overall"] == "not judged"
    text = verdicts_markdown(plan, result)
    assert "depends on the pantograph" in text and "steady-arm-no-load" in text
    # per speed: below 220 km/h (160, 200) the flat case holds at both, the other differs at both
    per_speed = next(l for l in text.splitlines()
                     if l.startswith("| below about 220 km/h") and l.count("/") >= 6)
    assert per_speed.split(" | ")[1:] == ["2 / 0 / 0", "0 / 2 / 0", "0 / 2 / 0 |"]
    # the earliest measures beside, for each pantograph
    assert "| finding | dsa380 | en50318-2002 |" in text
    row = next(l for l in text.splitlines() if l.startswith("| base-slight-helps | "))
    assert [c.strip() for c in row.strip("|").split("|")][1:] in (
        [a, b] for a in ("True", "False") for b in ("True", "False"))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_case_scenarios_carry_the_pantograph_and_the_variant(tmp_path, variant):
    from catenary_fmu.line import load_line
    path = case_scenario(tmp_path, "benchmark-3mass", variant, "high")
    scenario, _ = load_run_scenario(path, ("run.speed_km_h=250", "line.presag_per_mille=0.3"))
    assert scenario.pantographs[0]["preset"] == "benchmark-3mass"
    assert scenario.speed_m_s == pytest.approx(250 / 3.6)
    cat = dict(scenario.catenary)
    line = load_line(cat["line"])
    assert line.contact_wire.tension_N == 31000.0  # the high class (seed Table 1 / Sec. 3.2)
    assert line.presag.shape == ("end_droppers" if variant == "presag-end-droppers"
                                 else "supports")
    assert line.supports.steady_arm_holds_height == (variant != "steady-arm-no-load")
    if variant == "straight-contact-wire":
        assert cat.get("contact_wire_shape") == "straight"


def test_full_plan_is_the_measures_files_grid():
    plan = full_plan()
    assert plan.speeds[0] == 160.0 and plan.speeds[-1] == 360.0 and len(plan.speeds) == 21
    assert len(plan.presags) == 11 and plan.classes == ("low", "base", "high")
    # 3 pantographs and 3 variants (one pantograph), each 3 classes x 21 x 11
    assert plan.n_runs == (3 + 3) * 3 * 21 * 11


def test_a_part_of_the_study_keeps_the_grid_and_the_plans_order():
    plan = full_plan()
    part = subset_plan(plan, classes=("base",), pantographs=("benchmark-3mass", "dsa380"))
    assert (part.speeds, part.presags) == (plan.speeds, plan.presags)
    assert part.cases() == [("dsa380", "reference", "base"), ("benchmark-3mass", "reference", "base"),
                            ("dsa380", "presag-end-droppers", "base"),
                            ("dsa380", "steady-arm-no-load", "base"),
                            ("dsa380", "straight-contact-wire", "base")]
    assert part.n_runs == 5 * 21 * 11
    assert subset_plan(plan) is plan
    # the base class first, whole: a study stopped part-way has every pantograph and variant
    assert [c[2] for c in plan.cases()[:6]] == ["base"] * 6
    with pytest.raises(StudyError, match=r"--classes: 'medium': expected .*low, base, high"):
        subset_plan(plan, classes=("base", "medium"))
    with pytest.raises(StudyError, match=r"--variants: nothing given"):
        subset_plan(plan, variants=())

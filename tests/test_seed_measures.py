"""The seed study's measures (orchestrator/studies/seed_measures.py, references/seed_measures.toml):
each check can hold, differ and be undecided, on small synthetic tables whose per-span stds are
built so that the paired difference and its scatter are known."""

import numpy as np
import pytest

from orchestrator.studies.seed_measures import (DIFFERS, HOLDS, UNDECIDED, MeasuresError, Tables,
                                                earliest, judge, load_measures, paired,
                                                speeds_in)

SPEEDS = (160.0, 200.0, 250.0, 300.0, 330.0, 360.0)
PRESAGS = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0)
SPANS = 6
# a zero-mean pattern over the spans (sd 1): span-to-span scatter of a pre-sag's difference
PATTERN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0]) * np.sqrt(5.0 / 6.0)


def tables(effect, level=lambda v: 10.0 + v / 10.0, scatter=lambda v, p: 0.0):
    """Tables with sigma(v, p) = level(v) (1 + effect(v, p)) in every span, plus a paired
    scatter of sd scatter(v, p) [N] (none for p = 0)."""
    span = np.empty((len(SPEEDS), len(PRESAGS), SPANS))
    for i, v in enumerate(SPEEDS):
        for j, p in enumerate(PRESAGS):
            span[i, j] = level(v) * (1.0 + effect(v, p)) + (scatter(v, p) * PATTERN if p else 0.0)
    return Tables(speeds=SPEEDS, presags=PRESAGS, span_std=span, std=span.mean(axis=2))


def verdicts(t: dict) -> dict:
    return {f["id"]: f["verdict"] for f in judge(t)}


def test_paired_difference_and_its_interval():
    t = tables(lambda v, p: 0.1 * p, scatter=lambda v, p: 0.5)
    D, h = paired(t, 300.0, 1.0, 0.0)
    assert D == pytest.approx(0.1 * (10.0 + 30.0))  # the mean difference over the spans
    # t(0.975, 5) = 2.5706, sd of the pattern 0.5, six spans
    assert h == pytest.approx(2.5706 * 0.5 / np.sqrt(6.0), rel=1e-4)


def test_speed_bands_are_the_papers_words():
    assert speeds_in("below 220", SPEEDS) == [160.0, 200.0]
    assert speeds_in("above 250", SPEEDS) == [300.0, 330.0, 360.0]
    assert speeds_in("up to 300", SPEEDS) == [160.0, 200.0, 250.0, 300.0]
    assert speeds_in("at 330", SPEEDS) == [330.0]
    with pytest.raises(MeasuresError, match="expected 'below V'"):
        speeds_in("around 300", SPEEDS)


def paper_like(v, p, limit=220.0):
    """Flat below `limit`; above it 0.1-0.3 help (-6 %), 0.5 and 1.0 hurt (+15 %, +30 %)."""
    if v < limit:
        return 0.001 * p
    return {0.0: 0.0, 0.1: -0.04, 0.2: -0.06, 0.3: -0.03, 0.5: 0.15, 1.0: 0.30}[p]


def test_sensitivity_checks_hold_differ_and_are_undecided():
    held = verdicts({"base": tables(paper_like)})
    for key in ("base-insensitive-low-speed", "base-sensitive-high-speed", "base-slight-helps",
                "base-large-hurts", "base-330-figure-6"):
        assert held[key] == HOLDS, key
    # the opposite: sensitive at low speed, flat at high speed
    flipped = verdicts({"base": tables(lambda v, p: paper_like(560.0 - v, p))})
    assert flipped["base-insensitive-low-speed"] == DIFFERS
    assert flipped["base-sensitive-high-speed"] == DIFFERS
    # large pre-sags that lower the std above 250 km/h: "a large one hurts" differs
    helps = verdicts({"base": tables(lambda v, p: -0.1 * p * (v > 250))})
    assert helps["base-large-hurts"] == DIFFERS
    # the paper's shape but buried in span-to-span scatter (6 N sd against 1-10 N effects)
    noisy = verdicts({"base": tables(lambda v, p: 0.5 * paper_like(v, p),
                                     scatter=lambda v, p: 6.0)})
    for key in ("base-insensitive-low-speed", "base-sensitive-high-speed", "base-slight-helps",
                "base-330-figure-6"):
        assert noisy[key] == UNDECIDED, key


def test_figure_6_order_differs_when_the_slight_pre_sag_is_worse():
    worse = verdicts({"base": tables(lambda v, p: {0.2: 0.05, 0.5: 0.2}.get(p, 0.0))})
    assert worse["base-330-figure-6"] == DIFFERS
    assert worse["base-slight-helps"] != HOLDS


def test_tension_order_holds_differs_undecided():
    def three(gains, scatter=0.0):
        return {c: tables(lambda v, p, g=g: g * p * (v > 250), scatter=lambda v, p: scatter)
                for c, g in zip(("low", "base", "high"), gains)}
    assert verdicts(three((0.3, 0.2, 0.1)))["tension-lowers-sensitivity"] == HOLDS
    assert verdicts(three((0.1, 0.2, 0.3)))["tension-lowers-sensitivity"] == DIFFERS
    assert verdicts(three((0.21, 0.2, 0.19), scatter=4.0))["tension-lowers-sensitivity"] \
        == UNDECIDED


def test_optimum_trend_and_no_presag_at_high_speed():
    def optimum_at(p_best, v_split=250.0, p_slow=0.5, gain=0.2, scatter=0.0):
        def effect(v, p):
            target = p_slow if v <= v_split else p_best
            return gain * (p - target) ** 2
        return tables(effect, scatter=lambda v, p: scatter)
    falls = {c: optimum_at(0.1) for c in ("low", "base", "high")}
    v = verdicts(falls)
    assert v["optimum-falls-with-speed"] == HOLDS
    rises = {c: optimum_at(0.5, p_slow=0.1) for c in ("low", "base", "high")}
    assert verdicts(rises)["optimum-falls-with-speed"] == DIFFERS
    flat = {c: optimum_at(0.3, p_slow=0.3, gain=0.002, scatter=1.0) for c in ("low", "base", "high")}
    assert verdicts(flat)["optimum-falls-with-speed"] == UNDECIDED
    # high class: optimum 0 above 300 km/h holds; a clear optimum at 0.5 differs
    assert verdicts({"high": optimum_at(0.0)})["high-no-presag-high-speed"] == HOLDS
    assert verdicts({"high": optimum_at(0.5, p_slow=0.5)})["high-no-presag-high-speed"] == DIFFERS
    assert verdicts({"high": optimum_at(0.3, p_slow=0.3, gain=0.002, scatter=2.0)})[
        "high-no-presag-high-speed"] == UNDECIDED


def test_every_finding_of_the_measures_file_is_judged():
    m = load_measures()
    three = {c: tables(paper_like) for c in ("low", "base", "high")}
    got = judge(three, m)
    assert [f["id"] for f in got] == [f["id"] for f in m["finding"]]
    assert all(f["verdict"] in (HOLDS, DIFFERS, UNDECIDED) and f["paper"] for f in got)
    # the fine grid the file fixes covers the paper's speed range and its pre-sags
    assert m["grid"]["speeds_km_h"][0] == 160 and m["grid"]["speeds_km_h"][-1] == 360
    assert {0.0, 0.2, 0.5, 1.0} <= set(m["grid"]["presags_per_mille"])


def test_earliest_measures_on_the_four_point_subset():
    three = {c: tables(paper_like) for c in ("low", "base", "high")}
    old = {f["id"]: f["holds"] for f in earliest(three)}
    assert old["base-insensitive-low-speed"] and old["base-slight-helps"]
    with pytest.raises(MeasuresError, match="no pre-sag 0.7"):
        earliest(three, presags=(0.0, 0.7))


def test_tables_refuse_shapes_that_do_not_fit():
    with pytest.raises(MeasuresError, match="at least 2 evaluated spans"):
        Tables(speeds=(300.0,), presags=(0.0,), span_std=np.ones((1, 1, 1)), std=np.ones((1, 1)))


def test_span_stds_pair_with_the_section_statistics():
    """span_std: the std per evaluated span of the same filtered force; a force whose spans
    differ only in amplitude gives each span its own std, and the section's std lies between."""
    from orchestrator.analysis.metrics import contact_force_statistics, span_stds
    t = np.arange(0.0, 6.0, 1e-3)
    x = 10.0 + 50.0 * t
    amp = np.where(x < 110.0, 10.0, np.where(x < 210.0, 20.0, 30.0))
    f = 100.0 + amp * np.sin(2 * np.pi * 2.0 * t)
    s = span_stds(t, x, f, [10.0, 110.0, 210.0, 300.0])
    assert s == pytest.approx([10.0 / np.sqrt(2), 20.0 / np.sqrt(2), 30.0 / np.sqrt(2)], rel=0.02)
    whole = contact_force_statistics(t, x, f, (10.0, 300.0)).std
    assert s[0] < whole < s[2]

"""`ocl-cosim validate seed-presag --quick`: the study runs end to end on a small grid and
reports every finding with the numbers it rests on."""

import json

from orchestrator.cli import main


def test_quick_seed_study_writes_figures_tables_and_findings(tmp_path, capsys):
    code = main(["validate", "seed-presag", "--quick", "--json", "--out", str(tmp_path),
                 "--workers", "2"])
    report = json.loads(capsys.readouterr().out)
    assert code == (0 if report["passed"] else 1)
    assert report["findings"] and all(isinstance(f["holds"], bool) and f["measure"]
                                      for f in report["findings"])
    for name in ("fig5_std_base.png", "fig9_optimal_presag.png", "std_base.csv",
                 "optimal.csv", "findings.json"):
        assert (tmp_path / name).stat().st_size > 0
    full = json.loads((tmp_path / "findings.json").read_text())
    std = full["std_N"]["base"]
    assert all(5.0 < s < 100.0 for row in std for s in row)  # physical contact-force stds
    # pre-sag changes the result: the study is not insensitive by construction
    assert max(max(row) - min(row) for row in std) > 1.0


def _paper_like_tables():
    """Synthetic std tables [N] shaped as the paper describes (speeds 160-360, pre-sags 0, 0.2,
    0.5, 1.0): flat below 220 km/h, a slight pre-sag best and a large one worst above 250,
    sensitivity falling with tension; optimum falling with speed, none for the high class."""
    import numpy as np
    speeds = [160.0, 200.0, 250.0, 300.0, 330.0, 360.0]
    presags = [0.0, 0.2, 0.5, 1.0]
    base_level = np.array([12.0, 15.0, 20.0, 28.0, 32.0, 36.0])

    def table(gain, flat_below):
        shape = np.array([0.0, -1.0, 2.0, 6.0])  # 0.2 helps, 0.5 and 1.0 hurt
        rows = []
        for v, level in zip(speeds, base_level):
            g = 0.1 if v < flat_below else gain
            rows.append(level + g * shape)
        return np.array(rows)

    std = {"low": table(3.0, 200.0), "base": table(2.0, 220.0), "high": table(1.0, 301.0)}
    best = {"low": np.array([0.5, 0.5, 0.4, 0.2, 0.2, 0.2]),
            "base": np.array([0.4, 0.4, 0.3, 0.2, 0.2, 0.2]),
            "high": np.array([0.3, 0.3, 0.2, 0.02, 0.0, 0.0])}
    return speeds, presags, std, best


def test_the_checks_accept_the_paper_and_reject_its_opposite():
    """findings() on tables shaped like the paper's statements: every check holds; with the
    pre-sag effect reversed in speed, the sensitivity checks fail."""
    from orchestrator.studies.seed_study import findings
    speeds, presags, std, best = _paper_like_tables()
    result = findings(speeds, presags, std, best)
    assert len(result) == 9
    assert all(f["holds"] for f in result), [f["finding"] for f in result if not f["holds"]]
    reversed_std = {c: t[::-1] for c, t in std.items()}  # sensitive at low speed instead
    flipped = {f["finding"]: f["holds"] for f in findings(speeds, presags, reversed_std, best)}
    assert not flipped["base class: pre-sag barely changes the std below ~220 km/h, it "
                       "matters above ~250 km/h"]
    assert not flipped["high class: sensitive only above ~300 km/h"]
    rising = {c: b[::-1] for c, b in best.items()}
    assert not any(f["holds"] for f in findings(speeds, presags, std, rising)
                   if "optimal pre-sag" in f["finding"])
    assert all(f["why"].startswith("docs/seed-presag/why.md#") for f in result)


def test_quick_mode_says_where_its_reduced_grid_gives_another_verdict():
    """Quick mode's grid (base class, 200/330 km/h, 0/0.2/0.5 per mille) taken out of the full
    study's own tables (docs/seed-presag/findings.json, the same runs): finding 1 holds there
    (200 km/h against 330 only: 6.6 < 8.4 N) but not in the full study (300 and 360 km/h spread
    less than 200 km/h); quick mode must say so, naming the speeds it leaves out, and agree
    with the full study where the grid does not matter."""
    import numpy as np

    from orchestrator.studies.seed_study import (FULL_STUDY, QUICK_PRESAGS, QUICK_SPEEDS,
                                                 findings, quick_against_full)
    full = json.loads(FULL_STUDY.read_text())
    rows = [full["speeds_km_h"].index(v) for v in QUICK_SPEEDS]
    cols = [full["presags_per_mille"].index(p) for p in QUICK_PRESAGS]
    std = {"base": np.array(full["std_N"]["base"])[rows][:, cols]}
    best = {"base": np.array(full["optimal_presag_per_mille"]["base"])[rows]}
    found = findings(QUICK_SPEEDS, QUICK_PRESAGS, std, best)
    grid = quick_against_full(found, QUICK_SPEEDS, QUICK_PRESAGS, ("base",))
    first = found[0]
    assert first["finding"].startswith("base class: pre-sag barely changes the std below")
    assert first["holds"] and first["full_study_holds"] is False
    assert "leaves out 160/250/300/360 km/h" in first["differs_from_full_study"]
    assert grid["differ"] == [first["finding"]]
    for f in found[1:]:
        assert f["holds"] == f["full_study_holds"] and "differs_from_full_study" not in f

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

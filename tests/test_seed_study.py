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

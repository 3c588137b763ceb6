"""`ocl-cosim validate seed-presag --quick`: the robust pre-sag study runs end to end on a small
grid through the real command and reports every finding of the measures file with its verdict
(holds / differs / undecided / not judged), the tables with span-to-span scatter and the
figures. (The checks themselves: tests/test_seed_measures.py; the study's table and cases:
tests/test_presag_study.py.)"""

import json

import numpy as np
import pandas as pd

from orchestrator.cli import main
from orchestrator.studies.seed_measures import load_measures

VERDICTS = {"holds", "differs", "undecided", "not judged", "depends on the pantograph"}


def test_quick_seed_study_writes_verdicts_tables_and_figures(tmp_path, capsys):
    code = main(["validate", "seed-presag", "--quick", "--json", "--out", str(tmp_path),
                 "--workers", "2"])
    report = json.loads(capsys.readouterr().out)
    assert report["quick"] is True
    ids = [f["id"] for f in load_measures()["finding"]]
    assert [f["id"] for f in report["findings"]] == ids
    assert all(f["overall"] in VERDICTS for f in report["findings"])
    # the quick grid has the base class only: the other classes' findings are not judged
    by_id = {f["id"]: f for f in report["findings"]}
    assert by_id["low-insensitive-low-speed"]["overall"] == "not judged"
    assert by_id["base-330-figure-6"]["overall"] in {"holds", "differs", "undecided"}
    assert code == (1 if any(f["overall"] == "differs" for f in report["findings"]) else 0)
    for name in ("fig5_std_base.png", "fig9_optimal_presag.png", "verdicts.md", "verdicts.json",
                 "std_dsa380_reference_base.csv"):
        assert (tmp_path / name).stat().st_size > 0
    table = pd.read_csv(tmp_path / "std_dsa380_reference_base.csv", index_col=0)
    stds = table[[c for c in table.columns if c.startswith("std_")]].to_numpy()
    scatter = table[[c for c in table.columns if c.startswith("span_sd_")]].to_numpy()
    assert ((5.0 < stds) & (stds < 100.0)).all()  # physical contact-force stds [N]
    assert (scatter > 0).all()  # every std comes with its span-to-span spread
    assert (stds.max(axis=1) - stds.min(axis=1)).max() > 1.0  # pre-sag changes the result
    # the per-span stds the paired verdicts come from: 5 evaluated spans (6-10), their mean is
    # not the whole section's std but close to it
    spans = pd.read_csv(tmp_path / "span_std_dsa380_reference_base.csv", index_col=[0, 1])
    assert spans.shape == (6, 5) and list(spans.index.names) == ["speed_km_h", "presag_per_mille"]
    np.testing.assert_allclose(spans.mean(axis=1).to_numpy().reshape(2, 3), stds, rtol=0.15)
    # the same command again runs nothing new (resumable) and gives the same verdicts
    again = main(["validate", "seed-presag", "--quick", "--json", "--out", str(tmp_path),
                  "--workers", "2"])
    out = capsys.readouterr()
    assert again == code and json.loads(out.out)["table"] == report["table"]
    assert "6 already done, 0 to run" in out.err
    # the fast path (--catenary-model modal) into the same folder: its own runs (the full
    # model's are not taken for them), the same stds within the issue-12 acceptance (1 %), and
    # the verdicts say which catenary made them
    fast = main(["validate", "seed-presag", "--quick", "--json", "--out", str(tmp_path),
                 "--workers", "2", "--catenary-model", "modal"])
    out = capsys.readouterr()
    modal = json.loads(out.out)
    assert "0 already done, 6 to run" in out.err
    assert modal["catenary_model"] == "modal" and report["catenary_model"] == "full"
    assert fast in (0, 1)
    table_m = pd.read_csv(tmp_path / "std_dsa380_reference_base.csv", index_col=0)
    stds_m = table_m[[c for c in table_m.columns if c.startswith("std_")]].to_numpy()
    np.testing.assert_allclose(stds_m, stds, rtol=0.01)
    assert json.loads((tmp_path / "verdicts.json").read_text())["catenary_model"] == "modal"
    assert (tmp_path / "verdicts.md").read_text().startswith("Catenary model: modal")


def test_the_catenary_model_is_a_seed_presag_option_only(capsys):
    assert main(["validate", "en50318-2002", "--catenary-model", "modal"]) == 2
    assert "--catenary-model: only for the seed-presag study" in capsys.readouterr().err

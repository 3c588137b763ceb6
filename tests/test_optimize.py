"""optimize: a bounded scalar minimisation of the contact-force std over the pre-sag, started
from a coarse grid, reusing every finished run."""

import textwrap

import pandas as pd

from orchestrator.cli import main

from short_case import SHORT_BASE as BASE


def test_optimum_is_no_worse_than_the_grid_and_runs_are_reused(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "opt.toml"
    path.write_text(textwrap.dedent("""
        [sweep]
        name = "o"
        base = "base.toml"
        driver = "direct"
        [axes]
        "run.speed_km_h" = [300.0]
        [optimize]
        grid_per_mille = [0.0, 0.5, 1.0]
        tolerance_per_mille = 0.1
    """))
    out = tmp_path / "out"
    assert main(["optimize", str(path), "--out", str(out), "--workers", "1"]) == 0
    row = pd.read_csv(out / "optimum.csv").iloc[0]
    grid = [row["std_at_0"], row["std_at_0.5"], row["std_at_1"]]
    assert row["best_std_N"] <= min(grid)
    assert 0.0 <= row["best_presag_per_mille"] <= 1.0
    runs = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    assert len(runs) >= 4  # the grid and Brent's evaluations, each stored
    assert main(["optimize", str(path), "--out", str(out), "--workers", "1"]) == 0
    assert runs == {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}


def test_optimize_refuses_a_presag_axis(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "opt.toml"
    path.write_text('[sweep]\nbase = "base.toml"\ndriver = "direct"\n[axes]\n'
                    '"line.presag_per_mille" = [0.0, 0.5]\n')
    assert main(["optimize", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "the pre-sag is what optimize varies" in capsys.readouterr().err

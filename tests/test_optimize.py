"""optimize: a bounded scalar minimisation of the contact-force std over the pre-sag, started
from a coarse grid, reusing every finished run."""

import textwrap
from pathlib import Path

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


def test_the_shipped_study_file_runs_as_documented(tmp_path, capsys):
    """`ocl-cosim optimize scenarios/sweeps/seed-presag.toml` (its header and docs/sweeps.md
    say so) is accepted: its pre-sag axis is the coarse grid. A two-point copy of the file, on
    the short base scenario, runs end to end."""
    shipped = (Path(__file__).resolve().parents[1] / "scenarios" / "sweeps"
               / "seed-presag.toml").read_text()
    assert '"line.presag_per_mille" = [0.0, 0.2, 0.5, 1.0]' in shipped
    (tmp_path / "base.toml").write_text(BASE)
    text = shipped.replace('base = "../seed-base-330.toml"', 'base = "base.toml"')
    text = text.replace('"line.preset" = ["seed-low", "seed-base", "seed-high"]',
                        '"line.preset" = ["en50318-2002"]')
    text = text.replace("[160.0, 200.0, 250.0, 300.0, 330.0, 360.0]", "[300.0]")
    text = text.replace("[0.0, 0.2, 0.5, 1.0]", "[0.0, 0.5]")
    assert '"run.catenary_model" = ["modal"]' in text  # the fast path; the short copy: full
    text = text.replace('"run.catenary_model" = ["modal"]', '"run.catenary_model" = ["full"]')
    path = tmp_path / "seed-presag.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["optimize", str(path), "--out", str(out), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "grid [0.0, 0.5] per mille" in err and "[1/1," in err  # progress per case
    row = pd.read_csv(out / "optimum.csv").iloc[0]
    assert row["best_std_N"] <= min(row["std_at_0"], row["std_at_0.5"])


def test_optimize_refuses_the_grid_given_twice(tmp_path, capsys):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "opt.toml"
    path.write_text('[sweep]\nbase = "base.toml"\ndriver = "direct"\n[axes]\n'
                    '"line.presag_per_mille" = [0.0, 0.5]\n[optimize]\n'
                    'grid_per_mille = [0.0, 1.0]\n')
    assert main(["optimize", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "the pre-sag grid is given twice" in capsys.readouterr().err

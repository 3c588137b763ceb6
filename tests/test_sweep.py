"""Sweeps: the grid, parallel runs, resumption after a kill, one result table."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
import time

import pandas as pd
import pytest

from orchestrator.cli import main
from orchestrator.studies.sweep import SweepError, load_sweep

from short_case import SHORT_BASE as BASE


def write_sweep(tmp_path, axes, name="t"):
    (tmp_path / "base.toml").write_text(BASE)
    path = tmp_path / "sweep.toml"
    path.write_text(textwrap.dedent(f"""
        [sweep]
        name = "{name}"
        base = "base.toml"
        driver = "direct"
        [axes]
    """) + axes)
    return path


def test_grid_runs_in_parallel_into_one_table(tmp_path, capsys):
    path = write_sweep(tmp_path, '"run.speed_km_h" = [250.0, 300.0]\n'
                                 '"line.presag_per_mille" = [0.0, 0.5]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "2"]) == 0
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(table) == 4 and set(table["status"]) == {"ok"}
    assert sorted(zip(table["run.speed_km_h"], table["line.presag_per_mille"])) == [
        (250.0, 0.0), (250.0, 0.5), (300.0, 0.0), (300.0, 0.5)]
    assert (table["std"] > 10).all()
    # each stored run says what made it: the software's versions and the model configuration
    import json

    from orchestrator import __version__
    for run in (tmp_path / "out" / "runs").glob("*.json"):
        record = json.loads(run.read_text())["record"]
        assert record["versions"]["ocl_cosim"] == __version__
        assert record["core_config"]["catenary"]["line"] == "en50318-2002"
    # a second start finds everything done and recomputes nothing
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").glob("*.json")}
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "4 already done, 0 to run" in capsys.readouterr().err
    assert stamps == {p: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").glob("*.json")}


def test_a_killed_sweep_resumes_without_recomputing_or_losing_runs(tmp_path):
    path = write_sweep(tmp_path, '"run.speed_km_h" = [200.0, 220.0, 240.0, 260.0, 280.0, 300.0]\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "sweep", str(path),
                             "--out", str(out), "--workers", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "runs").glob("*.json"))) < 2:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker, mid-way
    proc.wait()
    finished = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    assert 2 <= len(finished) < 6
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 0
    for p, stamp in finished.items():
        assert p.stat().st_mtime_ns == stamp  # nothing that had finished was recomputed
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 6 and set(table["status"]) == {"ok"}


@pytest.mark.parametrize("axes, message", [
    ('"run.speed_km_h" = []\n', "non-empty list"),
    ('"run.speed_kmh" = [250.0]\n', "not valid scenarios"),
    ('"run.speed_km_h" = [-5.0]\n', "not valid scenarios"),
])
def test_bad_sweeps_are_refused_before_anything_runs(tmp_path, axes, message):
    with pytest.raises(SweepError, match=message):
        load_sweep(write_sweep(tmp_path, axes))


def test_bad_sweep_on_the_command_line(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_a_sweep_runs_on_a_dask_scheduler(tmp_path, capsys):
    """--scheduler: the same grid through dask.distributed (a local cluster of 2 worker
    processes stands in for machines); the results equal the process pool's."""
    distributed = pytest.importorskip("distributed")
    path = write_sweep(tmp_path, '"line.presag_per_mille" = [0.0, 0.5]\n')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:  # any free port
        code = main(["sweep", str(path), "--out", str(tmp_path / "dask"),
                     "--scheduler", cluster.scheduler_address])
    assert code == 0, capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(tmp_path / "pool"), "--workers", "2"]) == 0
    dask_table = pd.read_parquet(tmp_path / "dask" / "results.parquet")
    pool_table = pd.read_parquet(tmp_path / "pool" / "results.parquet")
    assert list(dask_table["status"]) == ["ok", "ok"]
    pd.testing.assert_series_equal(dask_table["std"], pool_table["std"])


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    pytest.importorskip("distributed")
    path = write_sweep(tmp_path, '"line.presag_per_mille" = [0.0]\n')
    code = main(["sweep", str(path), "--out", str(tmp_path / "out"),
                 "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "--scheduler tcp://127.0.0.1:9: cannot connect" in err


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "scenarios"
                                         / "sweeps").glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_sweep_file_loads_with_every_point_a_valid_scenario(path):
    sweep = load_sweep(path)  # checks every point as a scenario before anything runs
    assert len(list(sweep.points())) > 1


def _fake_point(base, driver, overrides, fmus, stop=None):
    """Stands in for a run in the pool's workers (forked from the test, so they see it): the
    point with speed 13 kills its worker process every time; the others take 0.3 s."""
    import os
    import time

    if "run.speed_km_h=13" in overrides:
        os._exit(9)
    time.sleep(0.3)
    return {"overrides": list(overrides), "status": "ok", "metrics": [{"std": 1.0}]}


@pytest.mark.skipif(__import__("multiprocessing").get_start_method() != "fork",
                    reason="the stand-in run reaches the workers by fork")
def test_a_worker_process_that_dies_loses_no_other_run(tmp_path, monkeypatch):
    """A worker killed mid-run (out of memory, a vendor FMU's crash) breaks the local pool: the
    sweep goes on in a new pool, every other point is stored once, and the point whose worker
    died when it ran alone is stored as failed with a message saying so; its neighbours, which
    died with it, run again and are not blamed."""
    from orchestrator.studies import workers
    from orchestrator.studies.sweep import Sweep, run_sweep

    monkeypatch.setattr(workers, "run_point", _fake_point)
    base = tmp_path / "base.toml"
    base.write_text(BASE)
    speeds = (10, 11, 12, 13, 14, 15, 16)
    sweep = Sweep(name="dies", origin="test", base=base, driver="direct",
                  axes=(("run.speed_km_h", speeds),))
    said = []
    table = run_sweep(sweep, tmp_path / "out", workers=2, say=said.append)
    status = {r["overrides"][0]: r["status"] for r in table}
    assert status.pop("run.speed_km_h=13") == "failed"
    assert set(status.values()) == {"ok"} and len(status) == 6
    failed = [r for r in table if r["status"] == "failed"][0]
    assert "died while it ran alone" in failed["error"] and "--retry-failed" in failed["error"]
    assert len(list((tmp_path / "out" / "runs").glob("*.json"))) == 7  # each point stored once
    assert any("lost, not stored" in s for s in said)


def test_a_stored_run_is_not_reused_after_its_line_file_or_fmu_changed(tmp_path):
    """The stored run's key covers the files a point reads besides its scenario: the line file
    and the file it extends, and a vendor FMU; a point with none keeps the key it had."""
    from orchestrator.studies.sweep import Sweep

    (tmp_path / "parent.toml").write_text('[line]\nextends = "en50318-2002"\n')
    (tmp_path / "line.toml").write_text('[line]\nextends = "parent.toml"\n')
    base = tmp_path / "base.toml"
    base.write_text(BASE.replace('preset = "en50318-2002"', 'file = "line.toml"', 1))
    assert 'file = "line.toml"' in base.read_text()
    sweep = Sweep(name="k", origin="test", base=base, driver="direct",
                  axes=(("run.speed_km_h", (250.0,)),))
    (point,) = sweep.points()
    keys = [sweep.key(point)]
    (tmp_path / "parent.toml").write_text('[line]\nextends = "en50318-2002"\n[presag]\n'
                                          'per_mille = 0.3\n')
    keys.append(sweep.key(point))
    (tmp_path / "line.toml").write_text('[line]\nextends = "parent.toml"\n# edited\n')
    keys.append(sweep.key(point))
    fmu = tmp_path / "vendor.fmu"
    fmu.write_bytes(b"first")
    with_fmu = ("run.speed_km_h=250.0", f'pantograph.1.fmu="{fmu.as_posix()}"')
    keys.append(sweep.key(with_fmu))
    fmu.write_bytes(b"second, a new release")
    keys.append(sweep.key(with_fmu))
    assert len(set(keys)) == len(keys)
    assert sweep.key(point) == keys[2]  # the same files, the same key
    plain = tmp_path / "plain.toml"
    plain.write_text(BASE)
    import hashlib

    h = hashlib.sha256(plain.read_bytes() + b"direct" + b"\0" + point[0].encode())
    assert Sweep(name="p", origin="test", base=plain, driver="direct",
                 axes=sweep.axes).key(point) == h.hexdigest()[:20]


def _switch_in_worker() -> str | None:
    return os.environ.get("OCL_COSIM_NUMBA")


@pytest.mark.parametrize("outside, inside", [(None, "1"), ("0", "0")])
def test_a_sweeps_workers_switch_the_modal_kernels_on_unless_told(monkeypatch, outside, inside):
    """A sweep's worker process runs many runs: it sets OCL_COSIM_NUMBA=1 (the catenary's
    compiled kernels: ~0.9 s to load per process, a few per cent per step) unless the
    environment says otherwise; the sweep's own process is left as it was."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from orchestrator.studies import workers

    if outside is None:
        monkeypatch.delenv("OCL_COSIM_NUMBA", raising=False)
    else:
        monkeypatch.setenv("OCL_COSIM_NUMBA", outside)
    event = multiprocessing.get_context().Event()
    with ProcessPoolExecutor(1, initializer=workers._init_worker, initargs=(event,)) as pool:
        assert pool.submit(_switch_in_worker).result(timeout=120) == inside
    assert os.environ.get("OCL_COSIM_NUMBA") == outside

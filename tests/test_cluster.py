"""Sweeps on dask.distributed workers that share no files with the client (issue 15).

- A worker run as another user (created here), from its own venv made with the system Python
  and a non-editable install of this checkout, that can read neither the client's project nor
  the sweep's folder (mode 700: scenario, line files, FMUs, --out) completes the sweep with the
  process pool's statistics (`tests/tolerances.py` CLUSTER_POOL_REL). Needs root (file modes
  stop nobody else from reading; root creates the user) and /usr/bin/python3 >= 3.11 with venv.
- A worker killed in the middle of a run: its nanny starts a new worker, which gets the FMUs
  from the worker plugin, the scheduler runs the lost point again, and every point is stored
  once.

The worker's venv takes about 1.5 minutes to make (84 s measured: pip from the package
registry, on 2 busy cores); it is kept under /tmp (~0.8 GB), named after a hash of the project's
sources and the system Python's version, and reused by later sessions while the sources are the
same: then the first test takes ~30 s, the second ~20 s (a dashboard on a free port each).
"""

from __future__ import annotations

import hashlib
import json
import os
import pwd
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.analysis.quantities import QUANTITIES
from short_case import SHORT_BASE
from tolerances import CLUSTER_POOL_ABS, CLUSTER_POOL_REL

distributed = pytest.importorskip("distributed")

REPO = Path(__file__).resolve().parents[1]
SYSTEM_PYTHON = Path("/usr/bin/python3")
PACKAGES = ("catenary_fmu", "pantograph_fmu", "orchestrator")
PROJECT_FILES = ("pyproject.toml", "README.md")
VENV_TIMEOUT_S = 900  # pip install of the project and its dependencies (~1 min measured)
WORKER_START_TIMEOUT_S = 120  # a dask worker imports and joins the scheduler (~5 s idle)
SWEEP_TIMEOUT_S = 600  # a few short FMU runs (~2 s each idle) on a busy 2-core machine

# The line of the sweeps below: a line definition file that extends a file in another folder,
# which extends a preset; both change the line, so a worker without them would run another.
LINE = """
[line]
name = "cluster-test-line"
extends = "../shared/stiff-droppers.toml"
[contact_wire]
tension_N = 22000.0
"""
LINE_BASE = """
[line]
extends = "en50318-2002"
[dropper]
stiffness_N_per_m = 2.0e5
"""


def base_scenario() -> str:
    return SHORT_BASE.replace('preset = "en50318-2002"\n[[pantograph]]',
                              'file = "../lines/cluster.toml"\n[[pantograph]]', 1)


def write_sweep(folder: Path, axis: str) -> Path:
    """The sweep file, its base scenario and the line files in folder; the sweep file's path."""
    for name, text in (("scenarios/base.toml", base_scenario()), ("lines/cluster.toml", LINE),
                       ("shared/stiff-droppers.toml", LINE_BASE)):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    path = folder / "scenarios" / "sweep.toml"
    path.write_text(textwrap.dedent(f"""
        [sweep]
        name = "cluster"
        base = "base.toml"
        driver = "fmu"
        [axes]
        {axis}
    """))
    return path


def assert_same_statistics(table: pd.DataFrame, reference: pd.DataFrame) -> None:
    assert list(table["status"]) == ["ok"] * len(reference), table.to_dict("records")
    for q in QUANTITIES:
        np.testing.assert_allclose(table[q], reference[q], rtol=CLUSTER_POOL_REL,
                                   atol=CLUSTER_POOL_ABS, err_msg=q)


# -- the other user's worker --------------------------------------------------------------------
def _sources_hash() -> str:
    h = hashlib.sha256()
    for name in PROJECT_FILES:
        h.update(name.encode() + (REPO / name).read_bytes())
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                h.update(str(path.relative_to(REPO)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def _copy_project(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in PROJECT_FILES:
        shutil.copy2(REPO / name, dest / name)
    for package in PACKAGES:
        shutil.copytree(REPO / package, dest / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


@pytest.fixture(scope="session")
def worker_venv() -> Path:
    """A venv of the system Python with this checkout installed (not editable) and dask, kept
    under /tmp by the sources' hash; readable by every user."""
    if os.geteuid() != 0:
        pytest.skip("needs root: the test creates a user and runs a dask worker as that user "
                    "(as root, file modes would not stop the worker from reading anything)")
    if not SYSTEM_PYTHON.exists():
        pytest.skip(f"{SYSTEM_PYTHON} is missing: no system Python for the worker's venv")
    probe = subprocess.run([str(SYSTEM_PYTHON), "-c", "import sys, venv, ensurepip; "
                            "print(sys.version_info >= (3, 11))"], capture_output=True, text=True)
    if probe.stdout.strip() != "True":
        pytest.skip(f"{SYSTEM_PYTHON} is older than 3.11 or has no venv/ensurepip: "
                    f"{probe.stdout.strip()} {probe.stderr.strip()}")
    version = subprocess.run([str(SYSTEM_PYTHON), "--version"], capture_output=True,
                             text=True).stdout.strip().replace(" ", "-")
    venv = Path(f"/tmp/ocl-cosim-worker-venv-{_sources_hash()}-{version}")
    ready = venv / "ocl-cosim-ready"
    if ready.exists():
        return venv
    shutil.rmtree(venv, ignore_errors=True)  # a half-made one of an earlier session
    src = Path(f"/tmp/ocl-cosim-worker-src-{os.getpid()}")
    shutil.rmtree(src, ignore_errors=True)
    try:
        _copy_project(src)
        t0 = time.perf_counter()
        subprocess.run([str(SYSTEM_PYTHON), "-m", "venv", str(venv)], check=True,
                       timeout=VENV_TIMEOUT_S)
        done = subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet",
                               f"{src}[cluster]"], capture_output=True, text=True,
                              timeout=VENV_TIMEOUT_S)
        assert done.returncode == 0, f"pip install of the project into {venv}:\n{done.stderr}"
        ready.write_text(f"made in {time.perf_counter() - t0:.0f} s\n")
    finally:
        shutil.rmtree(src, ignore_errors=True)
    venv.chmod(0o755)
    return venv


@pytest.fixture()
def worker_user():
    """A user of its own (no login, no home), removed afterwards."""
    name = f"oclw{os.getpid()}"
    subprocess.run(["useradd", "--no-create-home", "--shell", "/usr/sbin/nologin", name],
                   check=True, capture_output=True)
    try:
        yield pwd.getpwnam(name)
    finally:
        subprocess.run(["userdel", name], capture_output=True)


def _as_user(user, command, **kwargs):
    return dict(args=command, user=user.pw_uid, group=user.pw_gid, extra_groups=[], **kwargs)


def test_a_worker_that_shares_no_files_with_the_client_completes_the_sweep(
        tmp_path, worker_venv, worker_user):
    client_dir = tmp_path / "client"  # the sweep's folder: the client's project, scenarios,
    client_dir.mkdir()                # line files, FMUs and --out, none of it the worker's
    client_dir.chmod(0o700)
    project = _copy_project(client_dir / "project")  # its fmus/ is where the FMUs are built
    sweep = write_sweep(client_dir, '"line.presag_per_mille" = [0.0, 0.5]')
    worker_home = Path(f"/tmp/ocl-cosim-worker-home-{os.getpid()}")
    shutil.rmtree(worker_home, ignore_errors=True)
    worker_home.mkdir(mode=0o700)
    os.chown(worker_home, worker_user.pw_uid, worker_user.pw_gid)
    env = {"PATH": f"{worker_venv / 'bin'}:/usr/bin:/bin", "HOME": str(worker_home),
           "LANG": "C.UTF-8"}
    client_env = {**os.environ, "PYTHONPATH": str(project)}
    client_env.pop("OCL_COSIM_FMU_DIR", None)  # the project's own fmus/, in the 700 folder

    def client(*args):
        return subprocess.run([sys.executable, "-m", "orchestrator.cli", "sweep", str(sweep),
                               *args], env=client_env, cwd=client_dir, capture_output=True,
                              text=True, timeout=SWEEP_TIMEOUT_S)

    # the pool's table first (it also builds the FMUs into the project's fmus/)
    pool = client("--out", str(client_dir / "out-pool"), "--workers", "2")
    assert pool.returncode == 0, pool.stderr
    assert sorted(p.name for p in (project / "fmus").glob("*.fmu")) == ["Catenary.fmu",
                                                                        "Pantograph.fmu"]

    # what the worker's user can reach: its venv, nothing of the client
    probe = subprocess.run(**_as_user(worker_user, [str(worker_venv / "bin" / "python"), "-c",
        textwrap.dedent("""
            import sys, orchestrator
            print(orchestrator.__file__)
            for path in sys.argv[1:-1]:
                try:
                    open(path, "rb").close()
                    print("readable", path)
                except PermissionError:
                    pass
            try:
                open(sys.argv[-1], "w").close()
                print("writable", sys.argv[-1])
            except PermissionError:
                pass
        """), str(sweep), str(client_dir / "scenarios" / "base.toml"),
        str(client_dir / "lines" / "cluster.toml"), str(project / "fmus" / "Catenary.fmu"),
        str(project / "orchestrator" / "__init__.py"), str(client_dir / "out-dask.probe")],
        env=env, cwd=worker_home, capture_output=True, text=True))
    assert probe.returncode == 0, probe.stderr
    lines = probe.stdout.splitlines()
    assert lines[0].startswith(str(worker_venv)), lines  # the venv's install, not a checkout
    assert lines[1:] == [], f"the worker's user reaches the client's files: {lines[1:]}"

    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=":0") as cluster:
        worker = subprocess.Popen(**_as_user(worker_user, [
            str(worker_venv / "bin" / "dask"), "worker", cluster.scheduler_address,
            "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--death-timeout", "60",
            "--local-directory", str(worker_home / "dask")],
            env=env, cwd=worker_home, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, start_new_session=True))
        try:
            with distributed.Client(cluster.scheduler_address) as watch:
                watch.wait_for_workers(1, timeout=WORKER_START_TIMEOUT_S)
            done = client("--out", str(client_dir / "out-dask"), "--scheduler",
                          cluster.scheduler_address)
        finally:
            os.killpg(worker.pid, signal.SIGTERM)
            try:
                worker.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(worker.pid, signal.SIGKILL)
                worker.wait()
    shutil.rmtree(worker_home, ignore_errors=True)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    dask_table = pd.read_parquet(client_dir / "out-dask" / "results.parquet")
    pool_table = pd.read_parquet(client_dir / "out-pool" / "results.parquet")
    assert_same_statistics(dask_table, pool_table)
    # the line files reached the worker: another line gives other statistics
    assert not np.allclose(dask_table["std"], _preset_line_std(tmp_path), rtol=1e-3)
    stored = sorted((client_dir / "out-dask" / "runs").glob("*.json"))
    assert len(stored) == 2 and all(json.loads(p.read_text())["status"] == "ok"
                                    for p in stored)


def _preset_line_std(tmp_path: Path) -> list[float]:
    """The sweep's points on the preset that the test's line file extends (direct driver)."""
    from orchestrator.studies.sweep import load_sweep, run_sweep

    folder = tmp_path / "preset"
    sweep = write_sweep(folder, '"line.presag_per_mille" = [0.0, 0.5]')
    (folder / "scenarios" / "base.toml").write_text(SHORT_BASE)
    sweep.write_text(sweep.read_text().replace('driver = "fmu"', 'driver = "direct"'))
    table = run_sweep(load_sweep(sweep), folder / "out", workers=2, say=lambda _: None)
    return [row["metrics"][0]["std"] for row in table]


# -- a worker killed in the middle of a run -----------------------------------------------------
def test_a_worker_killed_mid_run_is_replaced_and_every_point_is_stored_once(
        tmp_path, monkeypatch):
    from orchestrator.studies.sweep import load_sweep, run_sweep

    monkeypatch.setenv("OCL_COSIM_FMU_DIR", str(tmp_path / "fmus"))
    sweep = load_sweep(write_sweep(
        tmp_path, '"run.speed_km_h" = [270.0, 280.0, 290.0, 300.0]'))
    out = tmp_path / "out"
    said: list[str] = []
    result: dict = {}
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0") as cluster, \
            distributed.Client(cluster.scheduler_address) as watch:

        def sweep_thread():
            try:
                result["table"] = run_sweep(sweep, out, scheduler=cluster.scheduler_address,
                                            say=said.append)
            except BaseException as exc:  # reported by the test below
                result["error"] = exc

        thread = threading.Thread(target=sweep_thread, daemon=True)
        thread.start()
        deadline = time.time() + SWEEP_TIMEOUT_S
        while time.time() < deadline and not list((out / "runs").glob("*.json")):
            time.sleep(0.05)
        # one run stored: the worker (one thread, four points) is in the second run now
        (address, (pid, executing)), = watch.run(_pid_and_executing).items()
        os.kill(pid, signal.SIGKILL)
        thread.join(SWEEP_TIMEOUT_S)
        assert not thread.is_alive(), "the sweep did not end"
        (new_address, (new_pid, _)), = watch.run(_pid_and_executing).items()
    assert "error" not in result, result.get("error")
    assert executing == 1, "the worker was not in a run when it was killed"
    assert new_pid != pid and new_address != address  # the nanny's new worker ran the rest
    table = result["table"]
    assert [r["status"] for r in table] == ["ok"] * 4, table
    assert len(list((out / "runs").glob("*.json"))) == 4
    for point in sweep.points():  # one progress line (one storing) per point
        assert sum(" ".join(point) in line and "] " in line for line in said) == 1, said
    assert not [line for line in said if "not stored" in line], said
    assert said[-1].startswith("sweep cluster: 4 runs in"), said


def _pid_and_executing(dask_worker) -> tuple[int, int]:
    """A worker's process id and how many tasks it is executing (`Client.run` on it)."""
    return os.getpid(), len(dask_worker.state.executing)

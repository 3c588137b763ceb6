"""Sweeps on dask.distributed workers that share no files with the client (issue 15).

- A worker run as another user (created here), from its own venv made with the system Python
  and a non-editable install of this checkout, that can read neither the client's project nor
  the sweep's folder (mode 700: scenario, line files, FMUs, --out) completes the sweep with the
  process pool's statistics (`tests/tolerances.py` CLUSTER_POOL_REL). Needs root (file modes
  stop nobody else from reading; root creates the user) and /usr/bin/python3 >= 3.11 with venv.
- A worker killed in the middle of a run: its nanny starts a new worker, which gets the FMUs
  from the worker plugin, the scheduler runs the lost point again, and every point is stored
  once.
- A shipped run (line file extending a file in another folder, a vendor FMU) is the client's
  scenario again on a "worker" after the client's folder is gone; a worker with other code
  stores nothing; a stopped sweep stops its run in flight on the worker.

The worker's venv is made for each session (~10-15 s: a wheel of this checkout); the
dependencies it uses come from a venv of the system Python kept in /tmp (~0.8 GB) by the hash
of pyproject.toml, made once (~1-1.5 min: pip from the package registry). With it in place the
other-user test takes ~25-50 s (2 + 2 FMU runs, a worker's start), the kill test ~20 s, the
others ~5-15 s each, on 2 shared cores.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import pwd
import shutil
import signal
import subprocess
import sys
import tempfile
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
# A run of 345 m at 20 km/h (62 s simulated, 62 000 steps of 1 ms: ~75 s on an idle core) that
# a stopped sweep must end long before: its worker is free again within this bound.
LONG_RUN_AXES = '"run.speed_km_h" = [20.0]\n"run.end_m" = [400.0]'
STOPPED_WITHIN_S = 30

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


# -- a run as data ------------------------------------------------------------------------------
VENDOR_PANTOGRAPH = """
[[pantograph]]
fmu = "../vendors/VendorMinPantograph.fmu"
map = { wire_height = "z_wire", contact_force = "F_contact", head_height = "z_head", speed = "v_train" }
parameters = { F_static = 120.0 }
offset_m = 5.0
"""


def test_a_shipped_run_is_the_same_scenario_without_any_file_of_the_client(tmp_path):
    """The point's scenario made on a "worker" from the shipped data alone, after the client's
    folder is gone: the same scenario as the client's, its line files and its vendor FMU byte
    for byte in the worker's folders."""
    from orchestrator.scenario import load_run_scenario
    from orchestrator.studies.shipping import FmuSet, ship_point, unpack
    from vendor_min_fmu import NO_COMPILER, build_min_vendor_fmu

    client = tmp_path / "client"
    write_sweep(client, '"run.speed_km_h" = [250.0]')
    if build_min_vendor_fmu(client / "vendors") is None:
        pytest.skip(NO_COMPILER)
    base = client / "scenarios" / "base.toml"
    base.write_text(base.read_text().replace("[run]", VENDOR_PANTOGRAPH + "[run]"))
    overrides = ("run.speed_km_h=250.0", "line.presag_per_mille=0.3")
    expected, _ = load_run_scenario(base, overrides)
    originals = {name: (client / name).read_bytes() for name in (
        "lines/cluster.toml", "shared/stiff-droppers.toml", "vendors/VendorMinPantograph.fmu")}

    fmus = FmuSet()
    shipped = ship_point(base, overrides, fmus)
    assert str(client) not in repr(shipped.scenario)  # no path of the client in the data
    wire = pickle.dumps((shipped, fmus.files))  # as it travels
    client.rename(tmp_path / "gone")
    shipped, files = pickle.loads(wire)
    store, scratch = tmp_path / "worker" / "fmus", tmp_path / "worker" / "lines"
    FmuSet.write(files, store)
    scenario = unpack(shipped, store, scratch)

    line = Path(scenario.catenary["line"])
    assert line.is_relative_to(scratch) and line.read_bytes() == originals["lines/cluster.toml"]
    assert (line.parent.parent / "shared" / "stiff-droppers.toml").read_bytes() == \
        originals["shared/stiff-droppers.toml"]  # where the line's extends finds it
    vendor = Path(scenario.pantographs[1]["fmu"])
    assert vendor.is_relative_to(store)
    assert vendor.read_bytes() == originals["vendors/VendorMinPantograph.fmu"]
    assert scenario.name == expected.name and scenario.origin == expected.origin
    for field in ("speed_m_s", "start_m", "end_m", "time_step_s", "evaluation_spans",
                  "cutoff_hz", "algorithm", "events", "record", "end_time_s", "warnings"):
        assert getattr(scenario, field) == getattr(expected, field), field
    assert {**scenario.catenary, "line": None} == {**expected.catenary, "line": None}
    assert [{**p, "fmu": None} for p in scenario.pantographs] == \
        [{**p, "fmu": None} for p in expected.pantographs]


# -- the other user's worker --------------------------------------------------------------------
def _copy_project(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in PROJECT_FILES:
        shutil.copy2(REPO / name, dest / name)
    for package in PACKAGES:
        shutil.copytree(REPO / package, dest / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def _system_python() -> str:
    """The system Python's version ("Python-3.11.2"); skips when it cannot make the venv."""
    if not SYSTEM_PYTHON.exists():
        pytest.skip(f"{SYSTEM_PYTHON} is missing: no system Python for the worker's venv")
    probe = subprocess.run([str(SYSTEM_PYTHON), "-c", "import sys, venv, ensurepip; "
                            "print(sys.version_info >= (3, 11))"], capture_output=True, text=True)
    if probe.stdout.strip() != "True":
        pytest.skip(f"{SYSTEM_PYTHON} is older than 3.11 or has no venv/ensurepip: "
                    f"{probe.stdout.strip()} {probe.stderr.strip()}")
    return subprocess.run([str(SYSTEM_PYTHON), "--version"], capture_output=True,
                          text=True).stdout.strip().replace(" ", "-")


def _pip(venv: Path, *args) -> None:
    done = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", *args],
                          capture_output=True, text=True, timeout=VENV_TIMEOUT_S)
    assert done.returncode == 0, f"pip {' '.join(args)} in {venv}:\n{done.stderr}"


def _dependencies(version: str, src: Path) -> Path:
    """A venv of the system Python with the project's dependencies and its cluster extra (not
    the project), kept in /tmp by the hash of pyproject.toml: made once (~1.5 min)."""
    key = hashlib.sha256((REPO / "pyproject.toml").read_bytes()).hexdigest()[:16]
    deps = Path(f"/tmp/ocl-cosim-worker-deps-{key}-{version}")
    ready = deps / "ocl-cosim-ready"
    if ready.exists():
        return deps
    shutil.rmtree(deps, ignore_errors=True)  # a half-made one of an earlier session
    t0 = time.perf_counter()
    subprocess.run([str(SYSTEM_PYTHON), "-m", "venv", str(deps)], check=True,
                   timeout=VENV_TIMEOUT_S)
    _pip(deps, "install", "--quiet", f"{src}[cluster]")
    _pip(deps, "uninstall", "--quiet", "--yes", "ocl-cosim")  # each session installs its own
    deps.chmod(0o755)
    ready.write_text(f"made in {time.perf_counter() - t0:.0f} s\n")
    return deps


@pytest.fixture(scope="session")
def worker_venv():
    """The worker's own venv, made with the system Python for this session, readable by every
    user: this checkout installed into it (a wheel built from a copy, not editable), its
    dependencies from the cached `_dependencies` venv (a .pth file puts them on its path)."""
    if os.geteuid() != 0:
        pytest.skip("needs root: the test creates a user and runs a dask worker as that user "
                    "(as root, file modes would not stop the worker from reading anything)")
    version = _system_python()
    work = Path(tempfile.mkdtemp(prefix="ocl-cosim-worker-", dir="/tmp"))
    try:
        src = _copy_project(work / "src")
        deps = _dependencies(version, src)
        venv = work / "venv"
        subprocess.run([str(SYSTEM_PYTHON), "-m", "venv", "--without-pip", str(venv)],
                       check=True)
        site, = (venv / "lib").glob("python3*/site-packages")
        deps_site, = (deps / "lib").glob("python3*/site-packages")
        (site / "ocl-cosim-dependencies.pth").write_text(f"{deps_site}\n")
        _pip(deps, "install", "--quiet", "--no-deps", "--target", str(site), str(src))
        shutil.rmtree(src)
        work.chmod(0o755)
        yield venv
    finally:
        shutil.rmtree(work, ignore_errors=True)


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
            str(worker_venv / "bin" / "python"), "-m", "distributed.cli.dask_worker",
            cluster.scheduler_address,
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
    assert abs(dask_table["std"][0] / _preset_line_std(tmp_path) - 1) > 1e-3
    stored = sorted((client_dir / "out-dask" / "runs").glob("*.json"))
    assert len(stored) == 2 and all(json.loads(p.read_text())["status"] == "ok"
                                    for p in stored)


def _preset_line_std(tmp_path: Path) -> float:
    """The sweep's first point on the preset that the test's line file extends (direct)."""
    from orchestrator.studies.workers import run_point

    (tmp_path / "preset.toml").write_text(SHORT_BASE)
    row = run_point(str(tmp_path / "preset.toml"), "direct", ("line.presag_per_mille=0.0",),
                    None)
    assert row["status"] == "ok", row
    return row["metrics"][0]["std"]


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


# -- a worker with other code -------------------------------------------------------------------
def test_a_worker_with_other_code_runs_nothing_and_nothing_is_stored(tmp_path, monkeypatch):
    """The client's sources differ from the worker's (here: the client says so): every point
    is reported lost with the reason, none is stored, the sweep says how to resume."""
    from orchestrator.studies import cluster as cluster_module
    from orchestrator.studies.sweep import load_sweep, run_sweep

    sweep_file = write_sweep(tmp_path, '"run.speed_km_h" = [300.0]')
    sweep_file.write_text(sweep_file.read_text().replace('driver = "fmu"', 'driver = "direct"'))
    monkeypatch.setattr(cluster_module, "code_digest", lambda: "0123456789abcdef")
    said: list[str] = []
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0") as cluster:
        table = run_sweep(load_sweep(sweep_file), tmp_path / "out",
                          scheduler=cluster.scheduler_address, say=said.append)
    assert [r["status"] for r in table] == ["not run"]
    assert not list((tmp_path / "out" / "runs").glob("*.json"))
    lost = [line for line in said if "lost, not stored" in line]
    assert len(lost) == 1 and "runs other ocl-cosim code than the client" in lost[0], said
    assert "run the same command again to resume" in said[-1], said


# -- a stopped sweep ----------------------------------------------------------------------------
def test_a_stopped_sweep_stops_its_runs_on_the_workers(tmp_path):
    """stop() (Ctrl-C) during a long run: the run stops on its worker at its next look at the
    sweep's stop event, long before its end, and nothing of it is stored."""
    from orchestrator.studies.sweep import load_sweep, run_sweep

    sweep_file = write_sweep(tmp_path, LONG_RUN_AXES)
    sweep_file.write_text(sweep_file.read_text().replace('driver = "fmu"', 'driver = "direct"'))
    stop = threading.Event()
    result: dict = {}
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0") as cluster, \
            distributed.Client(cluster.scheduler_address) as watch:

        def sweep_thread():
            result["table"] = run_sweep(load_sweep(sweep_file), tmp_path / "out",
                                        scheduler=cluster.scheduler_address,
                                        say=lambda _: None, stop=stop.is_set)

        thread = threading.Thread(target=sweep_thread, daemon=True)
        thread.start()

        def executing() -> int:
            (_, (_, n)), = watch.run(_pid_and_executing).items()
            return n

        deadline = time.time() + WORKER_START_TIMEOUT_S
        while time.time() < deadline and not executing():
            time.sleep(0.1)
        assert executing() == 1, "the run did not start"
        stop.set()
        thread.join(STOPPED_WITHIN_S)
        assert not thread.is_alive(), "the stopped sweep did not return"
        deadline = time.time() + STOPPED_WITHIN_S
        while time.time() < deadline and executing():
            time.sleep(0.1)
        assert executing() == 0, f"the run still goes on {STOPPED_WITHIN_S} s after the stop"
    assert [r["status"] for r in result["table"]] == ["not run"]
    assert not list((tmp_path / "out" / "runs").glob("*.json"))

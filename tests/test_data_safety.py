"""Runs that never lose data: Ctrl-C, SIGTERM and SIGKILL of `run` and `sweep`, an unwritable
--out, a failed run beside a complete one, `--set` without `--out`.

Every test drives the real command line in a subprocess (`python -m orchestrator.cli` with this
checkout first on PYTHONPATH, so the code under test is the code beside this file) and checks
what is on disk afterwards; none depends on the orchestrator's module layout. Commands that are
interrupted start in their own session (their own process group), as a terminal starts them:
a terminal's Ctrl-C is SIGINT to the whole group (`os.killpg`). Processes are found through
/proc (Linux).

What is required (the issue "runs that never lose data"):
- an interrupted `run`, with any driver, keeps what it recorded (timeseries.csv up to the
  interrupt), its run.json says "status": "interrupted", it exits with 130 (after SIGTERM
  130 or 143), no traceback;
- a sweep interrupted with Ctrl-C stores no run in flight as a result (or stores it as
  "interrupted" and redoes it), so that after resuming every point is done;
  `sweep --retry-failed` redoes the points stored as failed;
- SIGTERM or SIGINT to a sweep's main process alone ends its workers within seconds; after a
  SIGKILL of the main process the workers stop by themselves when their current run ends;
- an existing --out that cannot be written is refused before the run (exit 2, named, no
  traceback);
- a folder never mixes two runs: a failed or interrupted run goes beside a complete one, into
  a folder the command names;
- `run --set ...` without --out writes into a folder, and under a name, that say what was run.
"""

from __future__ import annotations

import json
import os
import re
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

from short_case import SHORT_BASE

REPO = Path(__file__).resolve().parents[1]

DT_S = 1e-3  # SHORT_BASE's time step (the scenario default)
SPEED_KM_H = 300.0  # SHORT_BASE's speed
START_M = 55.0  # SHORT_BASE's start
# A complete run: SHORT_BASE as it is (x = 55-125 m, 0.84 s simulated, ~1 s of stepping).
SHORT_END_M = 125.0
# A run to interrupt: x = 55-300 m, 2.94 s simulated, about 3 s of stepping on an idle core, so
# that a signal sent at a quarter of it lands with seconds to spare before its end.
LONG_END_M = 300.0
LONG_ROWS = round((LONG_END_M - START_M) / (SPEED_KM_H / 3.6) / DT_S) + 1  # a complete run's
# The interrupts are sent once the run's progress output (stderr, "NAME (DRIVER): N %") shows
# at least this percentage, so that a known share of the run has been recorded.
STEPPING_PERCENT = 25
# The signal reaches the run within milliseconds of the progress line; the rest of the run
# takes seconds: an interrupted run has far fewer rows than a complete one.
INTERRUPTED_AT_MOST = 0.9  # of a complete run's rows

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention for Ctrl-C
# SIGTERM: 130 (interrupted, as for Ctrl-C) or 143 (128 + SIGTERM, the shell's convention) are
# both reasonable; dying by the signal (a negative returncode) is not.
EXIT_TERMINATED = (130, 143)
DONE = ("ok", "done")  # a finished sweep point: sweep.py stores "ok" today, the issue says "done"

# Time-outs, all on a 2-core machine shared with other work (each is a bound, not a wait):
STARTUP_TIMEOUT_S = 120  # a command's start until its progress / first sweep record (~3 s idle)
EXIT_TIMEOUT_S = 60  # an interrupted command writes what it recorded and exits (~1 s needed)
COMMAND_TIMEOUT_S = 300  # a whole short command (~3 s idle)
# "A few seconds": after SIGTERM or SIGINT to a sweep's main process, it and its workers are gone.
WORKER_GRACE_S = 5
# After a SIGKILL of a sweep's main process its workers end with their current run: one run of
# that sweep takes ~3 s alone, twice that when the two cores are busy; 20 s is that with margin.
ORPHAN_DEADLINE_S = 20
IN_FLIGHT_DELAY_S = 0.5  # after a sweep record appears: the next run is being set up or stepped
WORKERS_BUSY_DELAY_S = 1.0  # after a sweep's workers exist: they are importing or running
POLL_S = 0.05
OUTPUT_DRAIN_S = 2  # reading what an ended command left in its pipes takes milliseconds

PROGRESS = re.compile(r"(\d+) %")


# -- helpers: commands --------------------------------------------------------------------------
def environment(**extra: str) -> dict[str, str]:
    """This checkout first on PYTHONPATH; no FMU folder from outside (runs pass --fmu-dir)."""
    env = dict(os.environ)
    env.pop("OCL_COSIM_FMU_DIR", None)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env.update(extra)
    return env


def command(*argv) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", *map(str, argv)]


def cli(*argv, cwd=None, env=None) -> subprocess.CompletedProcess:
    """`ocl-cosim ARGV...` to its end: returncode, stdout, stderr."""
    return subprocess.run(command(*argv), cwd=cwd, env=env or environment(), capture_output=True,
                          text=True, timeout=COMMAND_TIMEOUT_S)


class Started:
    """`ocl-cosim ARGV...` started in its own session, its output read as it comes. As a context
    manager it kills its process group on the way out if it is still there."""

    def __init__(self, *argv, cwd=None, env=None):
        self.proc = subprocess.Popen(command(*argv), cwd=cwd, env=env or environment(),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.pid = self.proc.pid
        self.out_lines: list[str] = []
        self.err_lines: list[str] = []
        self._stepping = threading.Event()
        self._readers = [threading.Thread(target=self._read, args=(s, lines), daemon=True)
                         for s, lines in ((self.proc.stdout, self.out_lines),
                                          (self.proc.stderr, self.err_lines))]
        for r in self._readers:
            r.start()

    def _read(self, stream, lines):
        for line in stream:
            lines.append(line)
            m = PROGRESS.search(line)
            if stream is self.proc.stderr and m and int(m.group(1)) >= STEPPING_PERCENT:
                self._stepping.set()
        self._stepping.set()  # at the end of the output too: the waiter then sees why

    @property
    def stderr(self) -> str:
        return "".join(self.err_lines)

    @property
    def stdout(self) -> str:
        return "".join(self.out_lines)

    def wait_for_stepping(self) -> None:
        """Until the run's progress shows STEPPING_PERCENT; it must still be running then."""
        assert self._stepping.wait(STARTUP_TIMEOUT_S), f"no progress in time:\n{self.stderr}"
        assert self.proc.poll() is None, f"the run ended before it could be interrupted " \
                                         f"(exit {self.proc.returncode}):\n{self.stderr}"

    def wait_for(self, condition, what: str, timeout=STARTUP_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert self.proc.poll() is None, f"ended before {what}:\n{self.stderr}"
            assert time.monotonic() < deadline, f"no {what} in {timeout} s:\n{self.stderr}"
            time.sleep(POLL_S)

    def ctrl_c(self) -> None:
        os.killpg(self.pid, signal.SIGINT)  # what a terminal does: the whole process group

    def finish(self, timeout=EXIT_TIMEOUT_S) -> int:
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running {timeout} s after the signal:\n{self.stderr}")
        for r in self._readers:  # the rest of the output (orphans may hold the pipes open)
            r.join(OUTPUT_DRAIN_S)
        return code

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        # The whole group, also when the main process has ended: its orphaned workers are
        # still in it (and hold its output pipes, which the reader threads read until EOF).
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
        for r in self._readers:
            r.join(OUTPUT_DRAIN_S)


# -- helpers: processes (/proc) -----------------------------------------------------------------
def _stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state first), None if gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text.rsplit(")", 1)[1].split()


def descendants(pid: int) -> dict[int, str]:
    """Every process below pid: {pid: start time (to tell a reused pid)}."""
    parents: dict[int, list[int]] = {}
    starts: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := _stat(int(entry.name))) is not None:
            parents.setdefault(int(fields[1]), []).append(int(entry.name))
            starts[int(entry.name)] = fields[19]
    found, todo = {}, [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found[child] = starts[child]
            todo.append(child)
    return found


def alive(procs: dict[int, str]) -> list[int]:
    """Those of procs still running (a zombie has ended: its parent just did not reap it)."""
    running = []
    for pid, start in procs.items():
        fields = _stat(pid)
        if fields is not None and fields[0] != "Z" and fields[19] == start:
            running.append(pid)
    return running


def wait_until_gone(procs: dict[int, str], timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while alive(procs) and time.monotonic() < deadline:
        time.sleep(POLL_S)
    return alive(procs)


def kill_all(procs: dict[int, str]) -> None:
    """Clean-up of what a test started (by pid, each checked to be the process it recorded)."""
    for pid in alive(procs):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# -- helpers: scenarios, sweeps, files ----------------------------------------------------------
def write_scenario(folder: Path, name: str, end_m: float) -> Path:
    """SHORT_BASE named `name`, ending at end_m (statistics over span 2, 60-120 m)."""
    assert "end_m = 125.0" in SHORT_BASE
    path = folder / f"{name}.toml"
    path.write_text(f'[scenario]\nname = "{name}"\n'
                    + SHORT_BASE.replace("end_m = 125.0", f"end_m = {end_m}"), encoding="utf-8")
    return path


def write_sweep(folder: Path, driver: str, end_m: float, speeds: list[float]) -> Path:
    (folder / "base.toml").write_text(SHORT_BASE.replace("end_m = 125.0", f"end_m = {end_m}"),
                                      encoding="utf-8")
    path = folder / "sweep.toml"
    path.write_text(textwrap.dedent(f"""
        [sweep]
        name = "safety"
        base = "base.toml"
        driver = "{driver}"
        [axes]
        "run.speed_km_h" = {speeds!r}
    """), encoding="utf-8")
    return path


def records(out: Path) -> dict[Path, dict]:
    """The sweep's stored runs (DIR/runs/<key>.json, sweep.py)."""
    return {p: json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))}


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file below folder by its relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def changes(before: dict[str, bytes], after: dict[str, bytes]) -> dict[str, list[str]]:
    """The files of two snapshots that differ, by kind (empty lists: the same files)."""
    return {"changed": sorted(k for k in before.keys() & after.keys() if before[k] != after[k]),
            "removed": sorted(before.keys() - after.keys()),
            "added": sorted(after.keys() - before.keys())}


UNCHANGED = {"changed": [], "removed": [], "added": []}


def run_record(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())


def assert_no_traceback(text: str) -> None:
    assert "Traceback" not in text, text


def assert_recorded_until_interrupt(out: Path) -> None:
    """timeseries.csv holds the rows from t = 0 up to the interrupt: every step of them, none
    after it (more than the STEPPING_PERCENT seen, clearly fewer than a complete run's)."""
    assert (out / "timeseries.csv").exists(), sorted(p.name for p in out.iterdir())
    frame = pd.read_csv(out / "timeseries.csv")
    rows = len(frame)
    assert STEPPING_PERCENT / 100 * LONG_ROWS <= rows <= INTERRUPTED_AT_MOST * LONG_ROWS, rows
    np.testing.assert_allclose(frame["time_s"], np.arange(rows) * DT_S, rtol=0, atol=1e-9)
    assert np.isfinite(frame["contact_force_1_N"]).all()


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    """Catenary.fmu and Pantograph.fmu, built once for this file by `ocl-cosim build-fmus`."""
    folder = tmp_path_factory.mktemp("fmus")
    done = cli("build-fmus", "--out", folder)
    assert done.returncode == 0, done.stderr
    return folder


# -- 3: an interrupted run keeps what it recorded ----------------------------------------------
@pytest.mark.parametrize("driver", ["fmu", "in-process", "direct"])
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_an_interrupted_run_keeps_what_it_recorded(tmp_path, fmu_dir, driver, how):
    scenario = write_scenario(tmp_path, "long", LONG_END_M)
    out = tmp_path / "out"
    with Started("run", scenario, "--driver", driver, "--out", out, "--fmu-dir", fmu_dir) as run:
        run.wait_for_stepping()
        helpers = descendants(run.pid)  # the plot helper (runs/plot_helper.py), its own session
        if how == "ctrl-c":
            run.ctrl_c()
        else:
            os.kill(run.pid, signal.SIGTERM)  # to the process alone, as `kill PID` does
        code = run.finish()
    left = wait_until_gone(helpers, WORKER_GRACE_S)
    kill_all(helpers)
    assert not left, f"processes of the run still there after it ended: {left}"
    assert_no_traceback(run.stderr)
    expected = (EXIT_INTERRUPTED,) if how == "ctrl-c" else EXIT_TERMINATED
    assert code in expected, (code, run.stderr)
    assert (out / "run.json").exists(), f"nothing kept in {out}:\n{run.stderr}"
    assert run_record(out)["status"] == "interrupted", run_record(out).get("error")
    assert_recorded_until_interrupt(out)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def test_a_plot_helper_killed_mid_run_leaves_the_plots_to_the_run(tmp_path):
    """The helper that draws the plots on the other core (runs/plot_helper.py) killed while the
    run steps: the run draws them itself and says so in run.json."""
    scenario = write_scenario(tmp_path, "long", LONG_END_M)
    out = tmp_path / "out"
    with Started("run", scenario, "--driver", "direct", "--out", out) as run:
        run.wait_for_stepping()
        helpers = [pid for pid in descendants(run.pid) if "plot_helper" in _cmdline(pid)]
        if not helpers and len(os.sched_getaffinity(0)) < 2:
            pytest.skip("one usable core: no plot helper is started")
        assert helpers, f"no plot helper among {descendants(run.pid)}"
        for pid in helpers:
            os.kill(pid, signal.SIGKILL)
        code = run.finish()
    assert code == 0, run.stderr
    assert_no_traceback(run.stderr)
    record = run_record(out)
    assert record["status"] == "done"
    assert {"contact_force.png", "heights.png"} <= set(record["files"]), record["files"]
    assert record["plot_helper"].startswith("failed, plots drawn in the command"), record
    for name in ("contact_force.png", "heights.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- 1: an interrupted sweep resumes every point; --retry-failed -------------------------------
def test_an_interrupted_sweep_resumes_to_every_point_done(tmp_path, fmu_dir):
    """Ctrl-C while a run is in flight (fmu driver: today the interrupt inside the FMU is
    stored as a failed run, which a restart counts as done)."""
    env = environment(OCL_COSIM_FMU_DIR=str(fmu_dir))
    # two runs of ~2 s on one worker: the first finishes, the second is in flight
    sweep = write_sweep(tmp_path, "fmu", end_m=200.0, speeds=[280.0, 300.0])
    out = tmp_path / "out"
    with Started("sweep", sweep, "--out", out, "--workers", "1", env=env) as first:
        first.wait_for(lambda: records(out), "first finished run")
        time.sleep(IN_FLIGHT_DELAY_S)  # the second run is under way
        first.ctrl_c()
        code = first.finish()
    assert code != 0, "an interrupted sweep reported success"
    assert_no_traceback(first.stderr)
    stored = {tuple(r["overrides"]): r["status"] for r in records(out).values()}
    assert set(stored.values()) <= {*DONE, "interrupted"}, stored
    again = cli("sweep", sweep, "--out", out, "--workers", "1", env=env)
    assert again.returncode == 0, again.stderr
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 2 and set(table["status"]) <= set(DONE), table.to_dict("records")


def test_retry_failed_redoes_the_points_stored_as_failed(tmp_path):
    sweep = write_sweep(tmp_path, "direct", end_m=SHORT_END_M, speeds=[250.0, 300.0])
    out = tmp_path / "out"
    first = cli("sweep", sweep, "--out", out, "--workers", "2")
    assert first.returncode == 0, first.stderr
    (failed, row), (kept, _) = records(out).items()
    row.update(status="failed", error="coupling failed: (a failure of an earlier start)")
    row.pop("metrics", None)
    failed.write_text(json.dumps(row))  # as a failed run is stored
    kept_bytes = kept.read_bytes()
    again = cli("sweep", sweep, "--out", out, "--workers", "2", "--retry-failed")
    assert again.returncode == 0, again.stderr
    assert records(out)[failed]["status"] in DONE
    assert kept.read_bytes() == kept_bytes  # a done point is not redone
    assert set(pd.read_csv(out / "results.csv")["status"]) <= set(DONE)


# -- 2: a sweep's workers end with it ----------------------------------------------------------
def _busy_sweep(tmp_path) -> Started:
    """A sweep of 6 runs of ~3 s on 2 workers (use it as a context manager, then
    `_wait_until_busy`)."""
    sweep = write_sweep(tmp_path, "direct", end_m=LONG_END_M,
                        speeds=[250.0, 260.0, 270.0, 280.0, 290.0, 300.0])
    return Started("sweep", sweep, "--out", tmp_path / "out", "--workers", "2")


def _wait_until_busy(started: Started) -> dict[int, str]:
    """The sweep's workers, once both exist and are importing or running."""
    started.wait_for(lambda: len(descendants(started.pid)) >= 2, "workers")
    time.sleep(WORKERS_BUSY_DELAY_S)
    return descendants(started.pid)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_a_signal_to_the_sweep_alone_ends_its_workers(tmp_path, sig):
    workers: dict[int, str] = {}
    try:
        with _busy_sweep(tmp_path) as started:
            workers = _wait_until_busy(started)
            main = {started.pid: _stat(started.pid)[19]}
            os.kill(started.pid, sig)  # the main process only, not its group
            left = wait_until_gone({**main, **workers}, WORKER_GRACE_S)
            assert not left, (f"of the sweep {started.pid} and its workers {sorted(workers)}, "
                              f"{left} still run {WORKER_GRACE_S} s after {sig.name}")
            assert_no_traceback(started.stderr)
    finally:
        kill_all(workers)


def test_workers_of_a_killed_sweep_stop_by_themselves(tmp_path):
    workers: dict[int, str] = {}
    try:
        with _busy_sweep(tmp_path) as started:
            workers = _wait_until_busy(started)
            os.kill(started.pid, signal.SIGKILL)  # the main process only: no chance to clean up
            started.proc.wait()
            left = wait_until_gone(workers, ORPHAN_DEADLINE_S)
            assert not left, (f"workers {left} of the killed sweep still run "
                              f"{ORPHAN_DEADLINE_S} s later (a run takes ~3 s)")
    finally:
        kill_all(workers)


# -- 4: an unwritable --out is refused before the run ------------------------------------------
class _Locked:
    """A folder nobody can write into: file modes for a user, the immutable attribute for root
    (root ignores file modes)."""

    def __init__(self, folder: Path):
        self.folder = folder

    def __enter__(self):
        if os.geteuid() != 0:
            self.folder.chmod(0o555)
            return self.folder
        try:
            done = subprocess.run(["chattr", "+i", str(self.folder)], capture_output=True,
                                  text=True)
        except FileNotFoundError:
            pytest.skip("running as root (file modes do not stop root) and chattr is not "
                        "installed: no way to make an unwritable folder")
        if done.returncode != 0:
            pytest.skip(f"running as root (file modes do not stop root) and chattr +i fails on "
                        f"this file system ({done.stderr.strip()}): no way to make an "
                        "unwritable folder")
        return self.folder

    def __exit__(self, *exc):
        if os.geteuid() != 0:
            self.folder.chmod(0o755)
        else:
            subprocess.run(["chattr", "-i", str(self.folder)], check=True)


def test_an_unwritable_out_folder_is_refused_before_the_run(tmp_path):
    scenario = write_scenario(tmp_path, "long", LONG_END_M)
    out = tmp_path / "locked"
    out.mkdir()
    with _Locked(out):
        done = cli("run", scenario, "--driver", "direct", "--out", out)
    assert_no_traceback(done.stderr)
    assert done.returncode == EXIT_BAD_INPUT, (done.returncode, done.stderr)
    assert str(out) in done.stderr, done.stderr
    assert not PROGRESS.search(done.stderr), f"the run started:\n{done.stderr}"
    assert not any(out.iterdir())


# -- 5: a folder never mixes two runs ----------------------------------------------------------
@pytest.fixture(scope="module")
def complete_run(tmp_path_factory) -> Path:
    """A complete run (direct driver, SHORT_BASE): results folder to copy from."""
    tmp = tmp_path_factory.mktemp("complete")
    out = tmp / "complete"
    done = cli("run", write_scenario(tmp, "short", SHORT_END_M), "--driver", "direct",
               "--out", out)
    assert done.returncode == 0, done.stderr
    assert {"metrics.json", "run.json", "timeseries.csv", "contact_force.png"} <= {
        p.name for p in out.iterdir()}
    return out


@pytest.mark.parametrize("how", ["failed", "interrupted"])
def test_a_failed_or_interrupted_run_goes_beside_a_complete_one(tmp_path, complete_run, how):
    """Failed: an evaluation section (span 5) the run does not cover (the run goes to its end
    and fails in the evaluation; refusing it before the run, exit 2 and nothing written, is
    right too); interrupted: Ctrl-C during a long run."""
    results = tmp_path / "results"
    out = results / "case"
    shutil.copytree(complete_run, out)
    before = snapshot(out)
    if how == "failed":
        scenario = write_scenario(tmp_path, "short", SHORT_END_M)
        done = cli("run", scenario, "--driver", "direct", "--out", out,
                   "--set", "evaluation.spans=[5, 5]")
        code, said = done.returncode, done.stdout + done.stderr
    else:
        scenario = write_scenario(tmp_path, "long", LONG_END_M)
        with Started("run", scenario, "--driver", "direct", "--out", out) as run:
            run.wait_for_stepping()
            run.ctrl_c()
            code = run.finish()
        said = run.stdout + run.stderr
    assert code != 0, said
    assert_no_traceback(said)
    assert changes(before, snapshot(out)) == UNCHANGED, "the complete run's folder changed"
    beside = [d for d in results.iterdir() if d.is_dir() and d != out]
    if how == "failed" and not beside and code == EXIT_BAD_INPUT and not PROGRESS.search(said):
        return  # also right: the uncovered evaluation section refused before the run started
    assert len(beside) == 1, f"expected one folder beside {out}, found {beside}:\n{said}"
    assert beside[0].name in said, f"the command does not say where the run went:\n{said}"
    assert run_record(beside[0])["status"] == how


# -- 6: --set without --out ---------------------------------------------------------------------
def test_set_without_out_names_the_folder_and_the_run_after_what_was_run(tmp_path):
    scenario = write_scenario(tmp_path, "short", SHORT_END_M)
    base = cli("run", scenario, "--driver", "direct", cwd=tmp_path)
    assert base.returncode == 0, base.stderr
    (base_out,) = (tmp_path / "results").iterdir()
    before = snapshot(base_out)
    changed = cli("run", scenario, "--driver", "direct", "--set", "run.speed_km_h=250",
                  cwd=tmp_path)
    assert changed.returncode == 0, changed.stderr
    assert changes(before, snapshot(base_out)) == UNCHANGED, \
        "the --set run changed the base scenario's results"
    new = [d for d in (tmp_path / "results").iterdir() if d != base_out]
    assert len(new) == 1, f"expected a folder for the --set run beside {base_out}: {new}"
    assert "250" in new[0].name, new[0].name
    record = run_record(new[0])
    assert record["scenario"]["run"]["speed_km_h"] == 250
    titles = [t for t in (record.get("name"), record.get("title")) if t]
    assert any(t != "short" and "250" in t for t in titles), titles

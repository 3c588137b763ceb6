"""A run's two plots drawn by a helper process on the machine's other core.

Drawing the plots in the command's own process cost it matplotlib's import (0.45-0.65 s) and
the drawing (0.4-0.7 s) after the run, a third of `ocl-cosim run`'s time besides the stepping.
The helper is a second Python process started when the job starts (`PlotHelper.start`): it
imports matplotlib and draws a small figure into memory while the run sets up and steps, then
waits. After the run, `draw` hands it the recorded arrays and the plots' titles; it draws both
PNGs into the staging folder while the command writes the time series and the statistics, and
`result` collects the names it wrote.

Nothing depends on it: any failure of the helper (it could not start, died, answered nothing
in time, or failed to draw) makes `result` raise `HelperFailed`, and the caller draws the plots
in its own process as before (`outputs.write_run`), so a run's files are the same either way
(the PNGs byte for byte: test). It runs in a session of its own, so a Ctrl-C at the terminal
reaches only the command (which stops the run cleanly and still writes its files), and it ends
when the command closes its input, whatever happened. It is not started where it cannot help:
one usable core, or `OCL_COSIM_PLOT_HELPER=0`.

Protocol (stdin / stdout, pickle): request {"data": a TimeSeries (outputs.plot_copy), "plots":
[...], "out": folder} -> reply ("ok", [file names]) or ("error", text).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
import time
from pathlib import Path

ENV = "OCL_COSIM_PLOT_HELPER"  # "0": draw in the command's own process
ROOT = Path(__file__).resolve().parents[2]  # the folder holding the orchestrator package
WAIT_S = 120.0  # at most this long for the helper's answer, plus WAIT_PER_SAMPLE_S per sample
WAIT_PER_SAMPLE_S = 1e-4
ERROR_CHARS = 2000


class HelperFailed(RuntimeError):
    """The helper did not draw the plots; the caller draws them itself."""


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class PlotHelper:
    """Call order: `PlotHelper.start()` (None where no helper is used) -> `draw(data, plots,
    out)` -> `result()` (the files written, or HelperFailed) -> `close()` (always; also
    without draw)."""

    def __init__(self, proc: subprocess.Popen):
        self._proc = proc
        self._sender: threading.Thread | None = None
        self._send_error: BaseException | None = None
        self._samples = 0
        self._answered = False

    @classmethod
    def start(cls) -> "PlotHelper | None":
        if os.environ.get(ENV, "1").strip() == "0" or _usable_cores() < 2 or not sys.executable:
            return None
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
        # In ROOT, not the user's folder, which `-m` would put first on the helper's path (a
        # folder of theirs named orchestrator would be imported instead); a session or process
        # group of its own, so that Ctrl-C at the terminal reaches only the command.
        group = {"creationflags": subprocess.CREATE_NEW_PROCESS_GROUP} if os.name == "nt" else {
            "start_new_session": True}
        try:
            proc = subprocess.Popen([sys.executable, "-m", __name__], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env,
                                    cwd=ROOT, **group)
        except (OSError, ValueError):
            return None
        return cls(proc)

    def draw(self, data, plots: list[dict], out: Path) -> None:
        """Hands the plots over; returns at once (a thread writes the request, so that a
        helper still importing matplotlib does not hold the command up)."""
        self._samples = len(data.time_s)
        payload = pickle.dumps({"data": data, "plots": plots, "out": str(Path(out).resolve())},
                               protocol=pickle.HIGHEST_PROTOCOL)
        self._sender = threading.Thread(target=self._send, args=(payload,), daemon=True)
        self._sender.start()

    def _send(self, payload: bytes) -> None:
        try:
            self._proc.stdin.write(payload)
            self._proc.stdin.close()
        except BaseException as exc:  # a dead helper: BrokenPipeError
            self._send_error = exc

    def result(self) -> list[str]:
        if self._sender is None:
            raise HelperFailed("nothing was handed to the helper")
        timeout = WAIT_S + WAIT_PER_SAMPLE_S * self._samples
        deadline = time.monotonic() + timeout
        self._sender.join(timeout)
        if self._sender.is_alive() or self._send_error is not None:
            raise HelperFailed(f"the request did not reach the helper: {self._send_error}")
        answer: list[bytes] = []
        reader = threading.Thread(target=lambda: answer.append(self._proc.stdout.read()),
                                  daemon=True)  # the answer ends where the helper closes it
        reader.start()
        reader.join(max(0.0, deadline - time.monotonic()))
        if reader.is_alive():
            raise HelperFailed(f"no answer within {timeout:.0f} s")
        try:
            status, value = pickle.loads(answer[0])
        except Exception as exc:
            raise HelperFailed(f"no answer (exit code {self._proc.poll()}): {exc}") from None
        self._answered = True
        if status != "ok":
            raise HelperFailed(str(value))
        return list(value)

    def close(self) -> None:
        """Ends the helper: one that answered is ending by itself (waited for a moment), any
        other is killed (it has nothing the command still needs)."""
        proc = self._proc
        try:
            proc.wait(1.0 if self._answered else 0.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            pass
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()
            except (OSError, ValueError):
                pass


def _serve() -> int:
    from ..analysis.plots import draw_plots, warm

    warm()  # matplotlib imported, fonts loaded: while the command sets up and steps
    raw = sys.stdin.buffer.read()
    if not raw:
        return 0  # the command needed no plots (or ended before its run)
    try:
        request = pickle.loads(raw)
        reply = ("ok", draw_plots(request["data"], request["plots"], Path(request["out"])))
    except Exception as exc:
        reply = ("error", f"{type(exc).__name__}: {exc}"[:ERROR_CHARS])
    sys.stdout.buffer.write(pickle.dumps(reply))
    sys.stdout.buffer.flush()
    os._exit(0)  # the files are closed; the interpreter's teardown would only delay the answer


if __name__ == "__main__":
    sys.exit(_serve())

"""Ctrl-C and SIGTERM during long work: the first signal sets a flag that the work checks
between steps (so it ends cleanly, keeps what it has and says it was interrupted); the second
SIGINT raises KeyboardInterrupt at once. A signal must not land inside an FMU call: pythonfmu
turns an exception there into fmi2Fatal, which looks like a failing FMU.

Call order: `with StopRequest() as stop: work(stop=stop)`; `stop()` is true once a signal
came; `stop.signal` names it.
"""

from __future__ import annotations

import signal

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    def __init__(self):
        self.signal: str | None = None
        self._saved = {}

    def __call__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum, frame):
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> "StopRequest":
        for s in SIGNALS:
            self._saved[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._saved.items():
            signal.signal(s, handler)

"""Compiled kernels of the modal catenary's step (modal.py), opt-in: with numba installed (the
`fast` extra: `pip install ocl-cosim[fast]`) and OCL_COSIM_NUMBA=1, the step's passes over the
modes run as five compiled kernels instead of numpy calls; otherwise the numpy step, which gives
the same numbers to round-off (tests/test_modal_step.py runs both against the reference).

Why opt-in (measured, docs/fast_catenary.md "Cost"): the kernels take the step from ~30 numpy
calls to five kernel calls, but what is left (the Python of predict / commit, the positions'
tables) keeps the gain at 1.2-1.4x (m = 1,050 and 2,100, one and two loads), while
compiling them costs ~10 s on first use in each new location (numba caches next to modal_numba.py;
an FMU unpacked into a fresh folder compiles again), which is more than a whole EN 50318 run.

`AVAILABLE`: whether the kernels are used by new models. The kernels reassociate sums
(fastmath), so they differ from the numpy step by round-off only.
"""

from __future__ import annotations

import importlib
import importlib.util
import os

# numba is imported only when a kernel is first used (an opted-in model, the tests): importing
# it costs ~0.4 s in every process that loads the catenary (each FMU instance's host too), and
# its presence in an FMU's host took part in pythonfmu 0.7.0's heap corruption at the host's
# exit after a fatal initialisation error (tests/test_fmus.py, bad parameters)
INSTALLED = importlib.util.find_spec("numba") is not None
AVAILABLE = INSTALLED and os.environ.get("OCL_COSIM_NUMBA", "").strip().lower() in (
    "1", "on", "yes", "true")

KERNELS = ("free_step", "slack_step", "slack_test", "commit_step", "uplift")


def __getattr__(name: str):
    """The compiled kernels (modal_numba.py), imported on first use."""
    if name in KERNELS and INSTALLED:
        kernels = importlib.import_module(__name__.rsplit(".", 1)[0] + ".modal_numba")
        for k in KERNELS:
            globals()[k] = getattr(kernels, k)
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

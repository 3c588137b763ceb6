"""Compiled kernels of the catenary's step: with numba installed (a dependency of the package;
the Python that hosts an FMU may lack it) the modal step (modal.py) runs as a few compiled
kernels (position tables, free step, the droppers' float32 slack-test pass, the slack
correction, the slack test, the commit with the steady arms' uplift; for one load the first
four as one call, predict_one, and the last two as another, commit_one) instead of numpy
calls, and the finite-element step (dynamics.py: the full model and the moving window's) its
free solve as one kernel (the predictors, K u in band storage, the banded Cholesky solve:
fe_free), the rest of its prediction as another (fe_predict, with every load carrying force)
and its commit (slack test and end motion) as a third (fe_commit); the numpy step gives the same
numbers to round-off (tests/test_modal_step.py and tests/test_dynamics.py run both against the
references). A third set serves the modal catenary's eigen-analysis (eigen.py): the inverse
iteration's LDL^T factorisation and solve (eigen_numba.py), with LAPACK's pivoted LU where it
is absent or a shift needs it (the same modes to round-off: tests/test_fast_catenary.py).

When they are used (`enabled()`, read when a model is made): whenever numba is installed,
unless OCL_COSIM_NUMBA is 0 (off, no, false); the finite-element step's prediction also needs
the unit loads' responses precomputed (`DynamicsOptions.load_response_budget_mb`). They cost
~0.4 s in each process at the first modal step (numba's import and typing context, the
compiled code from the cache) and save a quarter to a third of a step: EN 50318 300 km/h
through the FMUs, run.json's stepping 1.62 s with the numpy step, 1.25 s with them, the whole
command 3.5 s either way; the seed study's 72-run grid (modes cached, 2 workers) 61-66 s
(docs/fast_catenary.md, "Cost"); the finite-element ones docs/dynamics.md ("The compiled
step"). Compiling them costs ~8 s once per machine and version of modal_numba.py (4.5 s before
the one-load kernels of session 12), ~4 s for fe_numba.py: each set is imported from a copy
of its file in the machine's cache, beside which numba keeps what it compiled
(`_load_kernels`).

The kernels reassociate sums (fastmath), so they differ from the numpy step by round-off only.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import logging
import os
import sys
from pathlib import Path

from .cache import PROGRESS_LOGGER, cache_root

# numba is imported only when a kernel is first used (a modal model's first step): importing
# it costs ~0.5 s in every process that loads the catenary (each FMU instance's host too), and
# its presence in an FMU's host took part in pythonfmu 0.7.0's heap corruption at the host's
# exit after a fatal initialisation error (tests/test_fmus.py, bad parameters)
INSTALLED = importlib.util.find_spec("numba") is not None
SWITCH = "OCL_COSIM_NUMBA"


def enabled() -> bool:
    """Whether a new model uses the kernels: numba installed and OCL_COSIM_NUMBA not off (0,
    off, no, false); unset or anything else: on."""
    return INSTALLED and os.environ.get(SWITCH, "").strip().lower() not in ("0", "off", "no",
                                                                             "false")

KERNELS = ("free_step", "elongations", "position", "predict_one", "slack_step", "slack_test",
           "commit_step", "commit_one", "uplift")
FE_KERNELS = ("fe_free", "fe_predict", "fe_commit")
EIGEN_KERNELS = ("ldlt_factor", "ldlt_solve")
# each set: (its source module, its kernels, what it is for, its first compilation's time)
_SETS = {"modal": ("modal_numba", KERNELS, "the modal step's", "about 8 s"),
         "fe": ("fe_numba", FE_KERNELS, "the finite-element step's", "about 4 s"),
         "eigen": ("eigen_numba", EIGEN_KERNELS, "the eigen-analysis's", "about 2 s")}


_LOADED: dict = {}  # per set: True once loaded, or why they could not be


def load(which: str = "modal") -> bool:
    """The kernels of a set ("modal": modal_numba.py; "fe": fe_numba.py; "eigen":
    eigen_numba.py) loaded, every kernel's
    compiled code warmed (`warm`), once per process: True when they can be used. Where numba is
    installed but they cannot be loaded (a broken numba or llvmlite, a compiler error), False,
    said once in the progress log: the model then takes the numpy step (the same numbers to
    round-off) instead of failing."""
    if which not in _LOADED:
        _, names, what, _ = _SETS[which]
        try:
            kernels = _load_kernels(which)
            kernels.warm()  # every kernel's code loaded (or compiled) now, in the set-up
            for k in names:
                globals()[k] = getattr(kernels, k)
            _LOADED[which] = True
        except Exception as exc:  # noqa: BLE001 - any failure: the numpy step instead
            _LOADED[which] = f"{type(exc).__name__}: {exc}"
            logging.getLogger(PROGRESS_LOGGER).warning(
                "catenary: numba is installed but %s compiled kernels could not be loaded (%s); "
                "the numpy step runs instead (the same results to round-off, slower; "
                "OCL_COSIM_NUMBA=0 skips the attempt)", what, _LOADED[which])
    return _LOADED[which] is True


def __getattr__(name: str):
    """The compiled kernels (modal_numba.py, fe_numba.py, eigen_numba.py), loaded on first
    use."""
    for which, (_, names, what, _) in _SETS.items():
        if name in names and INSTALLED:
            if not load(which):
                raise RuntimeError(f"{what} kernels could not be loaded: {_LOADED[which]}")
            return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _load_kernels(which: str = "modal"):
    """A set's module (modal_numba.py, fe_numba.py, eigen_numba.py), imported from a copy in the
    machine's cache
    (`cache.cache_root()`, kernels/ocl_<module>_<sha256 of the source>.py) so that numba's on-disk cache of the
    compiled kernels, kept beside the source it was compiled from, serves every later process:
    an FMU's copy of the package is unpacked into a new folder each time, where numba would
    compile again (~10 s). Without a usable cache folder, the bundled module itself."""
    module_name, _, what, takes = _SETS[which]
    source = Path(__file__).with_name(f"{module_name}.py")
    root = cache_root()
    if root is not None:
        try:
            text = source.read_bytes()
            name = f"ocl_{module_name}_{hashlib.sha256(text).hexdigest()[:16]}"
            if name in sys.modules:
                return sys.modules[name]
            target = root / "kernels" / f"{name}.py"
            if not target.is_file():  # written once: numba checks the source's time stamp
                target.parent.mkdir(parents=True, exist_ok=True)
                partial = target.with_name(f".{name}.{os.getpid()}.partial")
                partial.write_bytes(text)
                os.replace(partial, target)
                logging.getLogger(PROGRESS_LOGGER).info(
                    "catenary: compiling %s kernels (%s, once per machine and version; kept "
                    "in %s)", what, takes, target.parent)
            spec = importlib.util.spec_from_file_location(name, target)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module
        except OSError:  # a cache folder that cannot be written: compile in place
            pass
    return importlib.import_module(f"{__name__.rsplit('.', 1)[0]}.{module_name}")

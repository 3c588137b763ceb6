"""Where the catenary keeps what it computes once per machine (modes, compiled kernels):
$OCL_COSIM_CACHE, else ~/.cache/ocl-cosim; OCL_COSIM_CACHE=off keeps nothing. While it computes
them (seconds to minutes) it says so, INFO, on the logger PROGRESS_LOGGER: the name is the
contract with whatever runs the model (the ocl-cosim command line prints it as it comes; the
catenary FMU also hands it to its host's FMI log)."""

from __future__ import annotations

import os
from pathlib import Path

PROGRESS_LOGGER = "ocl_cosim.progress"


def cache_root() -> Path | None:
    root = os.environ.get("OCL_COSIM_CACHE")
    if root is not None and root.strip().lower() in ("off", "0", "none", ""):
        return None
    return Path(root) if root else Path.home() / ".cache" / "ocl-cosim"

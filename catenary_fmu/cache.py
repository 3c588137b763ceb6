"""Where the catenary keeps what it computes once per machine (modes, compiled kernels):
$OCL_COSIM_CACHE, else ~/.cache/ocl-cosim; OCL_COSIM_CACHE=off keeps nothing."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path | None:
    root = os.environ.get("OCL_COSIM_CACHE")
    if root is not None and root.strip().lower() in ("off", "0", "none", ""):
        return None
    return Path(root) if root else Path.home() / ".cache" / "ocl-cosim"

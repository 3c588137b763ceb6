"""Our FMUs for a run: where they are (`--fmu-dir`, `$OCL_COSIM_FMU_DIR`, else fmus/ at the
repository root), built first when missing or stale, and their record for run.json (path,
SHA-256, build record)."""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
from typing import Mapping

from ..build.fmus import (DEFAULT_EVENTS, DEFAULT_SUPPORTS, build_fmus, fmu_is_stale,
                          read_build_record)

log = logging.getLogger(__name__)

FMU_DIR_ENV = "OCL_COSIM_FMU_DIR"
REPO_FMU_DIR = Path(__file__).resolve().parents[2] / "fmus"
MODELS = ("Catenary", "Pantograph")


def fmu_dir(explicit: str | os.PathLike | None = None) -> Path:
    """--fmu-dir, else $OCL_COSIM_FMU_DIR, else fmus/ at the repository root."""
    if explicit:
        return Path(explicit)
    if os.environ.get(FMU_DIR_ENV):
        return Path(os.environ[FMU_DIR_ENV])
    return REPO_FMU_DIR


def stale_reasons(folder: Path, n_pantographs: int, models=MODELS,
                  n_speed_events: int = 0, n_supports: int = 0) -> list[str]:
    """Why the FMUs in folder must be (re)built; empty when they are current. The catenary
    must have exactly one load slot per pantograph: an unused slot is stepped as a load
    position of its own (EN 50318 300 km/h through the FMUs, one pantograph: 2 slots cost
    5 % more per step than 1 with the full catenary, 12 % with the modal one)."""
    reasons = []
    for model in models:
        path = folder / f"{model}.fmu"
        if not path.exists():
            reasons.append(f"{path.name} is missing")
        elif fmu_is_stale(path, min_slots=n_pantographs if model in ("Catenary", "Train")
                          else None, min_events=n_speed_events,
                          min_supports=n_supports or None):
            reasons.append(f"{path.name} is stale (other sources or builder, too few slots or "
                           "support channels for the run, or not built by ocl-cosim)")
        elif model == "Catenary":
            slots = (read_build_record(path) or {}).get("slots")
            if slots != slot_count(n_pantographs):
                reasons.append(f"{path.name} has {slots} pantograph slots, the run "
                               f"{n_pantographs} pantograph(s)")
    return reasons


def slot_count(n_pantographs: int) -> int:
    """The catenary's load slots for a run of n pantographs (one each)."""
    return max(1, n_pantographs)


def prepare_fmus(folder: Path, n_pantographs: int, say=log.info, models=MODELS,
                 n_speed_events: int = 0, n_supports: int = 0) -> dict[str, Path]:
    """Our FMUs `models` (Catenary.fmu and Pantograph.fmu unless asked; "Train" for an SSP
    export, with room for `n_speed_events`) in folder, built first if missing or stale; the
    catenary with one load slot per pantograph and a support channel for each of the line's
    `n_supports` supports (the default count when it has fewer). Raises
    build.fmus.FmuBuildError."""
    reasons = stale_reasons(folder, n_pantographs, models, n_speed_events, n_supports)
    if reasons:
        say(f"building FMUs into {folder}: {'; '.join(reasons)}")
        return build_fmus(folder, slots=slot_count(n_pantographs),
                          supports=max(DEFAULT_SUPPORTS, n_supports),
                          events=max(DEFAULT_EVENTS, n_speed_events), models=models)
    return {model: folder / f"{model}.fmu" for model in models}


def fmu_record(paths: Mapping[str, Path]) -> dict:
    return {model: {"path": str(Path(p).resolve()),
                    "sha256": hashlib.sha256(Path(p).read_bytes()).hexdigest(),
                    "build_record": read_build_record(p)} for model, p in paths.items()}

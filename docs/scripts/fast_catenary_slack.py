"""Dropper slackening, full against modal catenary: EN 50318:2002 at 300 km/h (direct driver).

For each model, per step the set of slack droppers (hooked on the catenary's commit); prints the
dropper-steps slack, the droppers that were ever slack, the largest number slack at once, and
the share of steps at which both models have exactly the same slack set.

    OPENBLAS_NUM_THREADS=1 python docs/scripts/fast_catenary_slack.py [SCENARIO ...]
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np

from orchestrator.cli.progress import progress_printer
from orchestrator.master.execution import Execution
from orchestrator.runs.systems import core_system
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def slack_record(path: Path, extra: dict) -> np.ndarray:
    sc = load_scenario(path)
    sc = dataclasses.replace(sc, catenary={**dict(sc.catenary), **extra})
    system, _ = core_system(sc)
    run = Execution(sc, system)
    cat, rows = system.catenary, []
    commit = cat.commit

    def hooked(pred, f1, force=False):
        ok = commit(pred, f1, force)
        if ok:
            rows.append(cat.slack)
        return ok

    cat.commit = hooked
    run.run(progress_printer(f"{path.name} {extra or ''}".strip()))
    return np.array(rows)


def main():
    paths = [Path(p) for p in sys.argv[1:]] or [ROOT / "scenarios" / "en50318-2002-300.toml"]
    for path in paths:
        full = slack_record(path, {})
        fast = slack_record(path, {"model": "modal"})
        n = min(len(full), len(fast))
        same = np.all(full[:n] == fast[:n], axis=1).mean()
        print(f"{path.name}: dropper-steps slack full {int(full.sum())}, modal {int(fast.sum())}; "
              f"droppers ever slack full {int(full.any(0).sum())}, modal "
              f"{int(fast.any(0).sum())} (same set: {np.array_equal(full.any(0), fast.any(0))}); "
              f"most at once full {int(full.sum(1).max())}, modal {int(fast.sum(1).max())}; "
              f"steps with the same slack set {100 * same:.2f} %")


if __name__ == "__main__":
    main()

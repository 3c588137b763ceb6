"""Studies made of many runs: EN 50318 validation (`validate.py`), sweeps (`sweep.py`), pre-sag
optimisation (`optimize.py`) and the seed paper's study (`seed_study.py`). Imports `runs/` and
below; printing is the command line's."""

"""Studies made of many runs: EN 50318 validation (`validate.py`), sweeps (`sweep.py`), pre-sag
optimisation (`optimize.py`) and the seed paper's pre-sag study (`presag_study.py`, judged by `seed_measures.py` under `references/seed_measures.toml`). Imports `runs/` and
below; printing is the command line's."""

"""Runs: a scenario's coupled system built from its FMUs or model cores (`systems.py`,
`parameters.py`, `fmus.py`), run with a driver (`drivers.py`), its files written into a results
folder that never mixes two runs (`outputs.py`), and the whole `ocl-cosim run` job without
printing (`job.py`). Imports `master/`, `analysis/`, `scenario/`, `slaves/`, `build/`."""

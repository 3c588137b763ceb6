"""Slaves: the protocol the master drives (`base.py`) and its implementations: FMI 2.0 and 3.0
FMUs through fmpy (`fmi2.py`, `fmi3.py`, `opening.open_slave` picks one), pythonfmu FMUs
in-process (`in_process.py`), vendor FMUs behind the role names (`mapped.py`); what an FMU
offers (`interface.py`), the roles it can serve (`roles.py`), units (`units.py`), and the model
cores found by entry point for the monolithic driver (`cores.py`). Imports nothing of the
orchestrator above it."""

"""The master: one execution loop (`execution.py`) over a coupled system of FMUs
(`fmu_system.py`) or model cores (`monolithic.CoreSystem`), master algorithms behind one
interface (`algorithm.py`; `predicted_implicit.py`, `implicit.py`, `explicit.py`,
`monolithic.py`; chosen by `choice.py`), the contact solves (`coupling.py`), the clock's
kinematics and events (`schedule.py`), observers (`observers.py`) and what they record
(`tick.py`, `timeseries.py`). Imports `scenario/` and `slaves/`, nothing above."""

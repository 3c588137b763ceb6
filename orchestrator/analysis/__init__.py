"""Analysis of a recorded run: the reported quantities (`quantities.py`), EN 50367 statistics
(`metrics.py`, `evaluation.py`) and plots (`plots.py`). Imports nothing of the orchestrator."""

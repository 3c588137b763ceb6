"""Building our FMUs (`fmus.py`): beside the run layers; imports only `slaves.units` (the one unit
table) and the package version."""

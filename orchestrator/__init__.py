"""Orchestrator: master algorithms, scenarios, metrics, sweeps and the command line.

It knows FMUs and variable names, never the model packages (catenary_fmu, pantograph_fmu).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ocl-cosim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

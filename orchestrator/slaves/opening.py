"""The slave of an FMU file, whichever FMI version it is: `open_slave(path, name)`."""

from __future__ import annotations

from pathlib import Path

from .base import SlaveError
from .fmi2 import FmuSlave
from .fmi3 import Fmu3Slave
from .interface import FmuReadError, declared_version


def fmi_version(path: str | Path) -> str:
    """The fmiVersion attribute of the FMU's model description (zip archive or folder)."""
    try:
        return declared_version(Path(path))
    except FmuReadError as exc:
        raise SlaveError(str(exc)) from None


def open_slave(path: str | Path, instance_name: str):
    """The slave of the FMU at path: FmuSlave for FMI 2.0, fmi3.Fmu3Slave for FMI 3.0."""
    version = fmi_version(path)
    if version.startswith("2"):
        return FmuSlave(path, instance_name)
    if version.startswith("3"):
        return Fmu3Slave(path, instance_name)
    raise SlaveError(f"{path}: its model description says fmiVersion={version or '(none)'!r};"
                     " only FMI 2.0 and 3.0 co-simulation FMUs run (an FMI 1.0 FMU, or an "
                     "exporter that wrote the wrong version)", instance_name)

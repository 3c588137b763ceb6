"""A pythonfmu FMU driven in-process: its Python slave class called directly, no FMI C layer.

`PythonFmuSlave(path, instance_name)` has `FmuSlave`'s interface (the slave protocol of our
masters: variables by name, parameters, initialisation, set/get, do_step, states, logs, errors),
so the master drives it exactly as it drives an FMU through fmpy. It reads the FMU's model
description, extracts the archive, imports the slave script named in
`resources/slavemodule.txt` (under a private module name, so an FMU of another build loaded in the
same process cannot be mixed up with it) and instantiates the class named by the model
identifier, with the extracted resources folder, as pythonfmu's C wrapper does. The modules
beside the script (our FMUs' slave kit copy, `ocl_catenary_kit.py`, ...) are staged with it: the
private name is made from the script and from them, so a script that imports its kit from
beside itself (as ours do) gets this FMU's copy, and two builds that differ only in the kit are
two modules.

What it is for: running any pythonfmu FMU (ours or a vendor's) in the master's process with a
Python debugger or profiler reaching into the model, and without the ctypes and C-wrapper cost
per call (`ocl-cosim run --driver in-process`). The model code that runs is the FMU's own, so the
results equal those through FMI (a test checks it).

Status semantics follow pythonfmu's wrapper: `do_step` returning False is fmi2Discard and an
exception is fmi2Error; both raise `SlaveError` with the slave's last log messages.
"""

from __future__ import annotations

import hashlib
import importlib.util
import shutil
import sys
import tempfile
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .base import SlaveBase, SlaveError


class PythonFmuSlave(SlaveBase):
    def __init__(self, path: str | Path, instance_name: str):
        from fmpy import extract

        md = self._open_description(path, instance_name)
        self._log: deque[str] = deque(maxlen=20)
        self._dir = tempfile.mkdtemp(prefix=f"ocl-inproc-{instance_name}-")
        resources = Path(extract(str(self.path), unzipdir=self._dir)) / "resources"
        marker = resources / "slavemodule.txt"
        if not marker.is_file():
            self._cleanup()
            raise SlaveError(f"{self.path} is not a pythonfmu FMU (no resources/slavemodule.txt)"
                             ": only pythonfmu FMUs can run in-process; use --driver fmu",
                             instance_name)
        module_name = marker.read_text(encoding="utf-8").strip()
        script = resources / f"{module_name}.py"
        private = f"_ocl_inprocess_{module_name}_{_digest(script)}"
        module = sys.modules.get(private)
        try:
            if module is None:
                spec = importlib.util.spec_from_file_location(private, script)
                module = importlib.util.module_from_spec(spec)
                sys.modules[private] = module
                spec.loader.exec_module(module)
            cls = getattr(module, md.coSimulation.modelIdentifier)
            self._slave = cls(instance_name=instance_name, resources=str(resources),
                              visible=False)
        except Exception as exc:
            sys.modules.pop(private, None)
            self._cleanup()
            raise SlaveError(f"{instance_name}: the slave class of {self.path.name} could not "
                             f"be instantiated ({type(exc).__name__}: {exc})",
                             instance_name) from None
        self._drain()
        self._vr_cache: dict[tuple, list[int]] = {}

    # -- logging --------------------------------------------------------------------------------
    def _drain(self) -> None:
        queue = getattr(self._slave, "log_queue", None)
        if queue:
            self._log.extend(str(getattr(m, "msg", m)) for m in queue)
            queue.clear()

    def last_log_lines(self) -> list[str]:
        self._drain()
        return list(self._log)

    def _call(self, what: str, fn):
        try:
            result = fn()
        except SlaveError:
            raise
        except Exception as exc:  # fmi2Error in pythonfmu's wrapper
            raise self.error(what, exc) from None
        self._drain()
        return result

    # -- variables ------------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        s = self._slave
        setters = {"Real": (s.set_real, float), "Integer": (s.set_integer, int),
                   "Enumeration": (s.set_integer, int), "Boolean": (s.set_boolean, bool),
                   "String": (s.set_string, str)}
        for name, value in values.items():
            if name not in self.variables:
                raise SlaveError(f"{self.name}: no parameter named {name}", self.name)
            var = self.variables[name]
            setter, convert = setters[var.type]
            self._call(f"set {name}", lambda: setter([var.value_reference], [convert(value)]))

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        vr, vals = self.vrs(names), [float(v) for v in values]
        self._call("setReal", lambda: self._slave.set_real(vr, vals))

    def get_real(self, names: Sequence[str]) -> list[float]:
        vr = self.vrs(names)
        return self._call("getReal", lambda: self._slave.get_real(vr))

    def get_integer(self, names: Sequence[str]) -> list[int]:
        vr = self.vrs(names)
        return self._call("getInteger", lambda: self._slave.get_integer(vr))

    def fast(self, names: Sequence[str]):
        """(set, get) callables bound to these variables, for hot loops (errors surface as the
        slave's exceptions; the caller turns them into a SlaveError with `error()`)."""
        vr, s = self.vrs(names), self._slave
        return (lambda values: s.set_real(vr, values)), (lambda: s.get_real(vr))

    # -- life cycle -----------------------------------------------------------------------------
    def enter_initialization(self, start_time: float = 0.0) -> None:
        self._call("setupExperiment", lambda: self._slave.setup_experiment(start_time, None, None))
        self._call("enterInitializationMode", self._slave.enter_initialization_mode)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._slave.exit_initialization_mode)

    def raw_step(self, t: float, dt: float) -> None:
        if not self._slave.do_step(t, dt):
            raise SlaveError(f"{self.name}: doStep at t = {t:.6f} s returned Discard", self.name,
                             self.last_log_lines())

    def do_step(self, t: float, dt: float) -> None:
        self._call(f"doStep at t = {t:.6f} s", lambda: self.raw_step(t, dt))

    def reset(self) -> None:
        raise SlaveError(f"{self.name}: reset is not available in-process", self.name)

    def get_state(self):
        return self._call("getFMUstate", self._slave._get_fmu_state)

    def set_state(self, state) -> None:
        self._call("setFMUstate", lambda: self._slave._set_fmu_state(state))

    def free_state(self, state) -> None:
        pass

    def terminate(self) -> None:
        try:
            self._slave.terminate()
        except Exception:  # the slave may be broken after an error
            pass
        self._cleanup()

    def _cleanup(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)


def _digest(script: Path) -> str:
    """What names the private module: the script and the modules beside it (the slave kit)."""
    digest = hashlib.sha256(script.read_bytes())
    for path in sorted(script.parent.glob("*.py")):
        if path != script:
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]

"""`Train`: the train's kinematics as an FMI 2.0 co-simulation slave (pythonfmu), so that a
fixed-step master of another tool moves the catenary's load slots without scripting.

Never imported by the orchestrator: `build/fmus.py` ships this script in Train.fmu with the slave
kit copied as `ocl_train_kit.py` and `master/kinematics.py` (the orchestrator's own kinematics,
the one implementation) copied as `ocl_train_kinematics.py`, both imported from the files beside
this script under those unique names (FMI_NOTES.md), and `ocl_build.json` (the pantograph count K
and the speed-event slots E fixed at build time, the source hashes).

Variables (docs/fmus.md, Train.fmu):
  parameters  start_x [m] (the leading pantograph at t = 0), start_speed [m/s], time_step [s]
              (the clock's tick: event times are snapped to it, as in the orchestrator),
              n_events, event_j.time [s] / event_j.speed [m/s] / event_j.ramp [s] (j = 1..E),
              pantograph_k.offset [m] (k = 1..K, behind the leading pantograph)
  outputs     pantograph_k.x [m] (position at the current tick), speed [m/s] (the mean speed
              over the next step of time_step: what the catenary's pantograph_k.speed and the
              pantograph's speed take, so that x + speed * h is the next tick's position)

A step must be a whole number of `time_step`s; the clock is counted in ticks from the start.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

KIT = "ocl_train_kit"  # the bundled copy of the slave kit
KINEMATICS = "ocl_train_kinematics"  # the bundled copy of orchestrator/master/kinematics.py
DEFAULT_SLOTS, DEFAULT_EVENTS = 2, 4


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(name + ".py"))
    sys.modules[name] = module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# pythonfmu 0.7.0 runs this file again in this module's namespace for every instance it creates:
# the module keeps the copies it has (see ocl_catenary_slave.py)
if "kit" not in globals():
    kit = _load(KIT)
if "kinematics" not in globals():
    kinematics = _load(KINEMATICS)
Real, Integer = kit.Real, kit.Integer


class Train(kit.Slave):
    author = "ocl-cosim"
    description = ("Train kinematics: positions and speed of K pantographs from the start "
                   "position, their offsets, the start speed and speed events (ramps)")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)
    STATE_ARRAYS = ("_tick", "_x", "_speed")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        K, E = self.n_slots, self.n_event_slots = kit.build_counts(
            self.resources, {"slots": DEFAULT_SLOTS, "events": DEFAULT_EVENTS},
            "pantograph and event counts")
        self._params = {"start_x": 0.0, "start_speed": 0.0, "time_step": 0.001, "n_events": 0}
        for j in range(E):
            self._params.update({f"event_{j + 1}.time": 0.0, f"event_{j + 1}.speed": 0.0,
                                 f"event_{j + 1}.ramp": 0.0})
        for k in range(K):
            self._params[f"pantograph_{k + 1}.offset"] = 0.0
        self._tick = np.zeros(1, dtype=np.int64)
        self._x, self._speed = np.zeros(K), np.zeros(1)
        self._lead = self._speeds = None
        self._key = None
        self._declare()

    def _declare(self):
        self._parameter(Real, "start_x", "Position of the leading pantograph along the line at "
                        "t = 0", unit="m")
        self._parameter(Real, "start_speed", "Train speed at t = 0", unit="m/s", min=0.0)
        self._parameter(Real, "time_step", "The clock's tick: event times and ramps are "
                        "rounded to it; every step is a whole number of ticks", unit="s",
                        min=0.0)
        self._parameter(Integer, "n_events", "Number of speed events in use (event_1 .. "
                        f"event_n, at most {self.n_event_slots})", min=0,
                        max=self.n_event_slots)
        for j in range(1, self.n_event_slots + 1):
            self._parameter(Real, f"event_{j}.time", f"Speed event {j}: time it starts",
                            unit="s", min=0.0)
            self._parameter(Real, f"event_{j}.speed", f"Speed event {j}: the speed reached",
                            unit="m/s", min=0.0)
            self._parameter(Real, f"event_{j}.ramp", f"Speed event {j}: duration of the linear "
                            "ramp to the speed (0: a step change)", unit="s", min=0.0)
        for k in range(1, self.n_slots + 1):
            self._parameter(Real, f"pantograph_{k}.offset", f"Pantograph {k}: distance behind "
                            "the leading pantograph", unit="m")
        for k in range(self.n_slots):
            self._output(f"pantograph_{k + 1}.x", self._x, k, f"Pantograph {k + 1}: position "
                         "along the line at the current time", unit="m")
        self._output("speed", self._speed, 0, "Train speed over the next step of time_step "
                     "(its mean: x + speed * time_step is the next position)", unit="m/s")

    # -- set-up ---------------------------------------------------------------------------------
    def _events(self, dt: float) -> list[tuple[int, int, float]]:
        p = self._params
        n = p["n_events"]
        if not 0 <= n <= self.n_event_slots:
            self._fail(f"n_events: expected 0..{self.n_event_slots} (the event slots of this "
                       f"Train.fmu), got {n!r}")
        events = []
        for j in range(1, n + 1):
            t, v, r = (p[f"event_{j}.{q}"] for q in ("time", "speed", "ramp"))
            for name, value in ((f"event_{j}.time", t), (f"event_{j}.speed", v),
                                (f"event_{j}.ramp", r)):
                if not (math.isfinite(value) and value >= 0.0):
                    self._fail(f"{name}: expected a finite value >= 0, got {value!r}")
            events.append((t, r, v))
        events.sort(key=lambda e: e[0])  # stable, as the orchestrator's schedule
        return [(int(round(t / dt)), int(round(r / dt)), v) for t, r, v in events]

    def _static_start(self):
        self._ensure_setup()
        self._outputs_at(int(self._tick[0]))

    def _ensure_setup(self):
        """The event ticks and offsets for the current parameters (again after a change or a
        state restore)."""
        p = self._params
        key = repr(sorted(p.items()))
        if key != self._key:
            dt = p["time_step"]
            if not (math.isfinite(dt) and dt > 0.0):
                self._fail(f"time_step: expected a step > 0 s, got {dt!r}")
            for name in ("start_x", "start_speed"):
                if not math.isfinite(p[name]):
                    self._fail(f"{name}: expected a finite value, got {p[name]!r}")
            if p["start_speed"] < 0.0:
                self._fail(f"start_speed: expected a speed >= 0 m/s, got {p['start_speed']!r}")
            self._spec = self._events(dt)
            self._offsets = np.array([p[f"pantograph_{k + 1}.offset"]
                                      for k in range(self.n_slots)])
            self._lead = self._speeds = None
            self._key = key

    def _outputs_at(self, tick: int):
        if self._lead is None or tick + 1 >= self._speeds.size:
            n = max(1024, 2 * (tick + 1))  # positions for ticks 0..n, speeds for steps 0..n-1
            p = self._params
            self._lead, self._speeds = kinematics.lead_positions(
                p["start_x"], p["start_speed"], p["time_step"], n, self._spec)
        self._x[:] = self._lead[tick] - self._offsets
        self._speed[0] = self._speeds[tick]

    # -- stepping -------------------------------------------------------------------------------
    def _advance(self, current_time: float, step_size: float) -> bool:
        dt = self._params["time_step"]
        ticks = step_size / dt
        n = int(round(ticks))
        if n < 1 or abs(ticks - n) > 1e-6 * max(1.0, ticks):
            return self._step_failed(current_time, step_size, ValueError(
                f"the step must be a whole number of time_step = {dt:g} s"))
        self._ensure_setup()
        self._tick[0] += n
        self._outputs_at(int(self._tick[0]))
        return True

    # -- state ------------------------------------------------------------------------------------
    def _save_model_state(self) -> dict:
        return {}

    def _restore_model_state(self, state: dict):
        self._key = None  # set up again from the restored parameters at the next step


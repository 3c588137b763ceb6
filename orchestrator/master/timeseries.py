"""What a run records (`observers.Recorder` fills it): per tick the time, and per pantograph its
position, contact force, head and wire height; per support the contact wire's uplift; further
FMU variables by name (`extra`); `info` says how the run was made (master, step, events)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TimeSeries:
    """Recorded every tick: time, positions and forces per pantograph, uplift at supports."""

    time_s: np.ndarray
    x_m: np.ndarray  # (T, P)
    contact_force_N: np.ndarray  # (T, P)
    head_height_m: np.ndarray  # (T, P)
    wire_height_m: np.ndarray  # (T, P)
    support_uplift_m: np.ndarray  # (T, S)
    support_x_m: np.ndarray  # (S,)
    info: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)  # further recorded variables: name -> (T,)

    @classmethod
    def allocate(cls, n_samples: int, n_pantographs: int, support_x_m, time_step_s: float,
                 info: dict) -> "TimeSeries":
        """Zeroed arrays for a run of n_samples (start included), time = index * step."""
        T, P = n_samples, n_pantographs
        support_x_m = np.asarray(support_x_m, float)
        return cls(time_s=np.arange(T) * time_step_s, x_m=np.zeros((T, P)),
                   contact_force_N=np.zeros((T, P)), head_height_m=np.zeros((T, P)),
                   wire_height_m=np.zeros((T, P)),
                   support_uplift_m=np.zeros((T, support_x_m.size)), support_x_m=support_x_m,
                   info=info)

    def truncated(self, n: int) -> "TimeSeries":
        return TimeSeries(self.time_s[:n], self.x_m[:n], self.contact_force_N[:n],
                          self.head_height_m[:n], self.wire_height_m[:n],
                          self.support_uplift_m[:n], self.support_x_m, dict(self.info),
                          {k: v[:n] for k, v in self.extra.items()})

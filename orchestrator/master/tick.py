"""`Tick`: what the coupled system shows at one tick of the clock, by name (the observers'
read-only view; algorithms return one after each step)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Tick(NamedTuple):
    """(A named tuple: immutable, and one is made every step.)"""

    x_m: np.ndarray  # (P,) pantograph positions
    contact_force_N: np.ndarray  # (P,)
    wire_height_m: np.ndarray  # (P,) the contact wire at each pantograph
    wire_velocity_m_s: np.ndarray  # (P,)
    head_height_m: np.ndarray  # (P,)
    support_uplift_m: np.ndarray  # (S,) the contact wire at the supports, from its static height

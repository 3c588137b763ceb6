"""EN 50367 evaluation of a recorded run: statistics per pantograph over the evaluation spans.

`evaluate(ts, spans, cutoff_hz, speed_m_s)` -> dict per pantograph with the quantity names of
shared/reference/en50318_2002.toml (mean, std, statistical_max/min, actual_max/min,
max_uplift_at_support_mm, contact_loss_percent), the section used, v/c and the std in each
evaluated span (`span_std`: the span-to-span scatter).
"""

from __future__ import annotations

import numpy as np

from .metrics import (contact_force_statistics, dimensionless_speed,
                      max_uplift_at_supports, span_stds)


def evaluation_section(support_x_m, spans: tuple[int, int]) -> tuple[float, float]:
    """[start of the first, end of the last] evaluation span (spans counted from 1)."""
    xs = list(support_x_m)
    first, last = spans
    if not 1 <= first <= last <= len(xs) - 1:
        raise ValueError(f"evaluation.spans: expected spans between 1 and {len(xs) - 1}, got "
                         f"{list(spans)}")
    return float(xs[first - 1]), float(xs[last])


def evaluate(ts, spans: tuple[int, int], cutoff_hz: float, speed_m_s: float) -> list[dict]:
    """`speed_m_s` is the scenario's speed; with speed events each pantograph's v/c is taken at
    its mean speed through the section (`section_speed_km_h`)."""
    section = evaluation_section(ts.support_x_m, spans)
    info = ts.info.get("catenary", {})

    def v_over_c(v):
        if "contact_wire_tension_N" in info:
            return float(dimensionless_speed(v, info["contact_wire_tension_N"],
                                             info["contact_wire_mass_kg_per_m"]))
        if "wave_speed_m_s" in ts.info:
            return v / ts.info["wave_speed_m_s"]
        return float("nan")

    out = []
    for k in range(ts.x_m.shape[1]):
        stats = contact_force_statistics(ts.time_s, ts.x_m[:, k], ts.contact_force_N[:, k],
                                         section, cutoff_hz=cutoff_hz)
        # uplift at the steady arms while this pantograph is inside the section
        inside = (ts.x_m[:, k] >= section[0]) & (ts.x_m[:, k] <= section[1])
        up = max_uplift_at_supports(ts.support_uplift_m[inside],
                                    np.zeros(ts.support_x_m.size), ts.support_x_m, section)
        d = stats.as_dict()
        d["max_uplift_at_support_mm"] = float(up.max_uplift_mm)
        d["section_m"] = list(section)
        d["spans"] = list(spans)
        edges = [float(x) for x in ts.support_x_m[spans[0] - 1:spans[1] + 1]]
        d["span_std"] = span_stds(ts.time_s, ts.x_m[:, k], ts.contact_force_N[:, k], edges,
                                  cutoff_hz=cutoff_hz)
        v = speed_m_s
        if ts.info.get("events") and np.count_nonzero(inside) > 1:
            t_in, x_in = ts.time_s[inside], ts.x_m[inside, k]
            v = float((x_in[-1] - x_in[0]) / (t_in[-1] - t_in[0]))
        d["section_speed_km_h"] = v * 3.6
        d["v_over_c"] = v_over_c(v)
        out.append(d)
    return out

"""PNG plots of a run: contact force against distance (raw and 0-20 Hz), the evaluation section
shaded; head and wire height; uplift at the supports.

`draw_plots(ts, plots, out)` draws a list of plot specifications ({"kind": "contact_force" |
"heights", "file", "title", and for the contact force "section_m" and "cutoff_hz"}) from a time
series (master/timeseries.py's fields: time_s, x_m, contact_force_N, head_height_m,
wire_height_m, support_uplift_m, support_x_m and info["events"])."""

from __future__ import annotations

import io
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .metrics import lowpass_zero_phase


def draw_plots(ts, plots: list[dict], out: Path) -> list[str]:
    """Draws each plot of `plots` into `out`; the files written, in order."""
    written = []
    for p in plots:
        if p["kind"] == "contact_force":
            plot_contact_force(ts, p["section_m"], p["title"], out / p["file"], p["cutoff_hz"])
        elif p["kind"] == "heights":
            plot_heights(ts, p["title"], out / p["file"])
        else:
            raise ValueError(f"unknown plot kind {p['kind']!r}")
        written.append(p["file"])
    return written


def warm() -> None:
    """matplotlib imported and both plots drawn once into memory from a small made-up run (the
    first drawing of each plot cost 0.2-0.4 s more than the next: fonts, text layout, the
    filter): what the plot helper does while the run steps."""
    n, supports = 400, np.array([0.0, 60.0, 120.0])
    t = np.arange(n) * 1e-3
    x = (30.0 + 80.0 * t)[:, None]
    wave = np.sin(40.0 * t)[:, None]
    ts = SimpleNamespace(time_s=t, x_m=x, contact_force_N=120.0 + 30.0 * wave,
                         head_height_m=5.3 + 0.01 * wave, wire_height_m=5.3 + 0.01 * wave,
                         support_uplift_m=1e-3 * np.repeat(wave, supports.size, axis=1),
                         support_x_m=supports,
                         info={"events": [{"time_s": 0.2, "speed_km_h": 250.0}]})
    plot_contact_force(ts, (30.0, 60.0), "warm", io.BytesIO())
    plot_heights(ts, "warm", io.BytesIO())


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


# Fixed margins in inches instead of a layout engine: constrained layout measured every text's
# extent and cost half of a plot's time (heights.png 0.75 -> 0.4 s), for the same labels every run.
MARGINS_IN = {"left": 0.85, "right": 0.15, "top": 0.4, "bottom": 0.55}
GAP_IN = 0.75  # between stacked axes: room for the upper one's x label


def _figure(plt, rows: int, width_in: float, height_in: float):
    fig, axes = plt.subplots(rows, 1, figsize=(width_in, height_in))
    m = MARGINS_IN
    axes_h = (height_in - m["top"] - m["bottom"] - (rows - 1) * GAP_IN) / rows
    fig.subplots_adjust(left=m["left"] / width_in, right=1 - m["right"] / width_in,
                        bottom=m["bottom"] / height_in, top=1 - m["top"] / height_in,
                        hspace=GAP_IN / axes_h)
    return fig, axes


def _event_marks(ax, ts) -> None:
    """Vertical marks where the scenario's events act, at the leading pantograph's position."""
    for e in ts.info.get("events", []):
        if not e.get("in_run", True):
            continue
        i = min(int(round(e["time_s"] / (ts.time_s[1] - ts.time_s[0]))), ts.time_s.size - 1)
        what = (f"{e['speed_km_h']:g} km/h" if "speed_km_h" in e
                else f"uplift {e['uplift_change_N']:+g} N")
        ax.axvline(ts.x_m[i, 0], color="tab:red", lw=0.8, ls=":")
        ax.annotate(f"event: {what}", (ts.x_m[i, 0], 1.0), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=7, color="tab:red")


def plot_contact_force(ts, section_m, title: str, path, cutoff_hz: float = 20.0) -> None:
    plt = _pyplot()
    fs = 1.0 / (ts.time_s[1] - ts.time_s[0])
    fig, ax = _figure(plt, 1, 10, 4.2)
    for k in range(ts.x_m.shape[1]):
        raw = ts.contact_force_N[:, k]
        filt = lowpass_zero_phase(raw, fs, cutoff_hz)
        label = f"pantograph {k + 1}" if ts.x_m.shape[1] > 1 else ""
        ax.plot(ts.x_m[:, k], raw, lw=0.6, alpha=0.45, label=f"{label} raw".strip())
        ax.plot(ts.x_m[:, k], filt, lw=1.3, label=f"{label} 0-{cutoff_hz:g} Hz".strip())
    ax.axvspan(*section_m, color="0.9", zorder=0, label="evaluation section")
    for xs in ts.support_x_m:
        ax.axvline(xs, color="0.75", lw=0.6, zorder=0)
    _event_marks(ax, ts)
    ax.set_xlabel("position of the pantograph along the line [m] (grey lines: supports)")
    ax.set_ylabel("contact force [N]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.25)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_heights(ts, title: str, path) -> None:
    plt = _pyplot()
    fig, (a1, a2) = _figure(plt, 2, 10, 6)
    for k in range(ts.x_m.shape[1]):
        a1.plot(ts.x_m[:, k], ts.wire_height_m[:, k], lw=1.0, label=f"wire at pantograph {k + 1}")
        a1.plot(ts.x_m[:, k], ts.head_height_m[:, k], lw=0.8, ls="--",
                label=f"head of pantograph {k + 1}")
    lo, hi = float(ts.x_m.min()), float(ts.x_m.max())
    for xs in ts.support_x_m:
        if lo <= xs <= hi:
            a1.axvline(xs, color="0.75", lw=0.6, zorder=0)
    a1.set_xlim(lo, hi)
    _event_marks(a1, ts)
    a1.set_xlabel("position of each pantograph along the line [m] (grey lines: supports)")
    a1.set_ylabel("height above rail [m]")
    a1.set_title(title)
    a1.legend(fontsize=8)
    a1.grid(alpha=0.25)
    x_lead = ts.x_m[:, 0]
    for j in range(ts.support_uplift_m.shape[1]):
        a2.plot(x_lead, 1e3 * ts.support_uplift_m[:, j], lw=0.7,
                label=f"support {j + 1} (x = {ts.support_x_m[j]:g} m)")
    _event_marks(a2, ts)
    a2.set_xlabel("position of the leading pantograph along the line [m]")
    a2.set_ylabel("uplift at the supports [mm]")
    a2.legend(fontsize=7, ncol=max(1, ts.support_uplift_m.shape[1] // 8), loc="upper left")
    a2.grid(alpha=0.25)
    fig.savefig(path, dpi=120)
    plt.close(fig)

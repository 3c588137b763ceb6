"""PNG plots of a run: contact force against distance (raw and 0-20 Hz), the evaluation section
shaded; head and wire height; uplift at the supports."""

from __future__ import annotations

from .metrics import lowpass_zero_phase


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_contact_force(ts, section_m, title: str, path, cutoff_hz: float = 20.0) -> None:
    plt = _pyplot()
    fs = 1.0 / (ts.time_s[1] - ts.time_s[0])
    fig, ax = plt.subplots(figsize=(10, 4.2), constrained_layout=True)
    for k in range(ts.x_m.shape[1]):
        raw = ts.contact_force_N[:, k]
        filt = lowpass_zero_phase(raw, fs, cutoff_hz)
        label = f"pantograph {k + 1}" if ts.x_m.shape[1] > 1 else ""
        ax.plot(ts.x_m[:, k], raw, lw=0.6, alpha=0.45, label=f"{label} raw".strip())
        ax.plot(ts.x_m[:, k], filt, lw=1.3, label=f"{label} 0-{cutoff_hz:g} Hz".strip())
    ax.axvspan(*section_m, color="0.9", zorder=0, label="evaluation section")
    for xs in ts.support_x_m:
        ax.axvline(xs, color="0.75", lw=0.6, zorder=0)
    ax.set_xlabel("position of the pantograph along the line [m] (grey lines: supports)")
    ax.set_ylabel("contact force [N]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.25)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_heights(ts, title: str, path) -> None:
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), constrained_layout=True)
    for k in range(ts.x_m.shape[1]):
        a1.plot(ts.x_m[:, k], ts.wire_height_m[:, k], lw=1.0, label=f"wire at pantograph {k + 1}")
        a1.plot(ts.x_m[:, k], ts.head_height_m[:, k], lw=0.8, ls="--",
                label=f"head of pantograph {k + 1}")
    a1.set_ylabel("height above rail [m]")
    a1.set_title(title)
    a1.legend(fontsize=8)
    a1.grid(alpha=0.25)
    x_lead = ts.x_m[:, 0]
    a2.plot(x_lead, 1e3 * ts.support_uplift_m, lw=0.7)
    a2.set_xlabel("position of the leading pantograph [m]")
    a2.set_ylabel("uplift at the supports [mm]")
    a2.grid(alpha=0.25)
    fig.savefig(path, dpi=120)
    plt.close(fig)

"""Figures in the style of the paper's Figs. 4-14 (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PHASE_COLOURS = {1: "#e8f0fe", 2: "#e6f4ea", 3: "#fef7e0", 5: "#fce8e6"}


def figure_data(cols: dict[str, np.ndarray], force_setpoint: float) -> dict[str, np.ndarray]:
    """The series a trial figure shows (time from the first row) [s, m, N, N/m]."""
    t = cols["timestamp"] - cols["timestamp"][0]
    return {"t": t, "s": cols["s"], "x_d": cols["x_d"], "x": cols["x"], "x_fd": cols["x_fd"],
            "F": cols["F"], "F_d": np.full_like(t, force_setpoint), "k_hat": cols["k_hat"],
            "b_hat": cols["b_hat"], "phase": cols["phase"], "in_contact": cols["in_contact"]}


def plot_trial(cols: dict[str, np.ndarray], force_setpoint: float, path: str | Path,
               title: str = "") -> dict[str, np.ndarray]:
    """Write position / force / estimate against time to ``path`` (PNG); returns the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = figure_data(cols, force_setpoint)
    t = d["t"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    # shade phases
    ph = d["phase"]
    edges = np.flatnonzero(np.diff(ph)) + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, ph.size - 1]
    for ax in axes:
        for a, b in zip(starts, ends):
            ax.axvspan(t[a], t[b], color=PHASE_COLOURS.get(int(ph[a]), "white"), lw=0)
    contact = d["in_contact"] > 0.5
    first = np.flatnonzero(contact)
    losses = np.flatnonzero(contact[:-1] & ~contact[1:]) + 1
    ax = axes[0]
    surface = d["s"] - d["x"]
    surf = surface[np.isfinite(surface)]
    s0 = float(surf[0]) if surf.size else 0.0
    ax.plot(t, (d["s"] - s0) * 1e3, label="x (TCP, from detected surface)")
    free = ph == 1
    ax.plot(t[free], (d["x_d"][free] - s0) * 1e3, "--", label="x_d (approach reference)")
    hold = ph == 2
    ax.plot(t[hold], d["x_fd"][hold] * 1e3, ":", label="x_fd = F_d / k_hat")
    ax.set_ylabel("position along axis [mm]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    ax.plot(t, d["F"], label="F (measured)")
    ax.plot(t, d["F_d"], "--", label="F_d")
    ax.set_ylabel("contact force [N]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[2]
    ax.plot(t[hold], d["k_hat"][hold], label="k_hat [N/m]")
    ax.set_ylabel("k_hat [N/m]")
    ax2 = ax.twinx()
    ax2.plot(t[hold], d["b_hat"][hold], color="tab:orange", label="b_hat [N s/m]")
    ax2.set_ylabel("b_hat [N s/m]")
    ax.set_xlabel("time [s]")
    for ax in axes:
        if first.size:
            ax.axvline(t[first[0]], color="k", lw=0.8, ls="--")
        for i in losses:
            ax.axvline(t[i], color="r", lw=0.8, ls=":")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return d

"""Figures in the style of the paper's Figs. 4-14 (matplotlib, headless).

:func:`figure_data` computes every series and marker a trial figure shows (pure numpy, for
tests); :func:`trial_figure` draws them and :func:`plot_trial` writes the PNG: position (TCP,
approach reference x_d, force set point x_fd, all relative to the detected surface), force
with F_d and the +/-5 % settling band, the estimates k_hat / b_hat; phases shaded with a
legend, first contact and contact losses marked; titled with the config name, start time and
trial id of the trial.json (:func:`figure_title`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from semiactive.core.pipeline import HOLDING, PHASE_APPROACH, PHASE_NAMES
from semiactive.trial.metrics import BAND

#: the trial.csv columns a trial figure reads
FIGURE_COLUMNS = ("timestamp", "phase", "in_contact", "s", "x", "x_d", "x_fd", "F", "F_d",
                  "k_hat", "b_hat")
#: background of each phase (pipeline.PHASE_NAMES); light, but each one visibly off white
PHASE_COLOURS = {0: "#e0d4f5", 1: "#cfe0fc", 2: "#cdebd6", 3: "#fde4a8", 4: "#d2d5da",
                 5: "#f7c3bd", 6: "#c9ece9"}


def figure_data(cols: dict[str, np.ndarray], force_setpoint: float) -> dict[str, np.ndarray]:
    """The series of a trial figure [s, mm, N, N/m, N s/m] and its markers.

    t: time from the first row; pos_mm: TCP travel relative to the detected surface
    (penetration x, also before contact); x_d_mm: the free-motion reference where position
    control is active (NaN elsewhere); x_fd_mm: the force set point position during the hold
    (NaN elsewhere); F, F_d, band_lo/band_hi (+/-5 % of F_d); k_hat, b_hat during the hold;
    phase, in_contact; first_contact_t (0 or 1 element), loss_t (contact losses in the hold),
    phase_spans (rows ``[phase, t_start, t_end]``, contiguous, the last one
    a cycle past the last row); surface_s: the detected surface travel [m]
    (NaN if none). Also the raw columns s, x, x_d, x_fd.
    """
    t = cols["timestamp"] - cols["timestamp"][0] if cols["timestamp"].size else cols["timestamp"]
    ph = cols["phase"]
    contact = cols["in_contact"] > 0.5
    surf = cols["s"] - cols["x"]
    surf = surf[np.isfinite(surf)]
    s0 = float(surf[0]) if surf.size else np.nan
    ref0 = s0 if np.isfinite(s0) else 0.0
    hold = np.isin(ph, HOLDING)  # the hold, and a slide's force-controlled phase
    free = (ph == PHASE_APPROACH) | (hold & ~contact)
    nan = np.full_like(t, np.nan)
    first = np.flatnonzero(contact & hold)
    first_t = t[first[:1]]
    hc = contact & hold
    loss_i = np.flatnonzero(hc[:-1] & ~contact[1:] & hold[1:]) + 1
    edges = np.flatnonzero(np.diff(ph)) + 1
    starts = np.r_[0, edges] if ph.size else np.array([], dtype=int)
    # a phase lasts until the next one starts; the last one a cycle beyond the last row, so a
    # phase of one row (a stop, "done") still shows
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    ends_t = np.r_[t[edges], t[-1] + dt] if ph.size else np.array([])
    spans = np.array([[ph[a], t[a], e] for a, e in zip(starts, ends_t)]).reshape(-1, 3)
    fd = np.full_like(t, force_setpoint)
    return {"t": t, "s": cols["s"], "x": cols["x"], "x_d": cols["x_d"], "x_fd": cols["x_fd"],
            "pos_mm": (cols["s"] - ref0) * 1e3,
            "x_d_mm": np.where(free, (cols["x_d"] - ref0) * 1e3, nan),
            "x_fd_mm": np.where(hold, cols["x_fd"] * 1e3, nan),
            "F": cols["F"], "F_d": fd, "band_lo": fd * (1 - BAND), "band_hi": fd * (1 + BAND),
            "k_hat": np.where(hold, cols["k_hat"], nan),
            "b_hat": np.where(hold, cols["b_hat"], nan),
            "phase": ph, "in_contact": cols["in_contact"], "first_contact_t": first_t,
            "loss_t": t[loss_i], "phase_spans": spans, "surface_s": np.array(s0)}


def figure_title(meta: dict | None, detail: str = "") -> str:
    """The title of a trial figure: ``config name - start date and time - trial id`` from the
    trial's ``trial.json`` (keys ``config_name``, ``started_at`` (ISO 8601), ``trial_id``;
    each one that is absent or unusable is left out), then ``detail`` on a second line. Only
    ``detail`` when ``meta`` gives nothing."""
    meta = meta if isinstance(meta, dict) else {}
    parts = []
    name = meta.get("config_name")
    if isinstance(name, str) and name:
        parts.append(name)
    started = meta.get("started_at")
    if isinstance(started, str) and started:
        parts.append(_when(started))
    tid = meta.get("trial_id")
    if isinstance(tid, (str, int)) and not isinstance(tid, bool) and str(tid):
        parts.append(f"trial {tid}")
    head = " \u00b7 ".join(parts)
    return "\n".join(x for x in (head, detail) if x)


def _when(iso: str) -> str:
    """An ISO 8601 time as ``YYYY-MM-DD HH:MM:SS ZONE`` (the text itself if it does not parse)."""
    from datetime import datetime

    try:
        dt = datetime.fromisoformat(iso.strip().replace("Z", "+00:00"))
    except ValueError:
        return iso[:40]
    zone = dt.tzname() or "local time"
    return f"{dt:%Y-%m-%d %H:%M:%S} {zone}"


def _finite(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).any())


def trial_figure(cols: dict[str, np.ndarray], force_setpoint: float, title: str = "",
                 meta: dict | None = None):
    """The trial figure (a matplotlib Figure) and its data (:func:`figure_data`).

    Panels: position, force and -- only when the trial produced estimates -- k_hat / b_hat.
    Only what happened is drawn: the surface-relative position, x_fd and the first-contact
    marker only after a surface was detected, a series only where it has values, a phase in
    the legend only if the trial went through it. Title: :func:`figure_title` of ``meta``
    (the trial.json) with ``title`` as detail."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    d = figure_data(cols, force_setpoint)
    t = d["t"]
    surface = bool(np.isfinite(d["surface_s"]))
    estimates = _finite(d["k_hat"]) or _finite(d["b_hat"])
    n = 3 if estimates else 2
    fig, axes = plt.subplots(n, 1, figsize=(9, 3 * n), sharex=True, squeeze=False)
    axes = list(axes[:, 0])
    for ax in axes:
        for p, a, b in d["phase_spans"]:
            ax.axvspan(a, b, color=PHASE_COLOURS.get(int(p), "white"), lw=0)
    ax = axes[0]
    ax.plot(t, d["pos_mm"], label="x: TCP from detected surface" if surface
            else "TCP travel from start (no surface detected)")
    if _finite(d["x_d_mm"]):
        ax.plot(t, d["x_d_mm"], "--", label="x_d: approach reference")
    if surface and _finite(d["x_fd_mm"]):
        ax.plot(t, d["x_fd_mm"], ":", lw=1.5, label="x_fd = F_d / k_hat")
    pos = d["pos_mm"][np.isfinite(d["pos_mm"])]
    if pos.size:  # x_fd of an untrusted prior can be far off: keep the TCP in view
        lo, hi = float(pos.min()), float(pos.max())
        pad = 0.1 * max(hi - lo, 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel("position along axis [mm]\n(> 0 into the surface)" if surface
                  else "travel along axis [mm]\n(> 0 toward the surface)")
    ax = axes[1]
    ax.plot(t, d["F"], label="F (measured)")
    ax.plot(t, d["F_d"], "--", color="k", lw=1, label="F_d")
    ax.fill_between(t, d["band_lo"], d["band_hi"], facecolor="0.55", alpha=0.35,
                    edgecolor="0.35", lw=0.5, label="F_d +/- 5 % (settling band)")
    ax.set_ylabel("contact force [N]")
    handles: list = []
    if estimates:
        ax = axes[2]
        if _finite(d["k_hat"]):
            ax.plot(t, d["k_hat"], label="k_hat [N/m]")
        ax.set_ylabel("k_hat [N/m]")
        if _finite(d["b_hat"]):
            ax2 = ax.twinx()
            ax2.plot(t, d["b_hat"], color="tab:orange", label="b_hat [N s/m]")
            ax2.set_ylabel("b_hat [N s/m]")
            handles = ax2.get_legend_handles_labels()[0]
    axes[-1].set_xlabel("time [s]")
    for i, a in enumerate(axes):
        for tf in d["first_contact_t"]:
            a.axvline(tf, color="k", lw=0.8, ls="--", label="first contact" if i == 0 else None)
        for j, tl in enumerate(d["loss_t"]):
            a.axvline(tl, color="r", lw=0.8, ls=":",
                      label="contact loss" if i == 0 and j == 0 else None)
    for a in axes[:-1]:
        a.legend(loc="best", fontsize=8)
    present = sorted({int(p) for p in d["phase_spans"][:, 0]})
    patches = [Patch(facecolor=PHASE_COLOURS.get(p, "white"), edgecolor="0.3", lw=0.8,
                     label=f"phase: {PHASE_NAMES.get(p, str(p))}") for p in present]
    last = axes[-1].get_legend_handles_labels()[0] + handles + patches
    axes[-1].legend(last, [h.get_label() for h in last], loc="best", fontsize=8)
    heading = figure_title(meta, title)
    if heading:
        axes[0].set_title(heading, fontsize=10)
    fig.tight_layout()
    return fig, d


def plot_trial(cols: dict[str, np.ndarray], force_setpoint: float, path: str | Path,
               title: str = "", meta: dict | None = None) -> dict[str, np.ndarray]:
    """Write :func:`trial_figure` to ``path`` (PNG); returns the data (:func:`figure_data`)."""
    import matplotlib.pyplot as plt

    fig, d = trial_figure(cols, force_setpoint, title, meta)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return d

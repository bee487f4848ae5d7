"""Trial metrics from a recorded trace (``docs/interfaces.md``, ``summary.json``).

Pure: takes column arrays (as :func:`semiactive.trial.recorder.read_csv` returns), returns numbers.
The impact metrics refer to the contact phase (phase 2): the hold that starts at first
contact (in a slide trial, the settle before the slide). The ``slide_*`` metrics refer to the
slide phase (phase 6) and are None without one.
"""

from __future__ import annotations

import math

import numpy as np

from semiactive.core.pipeline import PHASE_CONTACT, PHASE_SLIDE, PHASE_STOPPED

BAND = 0.05  # settling band: +/-5 % of F_d
#: the trial.csv columns :func:`trial_metrics` reads
METRIC_COLUMNS = ("timestamp", "F", "phase", "in_contact", "k_hat", "b_hat", "path_s",
                  "path_err")
#: the slide metrics (None without a slide phase)
SLIDE_METRICS = ("slide_time_s", "slide_length_m", "slide_force_rms_err_N",
                 "slide_force_max_err_N", "slide_contact_losses", "slide_path_rms_err_m",
                 "slide_path_max_err_m")


def percentiles(values, qs=(50, 99)) -> list[float | None]:
    """Percentiles of ``values`` (None when empty)."""
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return [None for _ in qs]
    return [float(np.percentile(arr, q)) for q in qs]


def settling_time(t: np.ndarray, force: np.ndarray, force_setpoint: float) -> float | None:
    """Time [s] from ``t[0]`` until the force last re-enters the +/-5 % band for good
    (None if it is outside the band at the end)."""
    outside = np.abs(force - force_setpoint) > BAND * force_setpoint
    if outside[-1]:
        return None
    last_out = np.nonzero(outside)[0]
    if last_out.size == 0:
        return 0.0
    return float(t[last_out[-1] + 1] - t[0])


def trial_metrics(cols: dict[str, np.ndarray], force_setpoint: float) -> dict:
    """contact_time_s, peak_force_N, overshoot_pct, settling_time_s, contact_losses,
    final_force_N, force_ripple_N (peak to peak in the last second of the hold), k_e_estimate,
    b_e_estimate, samples; and the :data:`SLIDE_METRICS`: duration, path length covered,
    normal-force error RMS and max against F_d [N], contact losses, and the path error RMS and
    max [m], over the slide phase."""
    t = cols["timestamp"]
    force = cols["F"]
    phase = cols["phase"]
    contact = cols["in_contact"] > 0.5
    out: dict = {"contact_time_s": None, "peak_force_N": None, "overshoot_pct": None,
                 "settling_time_s": None, "contact_losses": 0, "final_force_N": None,
                 "force_ripple_N": None,
                 "k_e_estimate": None, "b_e_estimate": None, "samples": int(t.size)}
    out.update(slide_metrics(cols, force_setpoint))
    hold = phase == PHASE_CONTACT
    if not hold.any():
        return out
    i0 = int(np.argmax(hold))
    t_c = float(t[i0])
    out["contact_time_s"] = t_c - float(t[0])
    idx = np.nonzero(hold)[0]
    f = force[idx]
    th = t[idx]
    peak = float(np.nanmax(f))
    # the row a stop is recorded on counts: a force spike that stopped the trial is the peak
    stop_f = force[(phase == PHASE_STOPPED) & np.isfinite(force)]
    if stop_f.size:
        peak = max(peak, float(stop_f.max()))
    out["peak_force_N"] = peak
    out["overshoot_pct"] = max(0.0, (peak - force_setpoint) / force_setpoint * 100.0)
    out["settling_time_s"] = settling_time(th, f, force_setpoint)
    c = contact[idx]
    out["contact_losses"] = int(np.sum(c[:-1] & ~c[1:]))
    last = th >= th[-1] - 0.5
    out["final_force_N"] = float(np.nanmean(f[last]))
    last_s = th >= th[-1] - 1.0
    out["force_ripple_N"] = float(np.nanmax(f[last_s]) - np.nanmin(f[last_s]))
    k = cols["k_hat"][idx]
    b = cols["b_hat"][idx]
    out["k_e_estimate"] = float(k[-1]) if math.isfinite(k[-1]) else None
    out["b_e_estimate"] = float(b[-1]) if math.isfinite(b[-1]) else None
    return out


def slide_metrics(cols: dict[str, np.ndarray], force_setpoint: float) -> dict:
    """The :data:`SLIDE_METRICS` of the slide phase (all None without one; the path columns
    absent: None)."""
    out: dict = dict.fromkeys(SLIDE_METRICS)
    slide = cols["phase"] == PHASE_SLIDE
    if not slide.any() or "path_err" not in cols:
        return out
    t = cols["timestamp"][slide]
    err = cols["F"][slide] - force_setpoint
    c = cols["in_contact"][slide] > 0.5
    path = cols["path_err"][slide]
    out["slide_time_s"] = float(t[-1] - t[0])
    out["slide_length_m"] = float(np.nanmax(cols["path_s"][slide]))
    out["slide_force_rms_err_N"] = float(np.sqrt(np.nanmean(err * err)))
    out["slide_force_max_err_N"] = float(np.nanmax(np.abs(err)))
    out["slide_contact_losses"] = int(np.sum(c[:-1] & ~c[1:]))
    out["slide_path_rms_err_m"] = float(np.sqrt(np.nanmean(path * path)))
    out["slide_path_max_err_m"] = float(np.nanmax(path))
    return out

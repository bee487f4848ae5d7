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


#: the window [s] at the end of the hold whose force gives ``final_force_N``
FINAL_WINDOW = 0.5
#: the window [s] at the end of the hold for the ripple and the late figures of ``check``
LATE_WINDOW = 1.0


def hold_metrics(t: np.ndarray, force: np.ndarray, phase: np.ndarray, in_contact: np.ndarray,
                 force_setpoint: float, t_origin: float) -> dict[str, np.ndarray]:
    """The impact and hold figures of one trial's rows (1-D columns) or of many trials
    sampled at the same instants (``t`` (T,), the others (T, N); a trial's rows after it
    ended carry any phase but 2 and 5). The hold is the contact phase (phase 2).

    Per trial: has_hold; contact_time_s (first hold row, from ``t_origin`` [s]);
    peak_force_N (the hold's, and a stop row's: a force spike that stopped the trial is the
    peak; -inf without a hold); overshoot_pct (over F_d, >= 0; inf without a hold);
    settling_time_s (from first contact until the force last re-entered the +/-5 % band for
    good; inf when outside at the end); contact_losses (in contact on one hold row, not on the
    next); final_force_N (mean over the last :data:`FINAL_WINDOW` s of the hold);
    ripple_N (peak to peak over its last :data:`LATE_WINDOW` s); late_losses and late_outside
    (contact losses in that window; the force outside the band in it); hold_s (first to last
    hold row [s])."""
    one = force.ndim == 1
    F = force[:, None] if one else force
    ph = phase[:, None] if one else phase
    c = (in_contact[:, None] if one else in_contact) > 0.5
    hold = ph == PHASE_CONTACT
    has = hold.any(axis=0)
    rows = np.arange(t.size)[:, None]
    i0 = np.argmax(hold, axis=0)
    i1 = t.size - 1 - np.argmax(hold[::-1], axis=0)
    t_c, t_end = t[i0], t[i1]
    finite = np.isfinite(F)
    peak = np.max(np.where(hold & finite, F, -np.inf), axis=0)
    stop_rows = (ph == PHASE_STOPPED) & finite
    peak = np.where(has, np.maximum(peak, np.max(np.where(stop_rows, F, -np.inf), axis=0)),
                    -np.inf)
    with np.errstate(invalid="ignore"):
        outside = np.abs(F - force_setpoint) > BAND * force_setpoint
    out_hold = hold & outside
    last_out = np.max(np.where(out_hold, rows, -1), axis=0)
    after = t[np.minimum(last_out + 1, t.size - 1)]
    settle = np.where(last_out < 0, 0.0, after - t_c)
    settle = np.where(out_hold[i1, np.arange(F.shape[1])] | ~has, np.inf, settle)
    drop = hold[:-1] & hold[1:] & c[:-1] & ~c[1:]
    final = hold & (t[:, None] >= t_end - FINAL_WINDOW) & finite
    late = hold & (t[:, None] >= t_end - LATE_WINDOW)
    late_f = late & finite
    with np.errstate(invalid="ignore", divide="ignore"):
        final_force = np.where(final, F, 0.0).sum(axis=0) / final.sum(axis=0)
    out = {"has_hold": has, "contact_time_s": np.where(has, t_c - t_origin, np.nan),
           "peak_force_N": peak,
           "overshoot_pct": np.where(has, np.maximum(0.0, (peak - force_setpoint)
                                                     / force_setpoint * 100.0), np.inf),
           "settling_time_s": settle, "contact_losses": drop.sum(axis=0),
           "final_force_N": np.where(has, final_force, np.nan),
           "ripple_N": np.where(has, np.max(np.where(late_f, F, -np.inf), axis=0)
                                - np.min(np.where(late_f, F, np.inf), axis=0), np.nan),
           "late_losses": (drop & late[1:]).sum(axis=0),
           "late_outside": (late & outside).any(axis=0),
           "hold_s": np.where(has, t_end - t_c, 0.0)}
    return {k: v[0] for k, v in out.items()} if one else out


def trial_metrics(cols: dict[str, np.ndarray], force_setpoint: float) -> dict:
    """contact_time_s, peak_force_N, overshoot_pct, settling_time_s, contact_losses,
    final_force_N, force_ripple_N (peak to peak in the last second of the hold), k_e_estimate,
    b_e_estimate, samples; and the :data:`SLIDE_METRICS`: duration, path length covered,
    normal-force error RMS and max against F_d [N], contact losses, and the path error RMS and
    max [m], over the slide phase. The hold figures are :func:`hold_metrics`'."""
    t = cols["timestamp"]
    out: dict = {"contact_time_s": None, "peak_force_N": None, "overshoot_pct": None,
                 "settling_time_s": None, "contact_losses": 0, "final_force_N": None,
                 "force_ripple_N": None,
                 "k_e_estimate": None, "b_e_estimate": None, "samples": int(t.size)}
    out.update(slide_metrics(cols, force_setpoint))
    hold = cols["phase"] == PHASE_CONTACT
    if not hold.any():
        return out
    h = hold_metrics(t, cols["F"], cols["phase"], cols["in_contact"], force_setpoint,
                     float(t[0]))
    out["contact_time_s"] = float(h["contact_time_s"])
    out["peak_force_N"] = float(h["peak_force_N"])
    out["overshoot_pct"] = float(h["overshoot_pct"])
    st = float(h["settling_time_s"])
    out["settling_time_s"] = st if math.isfinite(st) else None
    out["contact_losses"] = int(h["contact_losses"])
    out["final_force_N"] = float(h["final_force_N"])
    out["force_ripple_N"] = float(h["ripple_N"])
    idx = np.nonzero(hold)[0]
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

"""The linear part of ``semiactive check`` for ``controller.law: scheduled`` (pure).

Over the declared ``trial.stiffness_range`` (:data:`POINTS` log-spaced surfaces), the
sampled admittance loop (:func:`semiactive.core.loop_model.admittance_matrix`, the
configured loop delay) at the damping and force gain the schedule gives for an estimate of
the stiffness that is right, ``1 + learning.schedule_rel`` times too low or
``1 / (1 - learning.schedule_rel)`` times too high (the worst the schedule accepts, at 95 %),
and at the safe damping of the first cycles
(:attr:`~semiactive.core.schedule.DampingSchedule.b_safe`); and the approach speed the
stiff end allows (:func:`semiactive.core.schedule.max_approach_speed`, at the overshoot
``trial.max_overshoot_pct`` with the delay margin ``check`` covers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiactive.core.loop_model import admittance_matrix, loop_delay_cycles, spectral_radius
from semiactive.core.schedule import (
    DampingSchedule,
    max_approach_speed,
    schedule_damping,
    schedule_kp2,
)

POINTS = 12


@dataclass(frozen=True)
class ScheduleAnalysis:
    """stiffness: the surfaces [N/m]; radius: the spectral radius at each with k_hat right,
    low, high, and at the safe damping (4 rows); v_max: the approach speed the stiff end
    allows [m/s]; v_max_margin: the same with the delay margin; and the configured speed."""

    stiffness: np.ndarray
    radius: np.ndarray
    delay: float
    v_max: float
    v_max_margin: float
    approach_speed: float
    schedule: DampingSchedule

    @property
    def radius_setpoint(self) -> float:
        return float(self.radius[:3].max())

    @property
    def radius_impact(self) -> float:
        return float(self.radius[3].max())

    @property
    def stable(self) -> bool:
        return bool(self.radius.max() < 1.0)

    @property
    def verdict(self) -> str:
        return "stable" if self.stable else "unstable"


def analyse_schedule(cfg) -> ScheduleAnalysis:
    """The analysis of the module docstring for ``cfg`` (``controller.law: scheduled``)."""
    c, tc = cfg.controller, cfg.trial
    lo, hi = tc.stiffness_range
    sch = DampingSchedule.from_config(cfg, lo, hi)
    ks = np.geomspace(lo, hi, POINTS)
    period, delay = 1.0 / tc.rate_hz, loop_delay_cycles(cfg)
    rel = cfg.learning.schedule_rel
    rows = []
    for k_hat_factor in (1.0, 1.0 / (1.0 + rel), 1.0 / max(1.0 - rel, 0.05)):
        rows.append([spectral_radius(admittance_matrix(
            c.mass, schedule_kp2.scalar(k * k_hat_factor, c.kp2, sch.k_ref),
            schedule_damping.scalar(k * k_hat_factor, sch), k, 0.0, period, delay, "command",
            c.integrator)) for k in ks])
    rows.append([spectral_radius(admittance_matrix(c.mass, c.kp2, sch.b_safe, k, 0.0, period,
                                                   delay, "command", c.integrator))
                 for k in ks])
    margin = cfg.safety.check_delay_ticks * cfg.robot_period()
    return ScheduleAnalysis(ks, np.array(rows), delay,
                            max_approach_speed(cfg, sch, tc.max_overshoot_pct),
                            max_approach_speed(cfg, sch, tc.max_overshoot_pct, margin),
                            tc.approach_speed, sch)


def format_schedule(a: ScheduleAnalysis, cfg) -> str:
    """The report lines of ``semiactive check`` for a scheduled law."""
    c, tc = cfg.controller, cfg.trial
    lo, hi = tc.stiffness_range
    sch = a.schedule
    lines = [f"scheduled law: M={c.mass:g} kp2={c.kp2:g} (raised below {sch.k_ref:.4g} N/m) "
             f"lambda={c.lam:g} bv_max={c.bv_max:g} F_d={c.force_setpoint:g} N; declared "
             f"stiffness {lo:g} to {hi:g} N/m; loop delay {a.delay:.2f} cycle(s)",
             "damping the schedule gives (N s/m): "
             + ", ".join(f"{k:.4g} N/m: {schedule_damping.scalar(k, sch):.4g}"
                         for k in a.stiffness[::3]) + f"; before the estimate is usable "
             f"{sch.b_safe:.4g}",
             "discrete-time loop over the range (spectral radius, < 1 is stable): worst "
             f"{a.radius[0].max():.4f} with k_hat right, {a.radius[1].max():.4f} "
             f"{1 + cfg.learning.schedule_rel:g}x low, {a.radius[2].max():.4f} "
             f"{1 / max(1 - cfg.learning.schedule_rel, 0.05):.3g}x high, "
             f"{a.radius[3].max():.4f} at the safe damping",
             f"approach speed the stiff end allows within {tc.max_overshoot_pct:g} % of F_d: "
             f"{a.v_max:.3g} m/s ({a.v_max_margin:.3g} m/s with the delay margin); "
             f"configured {a.approach_speed:g} m/s",
             f"linear verdict: {a.verdict.upper()} over the declared range"]
    return "\n".join(lines)

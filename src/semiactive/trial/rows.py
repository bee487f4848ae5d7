"""One row of ``trial.csv`` per control cycle, the same layout in every world."""

from __future__ import annotations

import math

from semiactive.estimation.estimators import Estimate


class PlaceholderResult:
    """A stand-in for :class:`~semiactive.core.pipeline.CycleResult` in rows written outside
    the pipeline (zeroing, retract after a stop): phase, estimate, commanded speed."""

    def __init__(self, phase: int, est: Estimate, v: float = 0.0, x: float = math.nan) -> None:
        self.phase, self.estimate, self.v_cmd, self.x = phase, est, v, x
        self.f_c = self.bv = self.x_d = 0.0
        self.x_fd = math.nan
        self.in_contact = False
        self.normal = (math.nan, math.nan, math.nan)
        self.path_s = self.path_err = math.nan
        self.kp2_law = self.b_law = math.nan


def trial_row(t, pose, speed, wrench, cmd, s, sdot, force, res, fd, age, step_us,
              state_t: float = math.nan) -> list[float]:
    """The row for one cycle in :data:`semiactive.trial.recorder.COLUMNS` order.

    t [s] from the trial start; pose, speed: TCP as reported (base frame); wrench: the
    bias-free force/torque in the base frame [N, N m]; cmd: the speedL twist actually sent
    (6,) [m/s, rad/s], base frame; s, sdot: travel toward the surface [m, m/s]; force:
    contact force along the axis (a slide: the estimated normal) [N]; res: the cycle's
    result; fd: F_d [N]; age: sample age at the cycle [s]; step_us: pipeline time [us];
    state_t: when the robot state was measured [s, trial time] (its controller timestamp
    mapped onto the host clock). F_t: the force across the normal (friction) [N]."""
    est = res.estimate
    n = res.normal
    fx, fy, fz = wrench[0], wrench[1], wrench[2]
    if math.isfinite(n[0]):
        fn = fx * n[0] + fy * n[1] + fz * n[2]
        f_t = math.sqrt(max(0.0, fx * fx + fy * fy + fz * fz - fn * fn))
    else:
        f_t = math.nan
    return ([t] + list(pose) + list(speed) + list(wrench) + list(cmd)
            + [s, res.x, sdot, force, res.f_c, fd, res.x_d, res.x_fd, res.bv, res.v_cmd,
               est.k, est.b, est.x0, float(res.phase), float(res.in_contact), age, step_us,
               state_t, float(n[0]), float(n[1]), float(n[2]), res.path_s, res.path_err,
               f_t, res.kp2_law, res.b_law])

"""The force sensor is checked, not trusted (issue 13, item 2). Pure: numbers in, a reason out.

Three checks, each declaring a fault only after ``confirm`` consecutive suspicious samples, so
that one noise sample or spike never stops a trial, and ``confirm`` is chosen so that a fault
is named within :data:`REACTION_S` (60 ms) worth of samples:

* **Model residual** (in contact, once the estimate rests on enough samples): the measured
  force minus the learned model's prediction ``k x + b xdot + c``, beyond
  ``max(threshold, MODEL_REL * |prediction|)``. A sensor re-zeroed mid-hold reads the held
  force as zero although nothing moved: a residual of -F_d.
* **Step at rest** (robot still, ``|xdot| < rest_speed``): the force against the median of
  the samples before it. Whatever the contact model, a force does not jump while nothing moves.
* **Robot disagreement** (when a tolerance is given): the sensor's force against the robot's
  own ``actual_TCP_force`` on the contact axis, both from their values at the tare. On a CB3
  that estimate comes from joint currents (about +/-10 N), so the tolerance must be wide; on
  an e-Series it comes from a flange sensor and a few newtons are informative.

The suspicion threshold of the first two is ``max(step_ratio * F_d, noise_k * sigma)``:
``sigma`` the tare's noise [N], ``F_d`` the set point [N].
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from semiactive.config.limits import PROFILE_TCP_TOLERANCE

SENSOR_INVALID = "sensor_invalid"
#: a fault must be named within this much time worth of samples [s]
REACTION_S = 0.06
#: samples of the reference window of the step-at-rest check
REST_WINDOW = 8
#: the learned model's allowed error, as a fraction of its prediction
MODEL_REL = 0.5


def _median(values) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def confirm_samples(sensor_rate_hz: float) -> int:
    """Consecutive suspicious samples that make a fault: half of :data:`REACTION_S` worth
    (at least 2), leaving the other half for transport and the stop itself."""
    return max(2, int(0.5 * REACTION_S * sensor_rate_hz))


@dataclass(frozen=True)
class CheckLimits:
    """step_ratio: smallest unexplained step as a fraction of the set point [-]; noise_k: the
    same in noise sigmas [-]; rest_speed: below this axis speed the robot is still [m/s];
    tcp_tolerance: largest sensor/robot force disagreement [N] (None: not checked);
    confirm: consecutive suspicious samples that make a fault."""

    step_ratio: float = 0.5
    noise_k: float = 6.0
    rest_speed: float = 0.005
    tcp_tolerance: float | None = None
    confirm: int = 3


@dataclass(frozen=True)
class Prediction:
    """The learned contact model ``F = k x + b xdot + c`` [N/m, N s/m, N] (trusted only)."""

    k: float
    b: float
    c: float

    def force(self, x: float, xdot: float) -> float:
        """The predicted contact force [N], never below zero: a surface pushes, it does not
        pull (a tool leaving the surface fast reads 0 N, not ``b xdot`` below it)."""
        return max(0.0, self.k * x + self.b * xdot + self.c)

    @classmethod
    def from_estimate(cls, est, min_samples: int = 20) -> Prediction | None:
        """The model of an :class:`~semiactive.estimation.estimators.Estimate`
        (``F = k (x - x0) + b xdot``) once it rests on ``min_samples`` contact samples, else
        None. Trusted or not: the check allows for a model error of :data:`MODEL_REL` of the
        prediction, far more than an untrusted estimate's (at 0.5 N noise the estimators
        withhold trust at a 95 % half-width of 8-11 %)."""
        if est.samples < min_samples or not est.k > 0.0 \
                or not all(math.isfinite(v) for v in (est.k, est.b)):
            return None
        x0 = est.x0 if math.isfinite(est.x0) else 0.0
        return cls(est.k, est.b, -est.k * x0)


class SensorCheck:
    """Feed every received force sample with the motion at its measurement time.

    force_setpoint [N]; sigma: the tare's contact-axis noise [N]; tcp_offset: the robot's
    ``actual_TCP_force`` on the axis at the tare [N].
    """

    def __init__(self, force_setpoint: float, sigma: float, limits: CheckLimits,
                 tcp_offset: float = 0.0) -> None:
        self.limits = limits
        self.threshold = max(limits.step_ratio * force_setpoint, limits.noise_k * sigma)
        self.tcp_offset = tcp_offset
        self._rest: deque[float] = deque(maxlen=REST_WINDOW)
        self._runs = {"residual": 0, "step": 0, "robot": 0}
        self.reason: str | None = None
        self.detail: str | None = None

    def _count(self, name: str, suspicious: bool, what: str) -> str | None:
        self._runs[name] = self._runs[name] + 1 if suspicious else 0
        if self._runs[name] >= self.limits.confirm and self.reason is None:
            self.reason = SENSOR_INVALID
            self.detail = what
        return self.reason

    def update(self, force: float, x: float, xdot: float, in_contact: bool,
               model: Prediction | None = None, tcp_force: float | None = None) -> str | None:
        """One sample: ``force`` [N] (tared, contact axis), penetration ``x`` [m] (NaN before
        contact), axis speed ``xdot`` [m/s], the contact state, the trusted model or None,
        and the robot's ``actual_TCP_force`` on the axis [N] or None. Returns
        ``"sensor_invalid"`` once a check has failed (and keeps returning it), else None."""
        if self.reason is not None:
            return self.reason
        if not math.isfinite(force):
            return None  # invalid samples are the supervisor's count (safety.invalid_samples)
        thr = self.threshold
        if in_contact and model is not None and math.isfinite(x):
            pred = model.force(x, xdot)
            r = force - pred
            if self._count("residual", abs(r) > max(thr, MODEL_REL * abs(pred)),
                           f"force {force:.3g} N where the learned model predicts "
                           f"{force - r:.3g} N"):
                return self.reason
        else:
            self._runs["residual"] = 0
        if abs(xdot) < self.limits.rest_speed:
            if len(self._rest) >= REST_WINDOW // 2:
                ref = _median(self._rest)  # one spike in the window does not move it
                jump = abs(force - ref) > thr
                if self._count("step", jump, f"force stepped {force - ref:+.3g} N with the "
                               "robot at rest"):
                    return self.reason
                if not jump:
                    self._rest.append(force)
            else:
                self._rest.append(force)
        else:
            self._rest.clear()
            self._runs["step"] = 0
        return self.check_robot(force, tcp_force)

    def check_robot(self, force: float, tcp_force: float | None) -> str | None:
        """The robot disagreement on its own: the sensor's force [N] (the newest valid one,
        contact axis) against the robot's ``actual_TCP_force`` on the axis [N] (None: not
        checked). The trial runs it every cycle, whether or not a new sample came: a sensor
        that stalls or freezes while the robot pushes is caught by the robot's reading."""
        if self.reason is not None:
            return self.reason
        tol = self.limits.tcp_tolerance
        if tol is not None and tcp_force is not None and math.isfinite(tcp_force) \
                and math.isfinite(force):
            robot = tcp_force - self.tcp_offset
            if self._count("robot", abs(force - robot) > tol,
                           f"sensor {force:.3g} N, robot's actual_TCP_force {robot:.3g} N"):
                return self.reason
        return None


def limits_from_config(cfg) -> CheckLimits:
    """:class:`CheckLimits` of a Config: ``safety.sensor_step_ratio``,
    ``safety.tcp_force_tolerance`` (null: 20 N on a CB3, whose estimate is +/-10 N; 5 N on an
    e-Series) and :func:`confirm_samples` of ``sensor.rate_hz``."""
    tol = cfg.safety.tcp_force_tolerance
    if tol is None:
        tol = PROFILE_TCP_TOLERANCE[cfg.robot.profile]
    return CheckLimits(step_ratio=cfg.safety.sensor_step_ratio, tcp_tolerance=tol,
                       confirm=confirm_samples(cfg.sensor.rate_hz))

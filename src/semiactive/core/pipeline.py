"""The per-cycle pipeline and the trial phases, identical in simulation, against the mock and
on the robot.

Per cycle: supervise -> detect contact -> estimate -> control -> admittance -> clamp. Pure:
the caller supplies a :class:`~semiactive.core.supervisor.Measurement` and sends the returned axis
speed; no sockets, clocks or files here.

Coordinates. ``s`` is the TCP travel from the start pose along the contact axis [m]
(positive toward the surface). The surface is not known on a real robot: contact is declared
when the measured force first reaches ``trial.contact_threshold``; the surface travel
``s_surf`` is then estimated as the zero-force intercept of a straight line fitted to the
(s, F) samples of the last few cycles whose force exceeds the noise floor (a quarter of the
threshold), falling back to the travel at the first of those samples. With a known surface
(``trial.surface_distance``) that distance is used instead. The paper's coordinate is then
``x = s - s_surf`` (``x > 0`` penetration). When the estimator also fits an offset
(``learning.offset``), the fitted surface offset refines ``x_fd`` (the controller then aims
at ``x0_hat + F_d / k_hat``).

Phases (numeric codes in ``trial.csv``): 1 approach (position control on a trapezoidal
reference toward the surface, eq. 3 top), 2 contact (force control with semi-active damping
and online learning, eq. 9; held for ``trial.duration`` after first contact), 3 retract (a
first-order speed law back to the start, :func:`retract_command`), 4 done, 5 stopped (a
supervisor stop). Phase 0
(zeroing the sensor) belongs to the hardware runner. A contact lost during phase 2 switches
to position control on a fresh approach reference starting at the current travel
(the paper's switching rule, with the reference restarted instead of continuing into the
surface, cruising at ``trial.approach_speed`` if it was still moving inward) and counts as a
contact loss.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semiactive.core import supervisor as safety
from semiactive.core.control import (
    HybridController,
    Reference,
    admittance_step,
    approach_reference,
    gains_from_config,
    integrated_force,
)
from semiactive.core.normal import NormalEstimator
from semiactive.core.path import path_from_config
from semiactive.core.slide import SlideMotion, SlideStep, tilt_ok
from semiactive.core.supervisor import Limits, Measurement, Supervisor
from semiactive.core.timing import TimeAligner
from semiactive.estimation.estimators import (
    Estimate,
    FixedEstimator,
    LbfgsEstimator,
    PaperLbfgsEstimator,
    RlsEstimator,
    safe_x_fd,
)

PHASE_ZERO, PHASE_APPROACH, PHASE_CONTACT, PHASE_RETRACT, PHASE_DONE, PHASE_STOPPED, \
    PHASE_SLIDE = range(7)
#: the phases in which the force law holds the contact
HOLDING = (PHASE_CONTACT, PHASE_SLIDE)
PULL_FACTOR = 3.0   # a force below -3 x the contact level before contact: wrong sensor sign
RETRACT_GAIN = 4.0  # [1/s] retract speed per metre of remaining travel
PHASE_NAMES = {PHASE_ZERO: "zero", PHASE_APPROACH: "approach", PHASE_CONTACT: "contact",
               PHASE_RETRACT: "retract", PHASE_DONE: "done", PHASE_STOPPED: "stopped",
               PHASE_SLIDE: "slide"}


def build_estimator(cfg, truth_stiffness: float | None = None):
    """The estimator named by ``cfg.learning.method`` (and ``learning.variant`` for lbfgs).

    ``known`` uses ``truth_stiffness`` (the environment truth; the simulator and the mock
    pass it, a real trial cannot); ``fixed`` uses ``learning.stiffness`` (or ``z0[0]``);
    ``none`` uses ``z0[0]``.
    """
    lc = cfg.learning
    if lc.method == "lbfgs" and lc.variant == "paper":
        return PaperLbfgsEstimator(z0=tuple(lc.z0), delta1=lc.delta1, delta2=lc.delta2,
                                   epsilon=lc.epsilon, memory=lc.memory,
                                   max_iterations=lc.max_iterations)
    if lc.method == "lbfgs":
        return LbfgsEstimator(z0=tuple(lc.z0), delta1=lc.delta1, delta2=lc.delta2,
                              epsilon=lc.epsilon, window=lc.window, memory=lc.memory,
                              max_iterations=lc.max_iterations, offset=lc.offset)
    if lc.method == "rls":
        return RlsEstimator(z0=tuple(lc.z0), forgetting=lc.forgetting, offset=lc.offset)
    if lc.method == "known":
        if truth_stiffness is None:
            raise ValueError("learning.method 'known' needs the environment truth "
                             "(simulation or mock only)")
        return FixedEstimator(truth_stiffness, 0.0)
    if lc.method == "fixed":
        return FixedEstimator(lc.stiffness if lc.stiffness is not None else lc.z0[0], 0.0)
    return FixedEstimator(lc.z0[0], lc.z0[1])


def retract_command(v_prev: float, s: float, sdot: float, speed: float, accel: float,
                    period: float) -> tuple[float, bool]:
    """One step of the retract law: ``v = -clip(RETRACT_GAIN * s, speed)`` [m/s], rate-limited
    to ``accel`` [m/s^2] per ``period`` [s]; also whether the start pose is reached (within
    0.5 mm and 2 mm/s). ``s``: travel from the start [m]; ``sdot`` its rate."""
    want = -max(-speed, min(speed, RETRACT_GAIN * s))
    dv = accel * period
    v = max(v_prev - dv, min(v_prev + dv, want))
    return v, abs(s) < 5e-4 and abs(sdot) < 2e-3


@dataclass(frozen=True)
class CycleResult:
    """What one cycle decided; every field is logged.

    v_cmd: commanded axis speed [m/s] after the clamp (0 when stopped); phase: code;
    stop_reason: set on the cycle that stops; x: penetration [m] (NaN before contact);
    x_d: free-motion reference travel [m]; f_c: commanded force [N]; bv: virtual damping
    [N s/m]; x_fd: force set point position [m]; estimate: current impedance estimate; v_tan: the
    tangential TCP speed of a slide (3,), base frame [m/s]; normal: the unit inward normal
    the force law acts along (base frame); path_s: slide reference arc length [m]; path_err:
    distance from the slide reference in the task plane [m] (NaN outside a slide).
    """

    v_cmd: float
    phase: int
    stop_reason: str | None
    in_contact: bool
    x: float
    x_d: float
    f_c: float
    bv: float
    x_fd: float
    estimate: Estimate
    v_tan: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    path_s: float = math.nan
    path_err: float = math.nan


#: a force this many times ``sigma_k`` noise sigmas declares contact without the debounce
CERTAIN_CONTACT = 2.0
#: samples of (travel, force) the surface fit looks back over
SURFACE_HISTORY = 200
#: the surface is never put more than this before the first loaded sample [m]
SURFACE_REACH = 0.05


def surface_from_history(points: Sequence[tuple[float, float]], floor: float) -> float | None:
    """Zero-force travel ``s0`` [m] of the hinge ``F = k max(0, s - s0)`` (``k >= 0``) fitted
    by least squares to ``points`` (travel [m], force [N]), free-air samples included: they
    say where the force was still zero. ``floor`` [N]: the first sample above it bounds the
    search (``s0`` within :data:`SURFACE_REACH` before it and not beyond the last sample).
    None when the newest sample does not exceed ``floor``; the travel of the first loaded
    sample of the contact (the last run of samples above ``floor``) when fewer than two of
    them lie beyond the fitted ``s0`` (a single one fits any ``s0`` before it exactly).

    Exact: with the samples sorted by travel the active set (``s > s0``) is fixed between
    consecutive travels, and on each such interval the cost is smallest at the interval's
    ends or at the intercept of the straight line through the active samples (clamped to
    the interval); every such candidate is evaluated with its optimal ``k`` and the cheapest
    wins (numpy, ``O(n^2)`` for the at most :data:`SURFACE_HISTORY` samples, once per
    contact).
    """
    # the contact: the last run of samples above the floor (an earlier free-air noise sample
    # above it is not the surface)
    run: list[float] = []
    for s_i, f_i in points:
        run = run + [s_i] if f_i > floor else []
    if not run:
        return None
    loaded = run
    first = min(loaded)
    lo = first - SURFACE_REACH
    pts = np.array(sorted((s, f) for s, f in points if s >= lo), dtype=float)
    s, f = pts[:, 0], pts[:, 1]
    hi = float(s[-1])
    # least-squares line through the samples s[j:] (suffix sums), its zero-force intercept
    m = np.arange(s.size, 0, -1, dtype=float)
    sx, sf = np.cumsum(s[::-1])[::-1], np.cumsum(f[::-1])[::-1]
    sxx, sxf = np.cumsum((s * s)[::-1])[::-1], np.cumsum((s * f)[::-1])[::-1]
    den = m * sxx - sx * sx
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(den > 0.0, (m * sxf - sx * sf) / den, 0.0)
        x0 = np.where(slope > 0.0, -((sf - slope * sx) / m) / slope, np.nan)
    left = np.concatenate([[lo], s[:-1]])
    inner = np.clip(x0, left, s)
    cands = np.concatenate([[lo], s, inner[np.isfinite(inner)]])
    cands = np.clip(cands, lo, hi)
    u = np.maximum(0.0, s[None, :] - cands[:, None])
    a, b = (u * f).sum(axis=1), (u * u).sum(axis=1)
    k = np.where((a > 0.0) & (b > 0.0), a / np.where(b > 0.0, b, 1.0), 0.0)
    cost = ((f[None, :] - k[:, None] * u) ** 2).sum(axis=1)
    s0 = float(cands[int(np.argmin(cost))])
    if sum(1 for x in loaded if x > s0) < 2:
        return first
    return s0


def contact_switch(in_contact, run, force, threshold, release, debounce: int,
                   certain_contact: float = math.inf, certain_release: float = -math.inf):
    """One sample of the debounced contact switch: ``(state, run)`` after ``force`` [N].

    Out of contact, ``run`` counts consecutive samples at or above ``threshold``; in contact,
    consecutive samples below ``release``; the state flips when ``run`` reaches ``debounce``
    (and ``run`` restarts). A sample at or beyond the ``certain_*`` level (which noise does
    not reach) flips it at once. Floats, or numpy arrays element-wise (the tuner's batch
    simulator runs the same switch)."""
    other_side = np.where(in_contact, force < release, force >= threshold)
    run = np.where(other_side, run + 1, 0)
    certain = np.where(in_contact, force <= certain_release, force >= certain_contact)
    run = np.where(certain, debounce, run)
    flip = run >= debounce
    return np.where(flip, ~np.asarray(in_contact, dtype=bool), in_contact), np.where(flip, 0, run)


class SurfaceDetector:
    """Contact detection by force threshold with hysteresis and debounce, and the surface
    estimate.

    threshold, release: ``trial.contact_threshold`` and ``trial.release_threshold`` [N];
    known_surface: ``trial.surface_distance`` [m] or None; noise_sigma: the sensor's noise
    standard deviation on the contact axis [N], from the tare (0: noise-free);
    sigma_k: ``trial.contact_sigma_k``; debounce: ``trial.contact_debounce``.

    Contact is declared after ``debounce`` consecutive samples at or above
    ``max(threshold, sigma_k * noise_sigma)`` and lost after ``debounce`` consecutive samples
    below the release level, which keeps the configured hysteresis ratio:
    ``release * effective_threshold / threshold``. The debounce guards against noise only: a
    sample no noise can produce switches at once, at or above ``max(threshold,
    2 sigma_k noise_sigma)`` (8 sigma at the default k) or at or below ``min(release,
    effective release - sigma_k noise_sigma)``; without noise (sigma 0) that is every sample
    past the configured levels, as without a debounce. With Gaussian noise a free-air sample
    exceeds ``k sigma`` with probability ``Q(k)`` (``Q(4) = 3.2e-5``); ``m`` in a row,
    ``Q(k)^m``.

    The surface (travel at zero force) comes from :func:`surface_from_history` over the last
    ``history`` samples, free air included, so noise neither starts nor tilts the fit.
    """

    def __init__(self, threshold: float, release: float, known_surface: float | None,
                 history: int = SURFACE_HISTORY, noise_sigma: float = 0.0,
                 sigma_k: float = 4.0, debounce: int = 1) -> None:
        self.threshold = max(threshold, sigma_k * noise_sigma)
        self.release = release * self.threshold / threshold if threshold > 0 else release
        self.noise_sigma = noise_sigma
        self.debounce = max(1, int(debounce))
        self.certain_contact = max(threshold, CERTAIN_CONTACT * sigma_k * noise_sigma)
        self.certain_release = min(release, self.release - sigma_k * noise_sigma)
        self.known_surface = known_surface
        self._hist: deque[tuple[float, float]] = deque(maxlen=max(2, history))
        self.surface: float | None = known_surface
        self.in_contact = False
        self._run = 0  # consecutive samples on the other side of the switching level

    def update(self, s: float, force: float) -> bool:
        """Feed one (travel [m], force [N]) sample; returns the contact state."""
        self._hist.append((s, force))
        was = self.in_contact
        state, run = contact_switch(was, self._run, force, self.threshold, self.release,
                                    self.debounce, self.certain_contact, self.certain_release)
        self.in_contact, self._run = bool(state), int(run)
        if self.in_contact and not was and self.surface is None:
            s0 = surface_from_history(list(self._hist), self.floor)
            self.surface = s if s0 is None else s0
        return self.in_contact

    @property
    def floor(self) -> float:
        """Force [N] above which a sample counts as loaded for the surface fit's search."""
        return max(0.25 * self.threshold, 2.0 * self.noise_sigma)


class ContactPipeline:
    """The per-cycle pipeline of one trial. Construct, then call :meth:`step` every period."""

    def __init__(self, cfg, estimator, start_time: float = 0.0, noise_sigma: float = 0.0
                 ) -> None:
        """``noise_sigma``: the tare's noise on the contact axis [N] (phase 0), which sets
        the contact detector's level."""
        self.cfg = cfg
        self.period = 1.0 / cfg.trial.rate_hz
        # the configured gains; b_v capped where the integrator needs it (control.bv_limit,
        # reported by control.imposed_limits: `semiactive check`, trial.json)
        self.gains = gains_from_config(cfg)
        self.controller = HybridController(self.gains)
        self.supervisor = Supervisor(Limits.from_config(cfg))
        self.estimator = estimator
        self.aligner = TimeAligner()
        self.detector = SurfaceDetector(cfg.trial.contact_threshold, cfg.trial.release_threshold,
                                        cfg.trial.surface_distance, noise_sigma=noise_sigma,
                                        sigma_k=cfg.trial.contact_sigma_k,
                                        debounce=cfg.trial.contact_debounce)
        self.k_prior = float(cfg.learning.z0[0])
        self.phase = PHASE_APPROACH
        self.v_cmd = 0.0
        self.t0 = start_time
        self._ref_t0 = start_time
        self._ref_s0 = 0.0
        self._ref_v0 = 0.0
        self.first_contact_t: float | None = None
        self._last_force_t = -math.inf
        self.stop_reason: str | None = None
        self.x_fd = cfg.controller.force_setpoint / self.k_prior
        self._use_command_velocity = cfg.controller.velocity_source == "command"
        self._last_force = 0.0
        self._x_fd_for: Estimate | None = None
        axis = np.asarray(cfg.robot.axis, dtype=float)
        self.axis = axis / np.linalg.norm(axis)
        self.normal = self.axis.copy()
        self.slide: SlideMotion | None = None
        self.normal_estimator: NormalEstimator | None = None
        self._slide_step: SlideStep | None = None
        self._tangential = (0.0, 0.0, 0.0)  # the clamped tangential speed sent [m/s]
        sl = cfg.slide
        if sl.path != "none":
            self.slide = SlideMotion(path_from_config(sl), self.axis, sl.x_axis, self.gains,
                                     self.period, self._use_command_velocity)
            if sl.normal == "estimated":
                self.normal_estimator = NormalEstimator(
                    self.axis, sl.normal_tau, self.period,
                    min_force=0.5 * cfg.controller.force_setpoint)

    # -- references -------------------------------------------------------------------------
    def _restart_reference(self, t: float, s: float, v: float) -> None:
        self._ref_t0, self._ref_s0, self._ref_v0 = t, s, v

    def _reference(self, t: float) -> Reference:
        """Free-motion reference toward the surface (travel [m], speed, acceleration)."""
        tc = self.cfg.trial
        tau = t - self._ref_t0
        if self._ref_v0 > 0.0:  # restarted while still moving inward: cruise on
            return Reference(self._ref_s0 + tc.approach_speed * tau, tc.approach_speed, 0.0)
        return approach_reference(tau, self._ref_s0, tc.approach_speed, tc.approach_accel)

    # -- the cycle --------------------------------------------------------------------------
    def motion_at(self, t: float, s_now: float, sdot_now: float) -> tuple[float, float]:
        """(penetration [m], its rate [m/s]) at time ``t`` (a force sample's measurement
        time), from the time-aligned robot states; the current values when ``t`` lies
        outside them. Penetration is NaN before a surface is known."""
        at = self.aligner.at(t)
        s, sdot = at if at is not None else (s_now, sdot_now)
        surface = self.detector.surface
        return (s - surface if surface is not None else math.nan), sdot

    def stop(self, reason: str) -> None:
        """Stop from outside the pipeline (signal, overrun, lost robot)."""
        if self.stop_reason is None:
            self.stop_reason = reason
        self.phase = PHASE_STOPPED
        self.v_cmd = 0.0

    def step(self, m: Measurement) -> CycleResult:
        """One control cycle. Returns the axis speed to command and everything to log."""
        est = self.estimator.estimate
        if self.phase in (PHASE_STOPPED, PHASE_DONE):
            return self._result(0.0, None, False, math.nan, m.s, 0.0, 0.0, est)

        surface = self.detector.surface
        reason = self.supervisor.check(m, surface)
        if reason is None and self.phase == PHASE_APPROACH and self.first_contact_t is None:
            if m.t - self.t0 > self.cfg.trial.max_approach_time:
                reason = safety.WORKSPACE
            elif m.force_valid and m.force < -PULL_FACTOR * self.detector.threshold:
                # nothing pulls the tool toward the surface before it touches: a force this
                # far below zero means the sensor frame or sign (sensor.rotation) is wrong
                reason = safety.SENSOR_INVALID
        if reason is not None:
            self.stop(reason)
            return self._result(0.0, reason, False, math.nan, m.s, 0.0, 0.0, est)

        force_ok = m.force_valid and math.isfinite(m.force)
        # an invalid sample (the supervisor stops after a few in a row) holds the last valid
        # force: reading it as 0 N in contact would drive the tool into the surface
        force = m.force if force_ok else self._last_force
        self.aligner.push(m.t if m.state_t is None else m.state_t, m.s, m.sdot)
        was_contact = self.detector.in_contact
        if force_ok:
            self._last_force = force
            # pair the force with the travel at the instant it was measured: the surface
            # estimate is otherwise too deep by speed x (latency + filter + sample age)
            at = self.aligner.at(m.force_t)
            in_contact = self.detector.update(at[0] if at is not None else m.s, force)
        else:
            in_contact = was_contact
        surface = self.detector.surface

        if in_contact and self.first_contact_t is None:
            self.first_contact_t = m.t
            self.phase = PHASE_CONTACT
        if was_contact and not in_contact and self.phase in HOLDING:
            # a contact loss (counted by metrics.trial_metrics from the log)
            self._restart_reference(m.t, m.s, max(m.sdot, 0.0))
        if self.normal_estimator is not None and m.position is not None \
                and self.phase in HOLDING:
            self.normal = self.normal_estimator.update(m.force_vector, m.position,
                                                       in_contact and force_ok,
                                                       self.phase == PHASE_SLIDE,
                                                       self._x_fd_stiffness())
            if not tilt_ok(self.normal, self.axis, self.cfg.slide.max_tilt_deg):
                self.stop(safety.WORKSPACE)
                return self._result(0.0, safety.WORKSPACE, in_contact, math.nan, m.s, 0.0,
                                    0.0, est)
        if self.phase == PHASE_CONTACT and self.slide is not None and m.position is not None \
                and m.t - self.first_contact_t >= self.cfg.trial.duration:
            self.phase = PHASE_SLIDE
            self.slide.start(m.position)
        slide_done = self._slide_step is not None and self._slide_step.done
        if (self.phase == PHASE_CONTACT and self.slide is None
                and m.t - self.first_contact_t >= self.cfg.trial.duration) or slide_done:
            self._slide_step = None
            if self.cfg.trial.retract:
                self.phase = PHASE_RETRACT
            else:
                self.phase = PHASE_DONE
                self.stop_reason = safety.COMPLETED
                self.v_cmd = 0.0
                return self._result(0.0, safety.COMPLETED, in_contact, math.nan, m.s, 0.0,
                                    0.0, est)

        x = m.s - surface if surface is not None else math.nan
        # learn from each new, valid force sample while in contact during the hold (not while
        # sliding: on a curved surface the travel along the estimated normal drifts from the
        # depth by the estimate's lag times the path length, so the estimate is held)
        if self.phase == PHASE_CONTACT and in_contact and force_ok \
                and m.force_t > self._last_force_t:
            self._last_force_t = m.force_t
            aligned = self.aligner.at(m.force_t)
            xs, xsdot = aligned if aligned is not None else (m.s, m.sdot)
            est = self.estimator.update(xs - surface, xsdot, force)
        if est is not self._x_fd_for:  # x_fd changes only with the estimate
            self._x_fd_for = est
            x0 = est.x0 if est.trusted and math.isfinite(est.x0) else 0.0
            self.x_fd = max(0.0, x0 + safe_x_fd(est, self.gains.force_setpoint, self.k_prior,
                                                self.cfg.learning.k_min,
                                                self.cfg.learning.k_max))

        xdot = self.v_cmd if self._use_command_velocity else m.sdot
        if self.phase == PHASE_RETRACT:
            return self._retract(m, in_contact, x, est)
        if self.phase in HOLDING and in_contact:
            out = self.controller.force(True, x, xdot, force, self.x_fd)
            x_d = m.s
        else:
            ref = self._reference(m.t)
            out = self.controller.force(False, m.s, xdot, force, self.x_fd, ref.x, ref.v,
                                        ref.a)
            x_d = ref.x
        f_e = force if in_contact else 0.0
        v = admittance_step(self.v_cmd, out.f_c, f_e, self.gains.mass, self.period,
                            out.damping, self.gains.integrator)
        f_c = integrated_force(out.f_c, out.damping, self.v_cmd, v, self.gains.integrator)
        v_clamped, reason = self.supervisor.clamp(v)
        if reason is not None:
            self.stop(reason)
            return self._result(0.0, reason, in_contact, x, x_d, f_c, out.bv, est)
        self.v_cmd = v_clamped
        if self.phase == PHASE_SLIDE:
            self._slide_step = step = self.slide.step(m.position, m.velocity, self.normal,
                                                      in_contact)
            w, why = self.supervisor.clamp_tangential(step.w)
            if why is None and step.path_err > self.cfg.slide.max_path_error:
                why = safety.WORKSPACE
            if why is not None:
                self.stop(why)
                return self._result(0.0, why, in_contact, x, x_d, f_c, out.bv, est)
            self._tangential = w
        return self._result(self.v_cmd, None, in_contact, x, x_d, f_c, out.bv, est)

    def _retract(self, m: Measurement, in_contact: bool, x: float, est: Estimate
                 ) -> CycleResult:
        """Back to the start pose: ``v = -clip(RETRACT_GAIN * s, retract_speed)``, rate-limited
        by ``trial.approach_accel``. Not the paper's law: a first-order, well-damped move."""
        tc = self.cfg.trial
        self.v_cmd, home = retract_command(self.v_cmd, m.s, m.sdot, tc.retract_speed,
                                           tc.approach_accel, self.period)
        if home and not in_contact:
            self.phase = PHASE_DONE
            self.stop_reason = safety.COMPLETED
            self.v_cmd = 0.0
            return self._result(0.0, safety.COMPLETED, in_contact, x, 0.0, 0.0, 0.0, est)
        return self._result(self.v_cmd, None, in_contact, x, 0.0, 0.0, 0.0, est)

    def _x_fd_stiffness(self) -> float:
        """The stiffness [N/m] the set point uses: ``F_d / x_fd``."""
        return self.gains.force_setpoint / self.x_fd if self.x_fd > 0.0 else math.inf

    def _result(self, v, reason, in_contact, x, x_d, f_c, bv, est) -> CycleResult:
        n = self.normal
        st = self._slide_step if self.phase == PHASE_SLIDE else None
        if st is None:
            return CycleResult(v, self.phase, reason, in_contact, x, x_d, f_c, bv, self.x_fd,
                               est, normal=(float(n[0]), float(n[1]), float(n[2])))
        return CycleResult(v, self.phase, reason, in_contact, x, x_d, f_c, bv, self.x_fd, est,
                           self._tangential, (float(n[0]), float(n[1]), float(n[2])),
                           st.path_s, st.path_err)

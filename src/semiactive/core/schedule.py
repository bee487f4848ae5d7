"""The damping schedule of ``controller.law: scheduled`` and the approach speed the declared
surface allows (pure: numbers in, numbers out).

Why a schedule. In contact the admittance loop is ``M v' = F_d + kp2 (F_d - F) - b v - F``
with ``F = k x``: once ``b`` dominates the mass it is a first-order loop of gain ``(1 + kp2)
k / b`` closed around the robot's delay. Sampled at ``T`` with a loop delay of ``d`` periods,
its poles are those of :func:`semiactive.core.loop_model.admittance_matrix`; they depend on
``b`` through ``k / b`` mainly, so the damping that gives the fastest, non-oscillating decay
grows with the stiffness. A fixed damping is right for one stiffness: too little for a
stiffer surface (it rings or bounces), too much for a softer one (it creeps).

The design: for each stiffness ``k`` the damping ``b*(k)`` that minimises the spectral
radius of the sampled loop (the semi-implicit admittance step, ``M``, ``kp2``, the control
period and the loop delay, :func:`design_delay_cycles`: the configured one plus the delay
margin ``check`` covers; the environment's own damping taken as 0, which the controller does
not know). At that
damping the dominant poles meet on the positive real axis: the loop is critically damped,
as fast as it can be without overshoot in the linear model. ``b*`` is tabulated on a
logarithmic grid of stiffness and interpolated linearly in log-log (:class:`DampingSchedule`).

The law (:func:`semiactive.core.cycle.cycle`): from first contact, until the estimate is
usable, ``b = b*(k_hi)`` (the stiff end of the declared range: overdamped, never ringing,
for any surface in the range; it needs no estimate); then ``b = b*(k_hat)``, ``k_hat``
clamped to the declared range widened by :data:`RANGE_MARGIN`; a change of the target moves
``b`` by at most a factor :data:`RATE` per cycle (bumpless: the commanded speed stays
continuous, no force step). Usable: the estimate's 95 % half-width of ``k`` within
``learning.schedule_rel`` of ``k_hat`` (looser than the trust rule that feeds ``x_fd``: the
schedule is robust to a ``k_hat`` off by tens of percent, ``x_fd`` is not).

The approach speed (:func:`max_approach_speed`): at first contact the tool keeps its speed
``v`` for the loop's reaction time ``tau`` and then brakes at most at the speedL
acceleration ``a``; it goes ``p = v tau + v^2 / (2 a)`` into the surface before it can
stop, a force ``k_hi p`` at the stiff end. Keeping that within ``(1 + overshoot) F_d`` bounds
``v``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from semiactive.core.control import SEMI_IMPLICIT
from semiactive.core.loop_model import admittance_matrix, loop_delay_cycles, spectral_radius
from semiactive.numeric.elementwise import SCALAR, Elementwise, elementwise

__all__ = ["RANGE_MARGIN", "RATE", "DampingSchedule", "detection_time", "impact_peak",
           "max_approach_speed", "optimal_damping", "schedule_damping", "schedule_kp2"]

#: the schedule's table reaches this factor beyond the declared range on both sides
RANGE_MARGIN = 2.0
#: the scheduled damping changes by at most this factor per control cycle
RATE = 2.0
#: grid points of the table
POINTS = 33
#: the search interval of the damping [N s/m]
B_LO, B_HI = 1.0, 1e8


def design_delay_cycles(cfg) -> float:
    """The loop delay the schedule is designed for, in control periods: the configured one
    (:func:`semiactive.core.loop_model.loop_delay_cycles`) plus the uncertainty ``check``
    covers, ``safety.check_delay_ticks`` robot ticks (a robust design: at the nominal delay
    it is a little overdamped)."""
    return loop_delay_cycles(cfg) + cfg.safety.check_delay_ticks * cfg.robot_period() \
        * cfg.trial.rate_hz


def optimal_damping(mass: float, kp2: float, k: float, period: float, delay: float,
                    integrator: str = SEMI_IMPLICIT) -> float:
    """The damping [N s/m] that minimises the spectral radius of the sampled admittance loop
    at stiffness ``k`` [N/m] (``delay`` in periods; golden-section search in log b)."""
    def radius(log_b: float) -> float:
        return spectral_radius(admittance_matrix(mass, kp2, math.exp(log_b), k, 0.0, period,
                                                 delay, "command", integrator))

    lo, hi = math.log(B_LO), math.log(B_HI)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = radius(a), radius(b)
    for _ in range(48):
        if fa <= fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = radius(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = radius(b)
    return math.exp(0.5 * (lo + hi))


@dataclass(frozen=True)
class DampingSchedule:
    """``b*(k)`` tabulated: ``log_k0`` (the grid's first ln k), ``step`` (its spacing in ln
    k), ``log_b`` (ln b* at each knot), the declared range ``k_lo``, ``k_hi`` [N/m], the
    configured ``kp2`` and ``k_ref`` [N/m], below which :func:`schedule_kp2` raises the force
    gain (the stiff end: every surface of the range then gets its loop dynamics)."""

    log_k0: float
    step: float
    log_b: tuple[float, ...]
    k_lo: float
    k_hi: float
    kp2: float
    k_ref: float

    @classmethod
    def from_config(cls, cfg, k_lo: float, k_hi: float, points: int = POINTS
                    ) -> DampingSchedule:
        """The schedule of ``cfg``'s loop (mass, kp2, period, loop delay, integrator) over
        the range ``[k_lo, k_hi]`` [N/m] widened by :data:`RANGE_MARGIN`."""
        c = cfg.controller
        return _design(float(c.mass), float(c.kp2), 1.0 / cfg.trial.rate_hz,
                       design_delay_cycles(cfg), c.integrator, float(k_lo), float(k_hi),
                       int(points))

    @property
    def b_safe(self) -> float:
        """The damping before the estimate is usable: ``b*(k_hi)`` [N s/m]."""
        return schedule_damping.scalar(self.k_hi, self)


@functools.lru_cache(maxsize=64)
def _design(mass: float, kp2: float, period: float, delay: float, integrator: str,
            k_lo: float, k_hi: float, points: int) -> DampingSchedule:
    """The table of :meth:`DampingSchedule.from_config` (pure; cached: a trial, a batch and
    ``check`` ask for the same design)."""
    lo, hi = math.log(k_lo / RANGE_MARGIN), math.log(k_hi * RANGE_MARGIN)
    step = (hi - lo) / (points - 1)
    log_b = []
    for i in range(points):
        k = math.exp(lo + i * step)
        log_b.append(math.log(optimal_damping(mass, schedule_kp2.scalar(k, kp2, k_hi), k,
                                              period, delay, integrator)))
    return DampingSchedule(lo, step, tuple(log_b), k_lo, k_hi, kp2, k_hi)


@elementwise
def schedule_damping(k, sch: DampingSchedule, xp: Elementwise = SCALAR):
    """``b*(k)`` [N s/m] of the schedule ``sch`` at stiffness ``k`` [N/m] (clamped to the
    table), linear in log-log between the knots. Elementwise."""
    n = len(sch.log_b)
    u = (xp.log(xp.clip(k, 1e-9, math.inf)) - sch.log_k0) / sch.step
    u = xp.clip(u, 0.0, n - 1.0)
    i = xp.index(xp.clip(xp.floor(u), 0.0, n - 2.0))
    lb = xp.take(sch.log_b, i)
    return xp.exp(lb + (u - i) * (xp.take(sch.log_b, i + 1) - lb))


@elementwise
def schedule_kp2(k, kp2: float, k_ref: float, xp: Elementwise = SCALAR):
    """The force gain at stiffness ``k`` [N/m]: the configured ``kp2``, raised below
    ``k_ref`` so that the loop stiffness ``(1 + kp2) k`` stays at least ``(1 + kp2) k_ref``: a
    softer surface then gets the dynamics of ``k_ref`` (the virtual mass no longer slows
    it), with the damping scaled with it. Elementwise."""
    return xp.maximum(kp2, (1.0 + kp2) * k_ref / xp.clip(k, 1e-9, math.inf) - 1.0)


def detection_time(cfg, k: float, speed: float) -> float:
    """How long [s] after the tool touches a surface of stiffness ``k`` [N/m] at ``speed``
    [m/s] the contact law takes over: the force reaching the contact threshold and a sensor
    period for the sample that shows it (the loop delay is in the loop model)."""
    return cfg.trial.contact_threshold / (k * speed) + 1.0 / cfg.sensor.rate_hz


def impact_peak(cfg, schedule: DampingSchedule, speed: float, extra_delay: float = 0.0,
                cycles: int = 400) -> float:
    """The peak force [N] at the stiff end of ``schedule``'s range when the tool arrives at
    ``speed`` [m/s], by the sampled loop model (:func:`semiactive.core.loop_model.
    admittance_matrix` at ``b*(k_hi)``, the configured kp2, the loop delay plus
    ``extra_delay`` [s]): the contact law takes over :func:`detection_time` after the touch,
    with the tool in at ``speed`` times that and every command in flight at ``speed``. The
    speedL acceleration limit is not in the model (it only lengthens the braking)."""
    c, k = cfg.controller, schedule.k_hi
    period = 1.0 / cfg.trial.rate_hz
    delay = loop_delay_cycles(cfg) + extra_delay / period
    A = admittance_matrix(c.mass, c.kp2, schedule.b_safe, k, 0.0, period, delay, "command",
                          c.integrator)
    x_eq = c.force_setpoint / k
    state = np.full(A.shape[0], speed)
    state[0] = speed * detection_time(cfg, k, speed) - x_eq
    peak = state[0]
    for _ in range(cycles):
        state = A @ state
        peak = max(peak, state[0])
    return k * (x_eq + peak)


def max_approach_speed(cfg, schedule: DampingSchedule, overshoot_pct: float,
                       extra_delay: float = 0.0) -> float:
    """The largest approach speed [m/s] whose :func:`impact_peak` stays within ``(1 +
    overshoot_pct / 100) F_d`` at the stiff end of the declared range (bisection; the peak
    grows with the speed)."""
    limit = (1.0 + overshoot_pct / 100.0) * cfg.controller.force_setpoint
    lo, hi = 1e-4, 2.0
    if impact_peak(cfg, schedule, lo, extra_delay) > limit:
        return 0.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if impact_peak(cfg, schedule, mid, extra_delay) <= limit:
            lo = mid
        else:
            hi = mid
    return lo

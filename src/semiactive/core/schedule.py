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
period and the configured loop delay, :func:`semiactive.core.loop_model.loop_delay_cycles`;
the environment's own damping taken as 0, which the controller does not know). At that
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

import math
from dataclasses import dataclass

from semiactive.config.rules import loop_delay
from semiactive.core.control import SEMI_IMPLICIT
from semiactive.core.loop_model import admittance_matrix, loop_delay_cycles, spectral_radius
from semiactive.numeric.elementwise import SCALAR, Elementwise, elementwise

__all__ = ["RANGE_MARGIN", "RATE", "DampingSchedule", "max_approach_speed",
           "optimal_damping", "reaction_time", "schedule_damping"]

#: the schedule's table reaches this factor beyond the declared range on both sides
RANGE_MARGIN = 2.0
#: the scheduled damping changes by at most this factor per control cycle
RATE = 2.0
#: grid points of the table
POINTS = 33
#: the search interval of the damping [N s/m]
B_LO, B_HI = 1.0, 1e8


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
    k), ``log_b`` (ln b* at each knot), and the declared range ``k_lo``, ``k_hi`` [N/m]."""

    log_k0: float
    step: float
    log_b: tuple[float, ...]
    k_lo: float
    k_hi: float

    @classmethod
    def from_config(cls, cfg, k_lo: float, k_hi: float, points: int = POINTS
                    ) -> DampingSchedule:
        """The schedule of ``cfg``'s loop (mass, kp2, period, loop delay, integrator) over
        the range ``[k_lo, k_hi]`` [N/m] widened by :data:`RANGE_MARGIN`."""
        c = cfg.controller
        lo, hi = math.log(k_lo / RANGE_MARGIN), math.log(k_hi * RANGE_MARGIN)
        step = (hi - lo) / (points - 1)
        delay, period = loop_delay_cycles(cfg), 1.0 / cfg.trial.rate_hz
        log_b = tuple(math.log(optimal_damping(c.mass, c.kp2, math.exp(lo + i * step),
                                               period, delay, c.integrator))
                      for i in range(points))
        return cls(lo, step, log_b, float(k_lo), float(k_hi))

    @property
    def b_safe(self) -> float:
        """The damping before the estimate is usable: ``b*(k_hi)`` [N s/m]."""
        return schedule_damping.scalar(self.k_hi, self)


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


def reaction_time(cfg, k: float, speed: float) -> float:
    """How long [s] after the tool touches a surface of stiffness ``k`` [N/m] at ``speed``
    [m/s] its command changes: the force reaching the contact threshold, a sensor period for
    the sample that shows it, a control period for the cycle that reads it, and the loop
    delay (:func:`semiactive.config.rules.loop_delay`: latency, filter, transport, tick)."""
    tc = cfg.trial
    return (tc.contact_threshold / (k * speed) + 1.0 / cfg.sensor.rate_hz + 1.0 / tc.rate_hz
            + loop_delay(cfg))


def max_approach_speed(cfg, k_hi: float, overshoot: float) -> float:
    """The largest approach speed [m/s] at which a surface of stiffness ``k_hi`` [N/m] is met
    within ``(1 + overshoot) F_d`` (module docstring): ``v tau + v^2 / (2 a) <= (1 +
    overshoot) F_d / k_hi`` with ``tau`` the :func:`reaction_time` (its threshold term
    evaluated at the bound itself, by fixed-point iteration) and ``a`` the speedL
    acceleration."""
    depth = (1.0 + overshoot) * cfg.controller.force_setpoint / k_hi
    a = cfg.robot.acceleration
    v = 0.01
    for _ in range(30):
        tau = reaction_time(cfg, k_hi, v)
        v = a * (-tau + math.sqrt(tau * tau + 2.0 * depth / a))
    return v

"""Stability analysis of the gains (pure: numbers in, numbers out).

Two views:

1. The paper's continuous-time conditions: eq. (12) ``1 + b_f + lambda|x - x_fd| - 2M > 0``,
   the sign of eq. (14) ``M - (b_f + b_v) <= 0``, eq. (42)
   ``kp1 <= (kp2 + 1) + (b_f + lambda x_fd) + 2 kp2 k_e + kp2 k_e^2`` and the lambda
   inequalities of section 5.1. They ignore sampling and delay.
2. The loop as it really runs: the contact law linearised at a damping ``b = b_f + b_v``
   (``b_v`` frozen), sampled at the control period ``T`` with a loop delay of ``d`` whole
   periods, against a Kelvin-Voigt environment ``(k_e, b_e)``; stable when the spectral
   radius of the closed-loop matrix is below 1.

   * ``speedl`` plant (admittance), explicit integrator:
     ``v_{n+1} = v_n + T/M [(1 + kp2)(F_d - F_n) - b w_n]``; semi-implicit:
     ``v_{n+1} = (v_n + T/M (1 + kp2)(F_d - F_n)) / (1 + T b / M)``
     (:func:`semiactive.core.control.admittance_step`); the robot moves with the command
     issued ``d`` periods earlier (fractional, see :func:`admittance_matrix`),
     ``F_n = k_e x_n + b_e xdot_n``, and ``w_n`` is ``v_n`` (``controller.velocity_source:
     command``) or the robot's speed (``measured``, explicit only).
   * ``paper`` plant: ``M xdd = F_c - k_e x - b_e xdot`` discretised exactly under a
     zero-order hold, ``F_c`` computed from the state ``d`` periods old. A simplification:
     the damping acts on the plant's speed, where the pipeline damps its admittance speed
     (which follows the plant through :func:`semiactive.core.control.integrated_force`), so
     this model is the same for both integrators.

   The delay is fractional, the mean of the configured sources (:func:`loop_delay_cycles`);
   the paper plant rounds it to whole periods. This is the linear part only: the speedL
   acceleration limit, the robot's tick jitter and the speed clamp are not in the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semiactive.core.control import EXPLICIT, SEMI_IMPLICIT, bv_limit, imposed_limits
from semiactive.core.loop_model import (
    admittance_matrix,
    loop_delay_cycles,
    paper_matrix,
    spectral_radius,
)


@dataclass(frozen=True)
class LoopModel:
    """Everything the discrete analysis needs (SI units)."""

    plant: str            # speedl | paper
    mass: float
    kp2: float
    bf: float
    period: float
    delay: float
    velocity_source: str
    b_e: float
    integrator: str = EXPLICIT

    def matrix(self, k_e: float, damping: float, delay: float | None = None) -> np.ndarray:
        """Closed-loop matrix at stiffness ``k_e`` [N/m] and total damping ``b_f + b_v``
        [N s/m] (``delay`` in periods, default the model's)."""
        d = self.delay if delay is None else delay
        if self.plant == "paper":
            return paper_matrix(self.mass, self.kp2, damping, k_e, self.b_e, self.period,
                                int(round(d)))
        return admittance_matrix(self.mass, self.kp2, damping, k_e, self.b_e, self.period, d,
                                 self.velocity_source, self.integrator)

    def damping_pencil(self, k_e: float):
        """``(A0, dA, s)`` with ``matrix(k_e, b) == A0 + s(b) dA`` for every total damping
        ``b`` (arrays elementwise): the loop is affine in ``s(b) = b``, or for the speedL
        plant's semi-implicit step in ``s(b) = 1 / (1 + T b / M)``."""
        if self.plant != "paper" and self.integrator == SEMI_IMPLICIT:
            g = self.period / self.mass
            a1, ah = self.matrix(k_e, 0.0), self.matrix(k_e, 1.0 / g)   # s = 1 and s = 1/2
            return 2.0 * ah - a1, 2.0 * (a1 - ah), lambda b: 1.0 / (1.0 + g * np.asarray(b))
        a0 = self.matrix(k_e, 0.0)
        return a0, self.matrix(k_e, 1.0) - a0, lambda b: np.asarray(b, dtype=float)

    def radius(self, k_e: float, bv: float, delay: float | None = None) -> float:
        return spectral_radius(self.matrix(k_e, self.bf + bv, delay))

    def max_stiffness(self, bv: float = 0.0, delay: int | None = None,
                      lo: float = 1e-2, hi: float = 1e9) -> float:
        """Largest k_e [N/m] stable at damping ``bf + bv`` (0 if none, ``hi`` if all)."""
        ks = np.logspace(math.log10(lo), math.log10(hi), 181)
        stable = [self.radius(k, bv, delay) < 1.0 for k in ks]
        if not stable[0]:
            return 0.0
        if all(stable):
            return hi
        i = stable.index(False)
        a, b = ks[i - 1], ks[i]
        for _ in range(40):
            m = math.sqrt(a * b)
            if self.radius(m, bv, delay) < 1.0:
                a = m
            else:
                b = m
        return float(a)

    def min_damping(self, k_e: float, hi: float) -> float | None:
        """Smallest b_v in [0, hi] [N s/m] that makes the loop stable at ``k_e`` (None if none)."""
        if self.radius(k_e, 0.0) < 1.0:
            return 0.0
        grid = np.linspace(0.0, hi, 65)[1:]
        ok = [b for b in grid if self.radius(k_e, b) < 1.0]
        if not ok:
            return None
        a, b = 0.0, float(ok[0])
        for _ in range(40):
            m = 0.5 * (a + b)
            if self.radius(k_e, m) < 1.0:
                b = m
            else:
                a = m
        return b

    def max_damping(self, k_e: float, delay: float | None = None, hi: float = 1e7) -> float:
        """Largest virtual damping b_v [N s/m] stable at ``k_e`` (-1 if even 0 is not)."""
        if self.radius(k_e, 0.0, delay) >= 1.0:
            return -1.0
        if self.radius(k_e, hi, delay) < 1.0:
            return hi
        a, b = 0.0, 1.0
        while self.radius(k_e, b, delay) < 1.0:
            a, b = b, b * 2.0
        for _ in range(50):
            m = 0.5 * (a + b)
            if self.radius(k_e, m, delay) < 1.0:
                a = m
            else:
                b = m
        return a


def loop_model(cfg) -> LoopModel:
    """The :class:`LoopModel` of ``semiactive check`` for ``cfg``: configured plant, gains,
    integrator and mean loop delay (:func:`loop_delay_cycles`); environment damping of a
    Kelvin-Voigt wall (0 for Hunt-Crossley, whose damping vanishes at the surface)."""
    c = cfg.controller
    return LoopModel(cfg.simulation.plant, c.mass, c.kp2, c.bf, 1.0 / cfg.trial.rate_hz,
                     loop_delay_cycles(cfg), c.velocity_source,
                     cfg.environment.damping if cfg.environment.model == "kelvin-voigt"
                     else 0.0, c.integrator)


def loop_delay_spread(cfg) -> float:
    """Half the range [periods] of the loop delay around its mean for one run: the sensor
    sample's age (one sensor period) and, for the speedL plant, the wait for the robot's
    next tick (one tick) are fixed by the run's phases when the periods are commensurate,
    so one run sees a delay anywhere in ``mean +/- spread``, not the mean."""
    spread = 0.5 / cfg.sensor.rate_hz
    if cfg.simulation.plant == "speedl":
        spread += 0.5 * cfg.robot_period()
    return spread * cfg.trial.rate_hz


@dataclass(frozen=True)
class Condition:
    name: str
    holds: bool
    detail: str


def paper_conditions(mass, kp1, kp2, bf, lam, k_e, x_fd) -> list[Condition]:
    """The paper's continuous-time conditions at the set point and at impact."""
    out = []
    m12 = 1.0 + bf - 2.0 * mass
    out.append(Condition("eq. (12) at the set point: 1 + b_f - 2M > 0", m12 > 0,
                         f"1 + b_f - 2M = {m12:.4g}"))
    m12i = 1.0 + bf + lam * x_fd - 2.0 * mass
    out.append(Condition("eq. (12) at impact: 1 + b_f + lambda x_fd - 2M > 0", m12i > 0,
                         f"= {m12i:.4g}"))
    out.append(Condition("eq. (14): b_f >= M (V_f decreasing at the set point)", bf >= mass,
                         f"b_f - M = {bf - mass:.4g}"))
    rhs = (kp2 + 1.0) + (bf + lam * x_fd) + 2.0 * kp2 * k_e + kp2 * k_e * k_e
    out.append(Condition("eq. (42): kp1 <= (kp2+1) + b_f + lambda x_fd + 2 kp2 k_e + kp2 k_e^2",
                         kp1 <= rhs, f"kp1 = {kp1:.4g}, rhs = {rhs:.4g}"))
    out.append(Condition("section 5.1: lambda |x - x_fd| >= M - b_f at impact",
                         lam * x_fd >= mass - bf, f"lambda x_fd = {lam * x_fd:.4g}, "
                         f"M - b_f = {mass - bf:.4g}"))
    return out


@dataclass(frozen=True)
class Analysis:
    """Result of :func:`analyse`."""

    k_e: float
    x_fd: float
    delay: float
    bv_impact: float
    radius_setpoint: float
    radius_impact: float
    max_stiffness_setpoint: float
    max_stiffness_impact: float
    max_bv: float
    radius_by_delay: dict
    conditions: list
    bv_needed: float | None     # smallest b_v that stabilises the set point (0 if b_f does)
    ripple_N: float | None      # force ripple the semi-active term allows: k_e b_v,needed / lambda

    @property
    def verdict(self) -> str:
        """``stable``; ``bounded`` (the linearised set point is unstable with b_f alone, but
        the semi-active term, which grows with |x - x_fd|, stabilises the loop once the
        oscillation reaches ``b_needed / lambda``: a limit cycle whose force ripple is within
        the 5 % settling band); or ``unstable``."""
        if self.radius_impact >= 1.0:
            return "unstable"
        if self.radius_setpoint < 1.0:
            return "stable"
        if self.ripple_N is not None and self.ripple_N <= 0.05 * self.force_setpoint:
            return "bounded"
        return "unstable"

    force_setpoint: float = 0.0

    @property
    def stable(self) -> bool:
        return self.verdict != "unstable"


def analyse(cfg, k_e: float | None = None) -> Analysis:
    """Analyse the configured gains against stiffness ``k_e`` (default: the environment's
    secant stiffness at F_d) with the environment damping as configured."""
    from semiactive.worlds.sim import truth_stiffness

    c = cfg.controller
    k = truth_stiffness(cfg) if k_e is None else k_e
    x_fd = c.force_setpoint / k
    model = loop_model(cfg)
    # the controller caps b_v at bv_limit as well as bv_max (control.gains_from_config)
    bv_imp = min(c.lam * x_fd, c.bv_max, bv_limit(c.mass, c.bf, cfg.trial.rate_hz,
                                                  c.integrator))
    needed = model.min_damping(k, bv_imp) if c.lam > 0 else (
        0.0 if model.radius(k, 0.0) < 1.0 else None)
    ripple = None if needed is None else (0.0 if needed == 0.0 else k * needed / c.lam)
    by_delay = {d: (model.radius(k, 0.0, d), model.radius(k, bv_imp, d)) for d in (0, 1, 2)}
    return Analysis(
        k_e=k, x_fd=x_fd, delay=model.delay, bv_impact=bv_imp,
        radius_setpoint=model.radius(k, 0.0), radius_impact=model.radius(k, bv_imp),
        max_stiffness_setpoint=model.max_stiffness(0.0),
        max_stiffness_impact=model.max_stiffness(bv_imp),
        max_bv=model.max_damping(k),
        radius_by_delay=by_delay,
        conditions=paper_conditions(c.mass, c.kp1, c.kp2, c.bf, c.lam, k, x_fd),
        bv_needed=needed, ripple_N=ripple, force_setpoint=c.force_setpoint)


def format_analysis(a: Analysis, cfg) -> str:
    """Human-readable report for ``semiactive check``."""
    c = cfg.controller
    lines = [f"gains: M={c.mass:g} kp1={c.kp1:g} kd={c.kd:g} kp2={c.kp2:g} b_f={c.bf:g} "
             f"lambda={c.lam:g} bv_max={c.bv_max:g} F_d={c.force_setpoint:g} N",
             f"environment: k_e={a.k_e:.6g} N/m (secant at F_d), x_fd={a.x_fd:.4g} m; "
             f"plant {cfg.simulation.plant}, {cfg.trial.rate_hz:g} Hz, "
             f"loop delay {a.delay:.2f} cycle(s), velocity {c.velocity_source}, "
             f"{c.integrator} admittance step",
             "paper's conditions (continuous time):"]
    for cond in a.conditions:
        lines.append(f"  [{'ok' if cond.holds else 'NO'}] {cond.name}  ({cond.detail})")
    lines.append("discrete-time loop (spectral radius, < 1 is stable):")
    lines.append(f"  at the set point (b_v = 0):       {a.radius_setpoint:.4f}")
    lines.append(f"  at impact (b_v = {a.bv_impact:.4g} N s/m): {a.radius_impact:.4f}")
    for d, (r0, r1) in a.radius_by_delay.items():
        lines.append(f"  with {d} cycle(s) of delay: set point {r0:.4f}, impact {r1:.4f}")
    lines.append(f"  largest k_e stable at the set point: {a.max_stiffness_setpoint:.4g} N/m; "
                 f"at impact: {a.max_stiffness_impact:.4g} N/m")
    mb = ("none (unstable even at b_v = 0)" if a.max_bv < 0 else
          "no limit found up to 1e+07 N s/m" if a.max_bv >= 1e7 else f"{a.max_bv:.4g} N s/m")
    lines.append(f"  largest b_v keeping the loop stable at k_e: {mb}")
    if a.radius_setpoint >= 1.0:
        if a.bv_needed is None:
            lines.append("  no b_v up to the impact value stabilises the set point")
        else:
            lines.append(f"  b_f alone does not hold the set point; b_v >= {a.bv_needed:.4g} N s/m "
                         f"does: limit cycle with force ripple ~{a.ripple_N:.3g} N")
    limits = imposed_limits(cfg)
    lines.append("limits the code imposes on configured values:" if limits else
                 "limits the code imposes on configured values: none")
    for lim in limits:
        lines.append(f"  {lim.key}: configured {lim.configured:.6g}, used {lim.used:.6g} "
                     f"({lim.why})")
    failed = [c.name for c in a.conditions if not c.holds]
    lines.append(f"linear verdict: {a.verdict.upper()} for the configured environment "
                 "(discrete-time loop); " + (f"paper conditions that fail: {'; '.join(failed)}"
                                             if failed else "every paper condition holds"))
    return "\n".join(lines)


def failed_conditions(cfg) -> list[str]:
    """The paper's conditions (:func:`paper_conditions`) that the configured gains fail
    against the configured environment, each as ``"name (detail)"``; empty if all hold.
    For ``run``'s plan, before the operator confirms."""
    return [f"{c.name} ({c.detail})" for c in analyse(cfg).conditions if not c.holds]

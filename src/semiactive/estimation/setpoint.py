"""The force set point position x_fd = F_d / k_hat (Wang et al. 2020, section 5: "x_fd is
calculated as x_fd = F_d / k_e") and its guards, plus the Hunt-Crossley secant stiffness.
"""

from __future__ import annotations

import math

from semiactive.estimation.estimate import Estimate
from semiactive.numeric.elementwise import SCALAR, Elementwise, elementwise

__all__ = ["SetPoint", "safe_x_fd", "secant_stiffness_hc", "set_point", "set_point_of"]


def _finite_pos(v: object) -> bool:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return math.isfinite(f) and f > 0.0


class SetPoint:
    """The set point rule of a trial, its bounds checked once: :meth:`x_fd` is
    :func:`safe_x_fd`, :meth:`__call__` the controller's ``x_fd`` (:func:`set_point`).
    force_setpoint: F_d [N]; k_prior, k_min, k_max [N/m] as in :func:`safe_x_fd`."""

    __slots__ = ("fd", "lo", "hi", "fallback")

    def __init__(self, force_setpoint: float, k_prior: float, k_min: float, k_max: float
                 ) -> None:
        lo = float(k_min) if _finite_pos(k_min) else None
        hi = float(k_max) if _finite_pos(k_max) else None
        if lo is not None and hi is not None and lo > hi:
            lo = hi
        k = float(k_prior) if _finite_pos(k_prior) else (lo if lo is not None else hi)
        self.lo = -math.inf if lo is None else lo
        self.hi = math.inf if hi is None else hi
        self.fallback = None if k is None else min(max(k, self.lo), self.hi)
        self.fd = float(force_setpoint) if _finite_pos(force_setpoint) else None

    def x_fd(self, estimate: Estimate) -> float:
        """x_fd = F_d / k [m] (:func:`safe_x_fd`)."""
        fd = self.fd
        if fd is None:
            return 0.0
        k = getattr(estimate, "k", math.nan) if getattr(estimate, "trusted", False) is True \
            else math.nan
        if isinstance(k, (int, float)) and not isinstance(k, bool) and 0.0 < k < math.inf:
            k = min(max(float(k), self.lo), self.hi)
        else:
            k = self.fallback
            if k is None:
                return 0.0
        x_fd = fd / k
        return x_fd if x_fd < math.inf else 0.0

    def __call__(self, estimate: Estimate) -> float:
        """The controller's x_fd [m] (:func:`set_point`)."""
        if self.fd is None or self.fallback is None:
            x0 = estimate.x0 if estimate.trusted and math.isfinite(estimate.x0) else 0.0
            return max(0.0, x0 + self.x_fd(estimate))
        return set_point_of.scalar(estimate.k, estimate.x0, estimate.trusted is True, self)


@elementwise
def set_point_of(k, x0, trusted, sp: SetPoint, xp: Elementwise = SCALAR):
    """The controller's x_fd [m] from an estimate's stiffness ``k`` [N/m], surface offset
    ``x0`` [m] and trust, under the rule ``sp`` (F_d and the stiffness bounds valid):
    ``max(0, x0 + F_d / k)``, with ``k`` clamped to the bounds when trusted, finite and > 0
    (else the prior), ``x0`` only when trusted and finite. Elementwise."""
    usable = trusted & (k > 0.0) & (k < math.inf)
    k = xp.where(usable, xp.clip(k, sp.lo, sp.hi), sp.fallback)
    return xp.maximum(0.0, xp.where(trusted & xp.isfinite(x0), x0, 0.0) + sp.fd / k)


def safe_x_fd(
    estimate: Estimate, force_setpoint: float, k_prior: float, k_min: float, k_max: float
) -> float:
    """Desired penetration x_fd = F_d / k [m]; always finite and >= 0, never raises.

    Rule: the stiffness used is
      * ``estimate.k`` clamped to [k_min, k_max] if the estimate is trusted and k is finite
        and > 0;
      * otherwise (untrusted, nan/inf, k <= 0) ``k_prior`` clamped to [k_min, k_max].
    Invalid bounds (non-finite, <= 0) are ignored (k_min > k_max: k_max wins); an invalid
    prior is replaced by the valid bound(s) (k_min, else k_max). If no positive finite k is
    available, or F_d is not finite and > 0, or the quotient is not finite, returns 0.0.

    Why this is safe: in the controller (eq. 7, 9) x_fd only enters the semi-active
    damping b_v = min(lambda |x - x_fd|, bv_max) >= 0, so any finite x_fd >= 0 changes the
    shape of the damping, never its sign; the equilibrium force is set by
    F_d + kp2 (F_d - F), not by x_fd. A wrong k costs transient performance (damping
    vanishing at the wrong depth), not stability or the steady force.
    """
    try:
        return SetPoint(force_setpoint, k_prior, k_min, k_max).x_fd(estimate)
    except (TypeError, ValueError, AttributeError, ZeroDivisionError, OverflowError):
        return 0.0


def set_point(estimate: Estimate, force_setpoint: float, k_prior: float, k_min: float,
              k_max: float) -> float:
    """The controller's ``x_fd`` [m] for an estimate: ``max(0, x0 + safe_x_fd(...))`` with the
    estimate's surface offset ``x0`` [m] once it is trusted and finite (else 0): the
    controller aims at ``x0_hat + F_d / k_hat``."""
    return SetPoint(force_setpoint, k_prior, k_min, k_max)(estimate)


def secant_stiffness_hc(k: float, n: float, force: float) -> float:
    """Secant stiffness F / x [N/m] of the Hunt-Crossley spring F = k x^n at force F [N].

    x = (F / k)^(1/n), so F / x = k^(1/n) F^(1 - 1/n). k [N/m^n] > 0, n > 0, F > 0;
    raises ValueError otherwise. For n = 1 returns k.
    """
    if not (_finite_pos(k) and _finite_pos(n) and _finite_pos(force)):
        raise ValueError("k, n and force must be finite and > 0")
    x = (force / k) ** (1.0 / n)
    return force / x


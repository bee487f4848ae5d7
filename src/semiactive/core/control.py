"""The paper's hybrid controller and the admittance step (pure: numbers in, numbers out).

One contact axis. ``x`` is the position along the axis [m] with ``x = 0`` at the (estimated)
surface and ``x > 0`` penetration; ``xdot`` [m/s]; forces [N] are positive when the tool
pushes into the surface.

* Free motion, eq. (3) top (resolved acceleration):
  ``F_c = M xdd_d + kp1 (x_d - x) + kd (xdot_d - xdot)``.
* Contact, eq. (3) bottom with the damping of eq. (9):
  ``F_c = F_d + kp2 (F_d - F) - (b_f + b_v) xdot`` with the virtual semi-active damping of
  eq. (7), ``b_v = min(lambda |x - x_fd|, b_v,max)``; ``lambda = 0`` gives controller (3).
* Admittance step of the UR10 experiments: ``xdd = (F_c - F_e) / M``, integrated once per
  control period ``T`` into the commanded TCP speed ``v`` along the axis
  (:func:`admittance_step`, ``controller.integrator``):

  - ``explicit`` (forward Euler): ``v+ = v + T/M (F_c - F_e)`` with the damping term of
    ``F_c`` evaluated at the current speed ``v``. In contact the velocity update alone is
    ``v+ = (1 - T b/M) v + ...`` with ``b = b_f + b_v``: monotone while ``T b/M <= 1``,
    oscillating in sign beyond, divergent beyond 2.
  - ``semi-implicit``: the damping term is evaluated at the new speed ``v+``,
    ``v+ = (v + T/M (F_d + kp2 (F_d - F) - F_e)) / (1 + T (b_f + b_v) / M)`` in contact
    (and ``kd`` likewise in free motion); the factor ``1 / (1 + T b/M)`` lies in (0, 1]
    for every ``b >= 0``, so the update is monotone for any damping.

Every function here is elementwise: floats or numpy arrays of equal shape (the batch
simulator, :mod:`semiactive.analysis.batch`, runs many gain sets through the same code).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import numpy as np

from semiactive.numeric.elementwise import ARRAY, SCALAR, Elementwise, elementwise

#: ``controller.integrator`` choices (see the module docstring)
EXPLICIT = "explicit"
SEMI_IMPLICIT = "semi-implicit"
INTEGRATORS = (EXPLICIT, SEMI_IMPLICIT)

Num = TypeVar("Num", float, np.ndarray)


@elementwise
def semi_active_damping(x: float, x_fd: float, lam: float, bv_max: float,
                        in_contact: bool, xp: Elementwise | None = None) -> float:
    """Virtual damping b_v [N s/m], eq. (7): ``min(lambda |x - x_fd|, bv_max)`` in contact, else 0.

    x, x_fd: penetration and its force set point [m]; lam: lambda [N s/m^2]; bv_max [N s/m].
    Floats, or numpy arrays of any of the arguments (elementwise; ``in_contact`` then may be
    a boolean array); ``xp``: the namespace (default: arrays if any argument is one).
    """
    if xp is None:
        xp = ARRAY if any(isinstance(a, np.ndarray) for a in (x, x_fd, lam, bv_max, in_contact)) \
            else SCALAR
    return xp.where(in_contact, xp.minimum(lam * abs(x - x_fd), bv_max), 0.0)


def bv_limit(mass: float, bf: Num, rate_hz: float, integrator: str) -> Num:
    """Largest virtual damping b_v [N s/m] the admittance velocity update itself tolerates.

    From the update's own eigenvalue (the loop of
    :func:`semiactive.analysis.stability.admittance_matrix` as ``k_e -> 0``), with
    ``b = b_f + b_v`` and ``g = T/M``:

    * explicit: ``1 - g b``; the update stays monotone (no sign reversal of the speed
      command from one cycle to the next) while ``g b <= 1``, so ``b_v <= M/T - b_f``
      (it would diverge beyond ``2M/T - b_f``);
    * semi-implicit: ``1 / (1 + g b)`` in (0, 1] for every ``b >= 0``: no limit (``inf``).

    The loop with the environment and the delay has its own, stiffness-dependent limit:
    ``semiactive check`` reports it; this one does not depend on anything the controller
    cannot know. mass [kg], bf [N s/m] (float or array, elementwise), rate_hz: control
    rate 1/T [Hz].
    """
    if integrator == SEMI_IMPLICIT:
        return np.full(np.shape(bf), math.inf) if isinstance(bf, np.ndarray) else math.inf
    if integrator != EXPLICIT:
        raise ValueError(f"controller.integrator: unknown {integrator!r}")
    if isinstance(bf, np.ndarray):
        return np.maximum(0.0, mass * rate_hz - bf)
    return max(0.0, mass * rate_hz - bf)


def free_motion_force(mass: float, kp1: float, kd: float, x: float, xdot: float,
                      x_d: float, xdot_d: float, xdd_d: float) -> float:
    """Eq. (3) top: ``M xdd_d + kp1 (x_d - x) + kd (xdot_d - xdot)`` [N]."""
    return mass * xdd_d + kp1 * (x_d - x) + kd * (xdot_d - xdot)


def contact_force_command(force_setpoint: float, kp2: float, bf: float, bv: float,
                          force: float, xdot: float) -> float:
    """Eq. (9) bottom: ``F_d + kp2 (F_d - F) - (b_f + b_v) xdot`` [N]."""
    return force_setpoint + kp2 * (force_setpoint - force) - (bf + bv) * xdot


def admittance_step(v: Num, f_c: Num, f_e: Num, mass: float, dt: float, damping: Num = 0.0,
                    integrator: str = EXPLICIT) -> Num:
    """One admittance update of the commanded axis speed ``v`` [m/s] over ``dt`` [s].

    f_c: the control law's force [N] with its damping term ``-damping * v`` evaluated at the
    current command ``v`` (what :meth:`HybridController.force` returns with
    ``xdot = v``); f_e: the contact force [N]; mass: M [kg]; damping [N s/m]: the
    coefficient of ``-xdot`` in ``f_c`` (``b_f + b_v`` in contact, ``kd`` in free motion).

    * explicit: ``v + dt (f_c - f_e) / M`` (``damping`` unused; exact for constant forces);
    * semi-implicit: the damping term moved to the new speed,
      ``(v + dt (f_c + damping v - f_e) / M) / (1 + dt damping / M)``.

    Floats or numpy arrays (elementwise).
    """
    if integrator == EXPLICIT:
        return v + dt * (f_c - f_e) / mass
    if integrator == SEMI_IMPLICIT:
        return (v + dt * (f_c + damping * v - f_e) / mass) / (1.0 + dt * damping / mass)
    raise ValueError(f"controller.integrator: unknown {integrator!r}")


def integrated_force(f_c: Num, damping: Num, v: Num, v_new: Num, integrator: str) -> Num:
    """The command force [N] the admittance step actually integrated, so that
    ``v_new = v + dt (F - f_e) / M`` holds for either integrator: explicit ``f_c``;
    semi-implicit ``f_c - damping (v_new - v)``, i.e. the law's damping term at the new speed
    (``F_d + kp2 (F_d - F) - (b_f + b_v) v_new`` in contact). This is the F_c to log, and the
    force a force-driven plant (``simulation.plant: paper``) must receive for its speed to
    stay the one the damping term uses. Elementwise."""
    if integrator == SEMI_IMPLICIT:
        return f_c - damping * (v_new - v)
    return f_c


@dataclass(frozen=True)
class Gains:
    """Gains of eq. (3)/(7)/(9); units as in :class:`semiactive.config.ControllerConfig`."""

    mass: float
    kp1: float
    kd: float
    kp2: float
    bf: float
    lam: float
    bv_max: float
    force_setpoint: float
    integrator: str = EXPLICIT


class ImposedLimit(NamedTuple):
    """A configured value the code does not use as configured: ``key`` (dotted config key),
    the value ``configured``, the value ``used`` and ``why``."""

    key: str
    configured: float
    used: float
    why: str


def imposed_limits(cfg) -> list[ImposedLimit]:
    """Every limit the code imposes on a configured value (empty when everything is used as
    configured): ``semiactive check`` prints them and the trial records them in trial.json.

    * ``controller.bv_max``: capped at :func:`bv_limit` for the configured integrator;
    * ``learning.z0[0]`` (and ``learning.stiffness`` for ``method: fixed``): the stiffness
      x_fd uses is clamped to ``[learning.k_min, learning.k_max]``
      (:func:`semiactive.estimation.estimators.safe_x_fd`);
    * ``safety.stale_periods``: the stale time is never below as many sensor periods nor
      :data:`semiactive.core.supervisor.STALE_FLOOR` (see ``Limits.from_config``).
    """
    from semiactive.core.supervisor import Limits

    c = cfg.controller
    out = []
    cap = bv_limit(c.mass, c.bf, cfg.trial.rate_hz, c.integrator)
    if c.bv_max > cap:
        out.append(ImposedLimit(
            "controller.bv_max", c.bv_max, cap,
            f"{c.integrator} admittance update: T (b_f + b_v) / M <= 1 keeps it monotone, "
            f"so b_v <= M/T - b_f = {cap:.6g} N s/m (semi-implicit has no such limit)"))
    lc = cfg.learning
    fixed = [("learning.z0[0]", float(lc.z0[0]), "prior")]
    if lc.method == "fixed" and lc.stiffness is not None:
        fixed.append(("learning.stiffness", float(lc.stiffness), "fixed"))
    for key, k, what in fixed:
        used = min(max(k, lc.k_min), lc.k_max)
        if used != k:
            out.append(ImposedLimit(key, k, used, f"the {what} stiffness for x_fd = F_d / k is "
                                    f"clamped to [learning.k_min, learning.k_max]"))
    stale_cfg = cfg.safety.stale_periods / cfg.trial.rate_hz
    stale = Limits.from_config(cfg).stale_time
    if stale > stale_cfg:
        out.append(ImposedLimit(
            "safety.stale_periods", stale_cfg, stale,
            f"sensor_stale after {stale:.4g} s, not {stale_cfg:.4g} s: never less than "
            f"{cfg.safety.stale_periods} sensor periods nor 15 ms"))
    return out


def gains_from_config(cfg) -> Gains:
    """The gains the controller uses: the configured ones, with ``bv_max`` capped at
    :func:`bv_limit` (reported by :func:`imposed_limits`)."""
    c = cfg.controller
    bv_max = min(c.bv_max, bv_limit(c.mass, c.bf, cfg.trial.rate_hz, c.integrator))
    return Gains(c.mass, c.kp1, c.kd, c.kp2, c.bf, c.lam, bv_max, c.force_setpoint,
                 c.integrator)


@dataclass(frozen=True)
class ControlOutput:
    """What one controller evaluation produced."""

    f_c: float     # commanded force [N]
    bv: float      # virtual damping used [N s/m]
    in_contact: bool
    damping: float = 0.0  # coefficient of -xdot in f_c [N s/m] (b_f + b_v, or kd)


class HybridController:
    """Switching controller of eq. (3)/(9): position control in free motion, force control
    with semi-active damping in contact. Stateless apart from the gains."""

    def __init__(self, gains: Gains) -> None:
        self.gains = gains

    def force(self, in_contact: bool, x: float, xdot: float, force: float, x_fd: float,
              x_d: float = 0.0, xdot_d: float = 0.0, xdd_d: float = 0.0) -> ControlOutput:
        """Commanded force F_c [N] for the current mode.

        in_contact: mode (decided by the caller's contact detector); x, xdot: position along the
        axis relative to the surface [m] and its rate [m/s]; force: measured contact force [N];
        x_fd: force set point position [m]; x_d, xdot_d, xdd_d: free-motion reference.
        """
        g = self.gains
        if in_contact:
            bv = semi_active_damping(x, x_fd, g.lam, g.bv_max, True)
            return ControlOutput(contact_force_command(g.force_setpoint, g.kp2, g.bf, bv,
                                                       force, xdot), bv, True, g.bf + bv)
        return ControlOutput(free_motion_force(g.mass, g.kp1, g.kd, x, xdot, x_d, xdot_d, xdd_d),
                             0.0, False, g.kd)


@dataclass(frozen=True)
class Reference:
    """Free-motion reference sample: position [m], speed [m/s], acceleration [m/s^2]."""

    x: float
    v: float
    a: float


def approach_reference(t: float, x_start: float, speed: float, accel: float) -> Reference:
    """Trapezoid-start approach toward the surface: accelerate at ``accel`` [m/s^2] from rest
    at ``x_start`` [m] until ``speed`` [m/s], then cruise. ``accel = 2``, large ``speed`` gives
    the paper's ``x_d = t^2 - 1`` from ``x_start = -1``."""
    if t <= 0.0:
        return Reference(x_start, 0.0, 0.0)
    t_ramp = speed / accel
    if t < t_ramp:
        return Reference(x_start + 0.5 * accel * t * t, accel * t, accel)
    return Reference(x_start + 0.5 * accel * t_ramp * t_ramp + speed * (t - t_ramp), speed, 0.0)


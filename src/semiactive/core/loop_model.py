"""The sampled contact loop as a linear model (pure: numbers in, numbers out), for the
stability analysis (:mod:`semiactive.analysis.stability`) and for the damping schedule that
places its poles (:mod:`semiactive.core.schedule`).

The contact law linearised at a damping ``b``, sampled at the control period ``T`` with a
fractional loop delay of ``d`` periods, against a Kelvin-Voigt environment ``(k_e, b_e)``;
stable when the spectral radius of the closed-loop matrix is below 1 (the matrices and their
states are in :func:`admittance_matrix` and :func:`paper_matrix`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from semiactive.config.rules import loop_delay
from semiactive.core.control import EXPLICIT, SEMI_IMPLICIT

__all__ = ["admittance_matrix", "loop_delay_cycles", "paper_matrix", "spectral_radius"]


def loop_delay_cycles(cfg) -> float:
    """Mean loop delay in control periods (fractional) for the configured plant and sensor:
    :func:`semiactive.config.rules.loop_delay` (sensor latency + low-pass time constant + half
    a sample period; speedL plant: transport delay + half a robot tick) over the period."""
    return loop_delay(cfg) * cfg.trial.rate_hz


def admittance_matrix(mass: float, kp2: float, damping: float, k_e: float, b_e: float,
                      period: float, delay: float, velocity_source: str = "command",
                      integrator: str = EXPLICIT) -> np.ndarray:
    """Closed-loop matrix of the speedL admittance loop.

    ``u_n`` is the speed command sent at cycle ``n`` (the admittance velocity just updated
    from the force ``F_n``): explicit ``u_n = u_{n-1} + T/M [(1 + kp2)(F_d - F_n) - b w_n]``;
    semi-implicit (``w = u``, the command) ``u_n = (u_{n-1} + T/M (1 + kp2)(F_d - F_n)) /
    (1 + T b / M)``.
    With ``delay = d + alpha`` periods (``0 <= alpha < 1``) the command sent at ``t_j`` acts
    from ``t_j + delay T``, so over ``[t_n, t_{n+1}]`` the robot moves at ``u_{n-d-1}`` for
    ``alpha T`` and at ``u_{n-d}`` for the rest (a fractional delay, exact for a
    piecewise-constant speed); its speed at ``t_n`` is ``u_{n-d-1}``.
    State ``[x_n, u_{n-1}, ..., u_{n-d-1}]``.
    """
    d = int(math.floor(delay))
    alpha = delay - d
    n = 2 + d

    def iu(j: int) -> int:          # index of u_{n-j}, j >= 1
        return j

    g = period / mass
    # row giving u_n from the state at n
    ru = np.zeros(n)
    ru[iu(1)] += 1.0
    ru[0] -= g * (1.0 + kp2) * k_e
    ru[iu(d + 1)] -= g * (1.0 + kp2) * b_e
    if integrator == SEMI_IMPLICIT:
        if velocity_source != "command":
            raise ValueError("the semi-implicit integrator needs velocity_source 'command'")
        ru /= 1.0 + g * damping
    elif integrator == EXPLICIT:
        ru[iu(1) if velocity_source == "command" else iu(d + 1)] -= g * damping
    else:
        raise ValueError(f"unknown integrator {integrator!r}")
    A = np.zeros((n, n))
    A[0, 0] = 1.0
    A[0, iu(d + 1)] += period * alpha
    if d == 0:
        A[0] += period * (1.0 - alpha) * ru
    else:
        A[0, iu(d)] += period * (1.0 - alpha)
    A[iu(1)] = ru
    for j in range(2, d + 2):       # shift register: new u_{n+1-j} = old u_{n-(j-1)}
        A[iu(j), iu(j - 1)] = 1.0
    return A


def paper_matrix(mass: float, kp2: float, damping: float, k_e: float, b_e: float,
                 period: float, delay: int) -> np.ndarray:
    """Closed loop of the force-driven mass under ZOH, state ``[x, xdot, F_c history]``."""
    Ac = np.array([[0.0, 1.0], [-k_e / mass, -b_e / mass]])
    Bc = np.array([[0.0], [1.0 / mass]])
    M = np.zeros((3, 3))
    M[:2, :2] = Ac
    M[:2, 2:] = Bc
    E = expm(M * period)
    Ad, Bd = E[:2, :2], E[:2, 2]
    # F_c = const - K s with s the state d periods old; F measured = k_e x + b_e xdot
    K = np.array([kp2 * k_e, kp2 * b_e + damping])
    n = 2 + 2 * delay
    A = np.zeros((n, n))
    A[:2, :2] = Ad
    if delay == 0:
        A[:2, :2] -= np.outer(Bd, K)
    else:
        # states: s_n, s_{n-1}, ..., s_{n-d}
        A[:2, 2 * delay:2 * delay + 2] -= np.outer(Bd, K)
        for j in range(1, delay + 1):
            A[2 * j:2 * j + 2, 2 * (j - 1):2 * j] = np.eye(2)
    return A


def spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))

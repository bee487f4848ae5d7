"""Theorem 1 of Wang et al. 2020 (section 3.2, Appendix I), items 1 and 2, in continuous time.

The hybrid system (9) is integrated here, not sampled: ``scipy.integrate.solve_ivp`` (DOP853,
rtol 1e-11, atol 1e-14) with the surface ``x = 0`` as a terminal event, a new segment per mode.

System. Plant eq. (1) with b = 0 (``M xdd = F_c - F``), Kelvin-Voigt wall eq. (2) as written
(``F = k_e x + b_e xdot`` for ``x >= 0``, not clipped at 0), ``x_fd = F_d / k_e`` (eq. 5):

* free motion ``x < 0``, eq. (3) top: ``F_c = M xdd_d + kp1 (x_d - x) + kd (xdot_d - xdot)``;
  before the first contact ``x_d = -v T_a + v t`` (start at rest at ``x_d(0)``, so V_p starts
  at ``1/2 M v^2``); after a bounce the target is ``x_fd`` at rest, as Appendix I takes it;
* contact ``x >= 0``, eq. (9) bottom: ``F_c = F_d + kp2 (F_d - F) - (b_f + lambda|x - x_fd|) xdot``
  (the restoring sign of the force error; ``kp2 (F - F_d)`` would be positive feedback).

Notation of (10)-(11). Eq. (40) sets ``Delta x = -x_fd`` and ``Delta F = -F_d`` on the surface,
so in V_f ``q = Delta x = x - x_fd`` and ``f = Delta F = F - F_d = k_e q + b_e v`` (``v = xdot``).
In V_p, ``e = x - x_d`` (V_p is even in it).

Position mode (item 1, item 2). ``M edd = -kp1 e - kd edot`` so ``dV_p/dt = -kd edot^2``
exactly: eq. (13) holds, and ``1/2 min(M, kp1) |z|^2 <= V_p <= 1/2 max(M, kp1) |z|^2``.

Force mode. With ``s = |q|``, ``b_s = b_f + lambda s``, ``K = (1 + kp2) k_e`` and
``D = (1 + kp2) b_e + b_s`` the contact law is a spring-damper about x_fd: ``M vdot = -K q - D v``.

* Item 1: ``V_f = 1/2 z^T P(s) z``, ``z = (q, v)``, ``P11 = kp2 + 1 + b_s + 2 kp2 k_e +
  kp2 k_e^2``, ``P12 = M + kp2 b_e (1 + k_e)``, ``P22 = M + kp2 b_e^2``. The second form of (11)
  shows P positive definite under (12); ``P(s) >= P(0)`` gives
  ``1/2 mu0 |z|^2 <= V_f <= 1/2 mu1 |z|^2 + 1/2 lambda |q|^3`` with mu0 <= mu1 the eigenvalues
  of P(0). Holds (eq. (12) is sufficient, not necessary).
* Item 2: along the trajectory ``qdot = v``, ``M vdot = -K q - D v``,
  ``fdot = k_e v + b_e vdot`` and ``d/dt (1/2 lambda |q| q^2) = 3/2 lambda |q| q v``, so

      dV_f/dt = M v vdot + M v^2 + M q vdot + (kp2 + 1 + b_s) q v + 1/2 lambda |q| q v
                + kp2 (fdot q + f v) + kp2 f fdot

  and substituting vdot and f, then collecting the v^2, q v and q^2 terms:

      dV_f/dt = a v^2 + c q v + d q^2,
      a = M - b_s - b_e + kp2 k_e b_e - kp2 b_e^2 D / M
      c = (kp2 - 1) k_e + kp2 k_e^2 + (1 + kp2)(1 - b_e) + lambda s / 2
          - kp2 b_e ((1 + k_e) D + b_e K) / M
      d = -K (1 + kp2 b_e (1 + k_e) / M)

  Eq. (14), ``(M - b_s) v^2 - q^2``, is what is left for kp2 = 0, k_e = 1, b_e = 0 and
  lambda = 0. In general the ``q v`` term does not cancel (for kp2 > 0 it is dominated by
  ``kp2 k_e^2``; V_f adds terms of different units, so the numbers depend on them: SI here),
  and ``dV_f/dt <= 0`` at every state with ``|q| = s`` holds iff ``a(s) <= 0``, ``d(s) <= 0``
  and ``c(s)^2 <= 4 a(s) d(s)`` (the true condition below). Eqs. (12) and (14) do not imply
  it: **the paper's item 2 in force mode is false** inside its own region, e.g. for its
  section 5.1 gains of Fig. 5 (b_f = 900) and for the shipped balloon gains; V_f rises along
  the true trajectories (``test_paper_eq14_does_not_make_V_f_non_increasing``). Where the true
  condition holds (kp2 = 0 on a 500 N/m wall, say), V_f is non-increasing. Appendix I's
  (43)-(49) (items 3-4) start from "V_p and V_f are nonincreasing", so they inherit the gap.

Tolerance: ``rise(V)``, the most V exceeds an earlier value in the same mode segment, is
allowed ``TOL = 1e-9`` of V at the segment's entry (rounding plus the integration error of
rtol 1e-11 on the state, about 1e-11 of V). Items 3 and 4 (at the switches) are not tested
here. The last test shows what none of this says about the sampled loop.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

from semiactive.analysis.stability import loop_model, paper_conditions
from semiactive.config import load
from semiactive.core.control import bv_limit
from semiactive.worlds.sim import simulate, truth_stiffness

TOL = 1e-9          # allowed rise of V in a mode segment, relative to V at the segment's entry


@dataclass(frozen=True)
class Loop:
    """Gains of controller (9) [SI] and the wall of eq. (2)."""

    M: float
    kp1: float
    kd: float
    kp2: float
    bf: float
    lam: float
    k_e: float
    b_e: float
    F_d: float = 10.0

    @property
    def x_fd(self) -> float:
        return self.F_d / self.k_e

    def in_region(self) -> bool:
        """Eq. (12) and the sign condition of (14) at every |x - x_fd| (lambda >= 0 only adds
        to b_f, so the set point, |x - x_fd| = 0, is the binding case)."""
        return self.lam >= 0 and 1.0 + self.bf - 2.0 * self.M > 0 and self.M - self.bf <= 0


@dataclass
class Segment:
    """One mode's stretch of a run, sampled at ``n`` times, with the solver's dense output.
    In position mode the target is ``x_d = x_0 + v_d t``."""

    mode: str                   # "position" | "force"
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    sol: object
    after_contact: bool
    x_0: float = 0.0
    v_d: float = 0.0


def run_hybrid(loop: Loop, speed: float, t_approach: float = 0.1, t_contact: float = 0.3,
               at_surface: bool = False, n: int = 1000) -> list[Segment]:
    """The hybrid system (9) from rest behind the approach ramp (or, ``at_surface``, from
    ``x = 0, xdot = speed`` into contact) until ``t_contact`` after the first contact."""
    M, g = loop.M, loop
    if at_surface:
        t0, y0, mode, touched, t_end = 0.0, np.array([0.0, speed]), "force", True, t_contact
    else:
        t0, y0, mode, touched, t_end = 0.0, np.array([-speed * t_approach, 0.0]), "position", \
            False, 5.0
    segs: list[Segment] = []
    kp1, kd, kp2, k_e, b_e, F_d, bf, lam, x_fd = (g.kp1, g.kd, g.kp2, g.k_e, g.b_e, g.F_d, g.bf,
                                                  g.lam, g.x_fd)
    while t0 < t_end and len(segs) < 40:
        if mode == "position":
            # x_d = x_0 + v_d t: the approach ramp, or x_fd at rest after the first contact
            x_0, v_d = (x_fd, 0.0) if touched else (-speed * t_approach, speed)

            def rhs(t, y, x_0=x_0, v_d=v_d):
                return [y[1], (kp1 * (x_0 + v_d * t - y[0]) + kd * (v_d - y[1])) / M]
        else:
            def rhs(t, y):
                F = k_e * y[0] + b_e * y[1]
                fc = F_d + kp2 * (F_d - F) - (bf + lam * abs(y[0] - x_fd)) * y[1]
                return [y[1], (fc - F) / M]

        def surface(t, y):
            return y[0]
        surface.terminal = True
        surface.direction = 1.0 if mode == "position" else -1.0
        sol = solve_ivp(rhs, (t0, t_end), y0, method="DOP853", rtol=1e-11, atol=1e-14,
                        events=surface, dense_output=True)
        t = np.linspace(sol.t[0], sol.t[-1], n)
        y = sol.sol(t)
        segs.append(Segment(mode, t, y[0], y[1], sol.sol, touched,
                            *((x_0, v_d) if mode == "position" else (0.0, 0.0))))
        if sol.status != 1:
            break
        t0, y0 = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
        y0[0] = 0.0
        if mode == "position" and not touched:
            touched, t_end = True, t0 + t_contact
        mode = "force" if mode == "position" else "position"
    return segs


def v_position(loop: Loop, e, ed):
    """Eq. (10) with e = x - x_d, ed = xdot - xdot_d."""
    return 0.5 * loop.M * ed**2 + 0.5 * loop.kp1 * e**2


def position_errors(seg: Segment):
    """(e, edot) along a position segment."""
    return seg.x - (seg.x_0 + seg.v_d * seg.t), seg.v - seg.v_d


def v_force(loop: Loop, x, v):
    """Eq. (11) at position x, speed v: Delta x = x - x_fd, Delta F = F - F_d with the wall's
    F = k_e x + b_e v (eq. 2)."""
    g = loop
    q, f = x - g.x_fd, g.k_e * x + g.b_e * v - g.F_d
    return (0.5 * g.M * v**2 + g.M * q * v + 0.5 * (g.kp2 + 1.0 + g.bf + g.lam * np.abs(q)) * q**2
            + g.kp2 * f * q + 0.5 * g.kp2 * f**2)


def dv_force_coefficients(loop: Loop, s):
    """(a, c, d) of ``dV_f/dt = a v^2 + c q v + d q^2`` at ``|q| = s`` (module docstring)."""
    g = loop
    bs = g.bf + g.lam * s
    K = (1.0 + g.kp2) * g.k_e
    D = (1.0 + g.kp2) * g.b_e + bs
    a = g.M - bs - g.b_e + g.kp2 * g.k_e * g.b_e - g.kp2 * g.b_e**2 * D / g.M
    c = ((g.kp2 - 1.0) * g.k_e + g.kp2 * g.k_e**2 + (1.0 + g.kp2) * (1.0 - g.b_e)
         + 0.5 * g.lam * s - g.kp2 * g.b_e * ((1.0 + g.k_e) * D + g.b_e * K) / g.M)
    d = -K * (1.0 + g.kp2 * g.b_e * (1.0 + g.k_e) / g.M)
    return a, c, d


def dv_force(loop: Loop, x, v):
    """The closed form of dV_f/dt at (x, v), and the sum of its terms' magnitudes (its
    rounding scale)."""
    q = x - loop.x_fd
    a, c, d = dv_force_coefficients(loop, np.abs(q))
    return a * v**2 + c * q * v + d * q**2, np.abs(a) * v**2 + np.abs(c * q * v) + np.abs(d) * q**2


def true_condition(loop: Loop, s_max: float) -> bool:
    """dV_f/dt <= 0 at every state with |x - x_fd| <= s_max (checked on a fine grid of s)."""
    a, c, d = dv_force_coefficients(loop, np.linspace(0.0, s_max, 2001))
    return bool(np.all(a <= 0) and np.all(d <= 0) and np.all(c * c <= 4.0 * a * d))


def p0(loop: Loop) -> np.ndarray:
    """P(0) of the module docstring: V_f = 1/2 z^T P(|q|) z, P(s) = P(0) + lambda s e1 e1^T."""
    g = loop
    return np.array([[g.kp2 + 1 + g.bf + 2 * g.kp2 * g.k_e + g.kp2 * g.k_e**2,
                      g.M + g.kp2 * g.b_e * (1 + g.k_e)],
                     [g.M + g.kp2 * g.b_e * (1 + g.k_e), g.M + g.kp2 * g.b_e**2]])


def rise(V: np.ndarray) -> float:
    """The most V exceeds an earlier value of itself (0 for a non-increasing sequence)."""
    return float(np.max(V - np.minimum.accumulate(V)))


# --- the sweep: five gain sets inside (12) and (14), two stiffnesses (the stiff one with and
# without wall damping), three approach speeds (the impact speed is about the approach's)
PAPER_FIG5 = Loop(1.0, 5000.0, 100.0, 100.0, 900.0, 0.0, 1e4, 20.0)      # section 5.1, Fig. 5
GAINS = {
    "paper Fig. 5 (b_f 900)": PAPER_FIG5,
    "paper_sim kp2 10, b_f 20": replace(PAPER_FIG5, kp2=10.0, bf=20.0, lam=3000.0),
    "balloon shipped": Loop(10.0, 1000.0, 10.0, 10.0, 100.0, 9e5, 500.0, 5.0),
    "balloon paper Table 2": Loop(10.0, 1000.0, 10.0, 10.0, 50.0, 2e4, 500.0, 5.0),
    # no force feedback: the only gains here that meet the true condition (on 500 N/m);
    # kp1 = 900 because (42) needs kp1 <= about 1 + b_f when kp2 = 0
    "kp2 0, b_f 900": replace(PAPER_FIG5, kp1=900.0, kp2=0.0, lam=3000.0),
}
WALLS = [(500.0, 5.0), (1e4, 0.0), (1e4, 20.0)]     # (k_e [N/m], b_e [N s/m])
SPEEDS = [0.03, 0.3, 2.0]


@functools.lru_cache(maxsize=1)
def sweep() -> list[tuple[str, Loop, float, list[Segment]]]:
    out = []
    for (name, g0), (k_e, b_e), speed in itertools.product(GAINS.items(), WALLS, SPEEDS):
        g = replace(g0, k_e=k_e, b_e=b_e)
        out.append((name, g, speed, run_hybrid(g, speed, t_contact=0.2)))
    return out


def force_summary(g: Loop, segs: list[Segment]):
    """(largest rise of V_f over TOL * V at entry, largest dV_f/dt [closed form], largest
    |x - x_fd| visited) over the force segments."""
    worst, dmax, s_max = 0.0, -np.inf, 0.0
    for seg in segs:
        if seg.mode != "force":
            continue
        V = v_force(g, seg.x, seg.v)
        worst = max(worst, rise(V) / (TOL * V[0]))
        dmax = max(dmax, float(np.max(dv_force(g, seg.x, seg.v)[0])))
        s_max = max(s_max, float(np.max(np.abs(seg.x - g.x_fd))))
    return worst, dmax, s_max


def test_the_sweep_is_inside_the_theorems_region_and_bounces():
    """Every gain set meets (12) and (14) at every |x - x_fd| and every condition of
    :func:`semiactive.analysis.stability.paper_conditions` (incl. (42)); every run touches
    the wall and some bounce, so both modes and both switches are exercised."""
    bounces = 0
    for name, g, _, segs in sweep():
        assert g.in_region(), name
        assert all(c.holds for c in paper_conditions(g.M, g.kp1, g.kp2, g.bf, g.lam, g.k_e,
                                                     g.x_fd)), name
        assert segs[0].mode == "position" and segs[1].mode == "force"
        bounces += sum(s.mode == "position" and s.after_contact for s in segs)
    assert bounces >= 4


def test_position_mode_V_p_is_positive_definite_and_non_increasing():
    """Items 1-2 in free motion (eqs. 10, 13): along every position segment of the sweep (the
    approach and every bounce) ``1/2 min(M, kp1) |z|^2 <= V_p <= 1/2 max(M, kp1) |z|^2`` with
    ``z = (x - x_d, xdot - xdot_d)``, V_p(0) = 0, and V_p never rises by more than TOL. Also
    checks V_p's decrease equals the integral of eq. (13), ``-kd edot^2`` (to 1e-6)."""
    n = 0
    for name, g, speed, segs in sweep():
        assert v_position(g, 0.0, 0.0) == 0.0
        for seg in segs:
            if seg.mode != "position":
                continue
            e, ed = position_errors(seg)
            V = v_position(g, e, ed)
            z2 = e**2 + ed**2
            assert np.all(V >= 0.5 * min(g.M, g.kp1) * z2 * (1 - 1e-12)), name
            assert np.all(V <= 0.5 * max(g.M, g.kp1) * z2 * (1 + 1e-12)), name
            assert rise(V) <= TOL * V[0], (name, speed, rise(V) / V[0])
            integral = simpson(-g.kd * ed**2, x=seg.t)
            assert abs((V[-1] - V[0]) - integral) <= 1e-6 * V[0], name
            n += 1
    assert n >= len(sweep()) + 4          # every approach and the bounces


def test_force_mode_V_f_is_positive_definite_under_eq12():
    """Item 1 in contact (eqs. 11, 12): P(0) is positive definite for every gain set of the
    sweep, and along every force segment ``1/2 mu0 |z|^2 <= V_f <= 1/2 mu1 |z|^2 +
    1/2 lambda |q|^3`` (z = (x - x_fd, xdot)); V_f = 0 at the equilibrium (x_fd, 0) up to
    the rounding of ``k_e x_fd - F_d`` (|Delta F| ~ 1e-15 N)."""
    for name, g, _, segs in sweep():
        mu0, mu1 = np.linalg.eigvalsh(p0(g))
        assert mu0 > 0, name
        assert abs(v_force(g, g.x_fd, 0.0)) <= 1e-25 * np.max(np.abs(p0(g)))
        for seg in segs:
            if seg.mode == "force":
                q, v = seg.x - g.x_fd, seg.v
                V, z2 = v_force(g, seg.x, v), q**2 + v**2
                assert np.all(V >= 0.5 * mu0 * z2 * (1 - 1e-12)), name
                assert np.all(V <= (0.5 * mu1 * z2 + 0.5 * g.lam * np.abs(q)**3) * (1 + 1e-12))


def test_closed_form_dV_f_dt_is_the_derivative_along_the_trajectories():
    """The derivation in the module docstring: at 400 points of each force segment of every
    fourth run of the sweep, the closed form a v^2 + c q v + d q^2 equals the central
    difference (h = 1e-6 s) of V_f along the integrated trajectory to 1e-5 of the largest sum
    of its terms' magnitudes in the segment. Eq. (14), ``(M - b_s) v^2 - q^2``, does not: it
    misses by at least half that scale."""
    worst, worst14 = 0.0, 0.0
    h = 1e-6
    for _, g, _, segs in sweep()[::4]:
        for seg in segs:
            if seg.mode != "force" or seg.t[-1] - seg.t[0] < 4 * h:
                continue
            t = np.linspace(seg.t[0] + 2 * h, seg.t[-1] - 2 * h, 400)
            yp, ym = seg.sol(t + h), seg.sol(t - h)
            num = (v_force(g, yp[0], yp[1]) - v_force(g, ym[0], ym[1])) / (2 * h)
            x, v = seg.sol(t)
            closed, scale = dv_force(g, x, v)
            q = x - g.x_fd
            eq14 = (g.M - (g.bf + g.lam * np.abs(q))) * v**2 - q**2
            worst = max(worst, float(np.max(np.abs(num - closed)) / np.max(scale)))
            worst14 = max(worst14, float(np.max(np.abs(num - eq14)) / np.max(scale)))
    assert worst <= 1e-5, worst
    assert worst14 >= 0.5, worst14


def test_V_f_is_non_increasing_where_the_true_condition_holds():
    """Item 2 in contact, as it is true: wherever a(s) <= 0, d(s) <= 0 and c(s)^2 <= 4 a d for
    every |x - x_fd| = s the run visits, V_f never rises by more than TOL along the force
    segments; conversely, where the closed form is <= 0 (up to rounding) at every sampled
    state, the integrated V_f does not rise either (the two views agree). Three runs of the
    sweep (kp2 = 0 on the 500 N/m wall) meet the condition, so this is not vacuous."""
    met = 0
    for name, g, speed, segs in sweep():
        worst, dmax, s_max = force_summary(g, segs)
        if true_condition(g, s_max):
            met += 1
            assert worst <= 1.0, (name, g.k_e, g.b_e, speed, worst)
        scale = max(float(np.max(dv_force(g, s.x, s.v)[1])) for s in segs
                    if s.mode == "force")
        if dmax <= 1e-12 * scale:
            assert worst <= 1.0, (name, g.k_e, g.b_e, speed, worst)
    assert met >= 3, met


def test_paper_eq14_does_not_make_V_f_non_increasing():
    """THE PAPER'S CLAIM THAT FAILS. Section 3.2 says (14) is negative definite when
    ``M - (b_f + lambda |x - x_fd|) <= 0``, so that V_f is non-increasing in contact (item 2).
    Every run here is inside (12) and (14), yet V_f rises along the true trajectory by many
    times TOL, where the true condition fails:

    * the paper's own section 5.1 case (Fig. 5 gains, k_e = 1e4, b_e = 20, impact at 2 m/s);
    * the same gains on an undamped wall, at every impact speed (0.03 m/s included);
    * the shipped balloon gains (config/balloon.yaml) and the paper's (Table 2: b_f = 50,
      lambda = 2e4) on the balloon (500 N/m, 5 N s/m) at the experiment's 0.03 m/s.

    The assertion is the counterexample: if this test fails, the claim became true for these
    gains (or the check stopped seeing rises: see the negative controls)."""
    runs = {(name, g.k_e, g.b_e, speed): (g, segs) for name, g, speed, segs in sweep()}
    counter = [("paper Fig. 5 (b_f 900)", 1e4, 20.0, 2.0)]
    counter += [("paper Fig. 5 (b_f 900)", 1e4, 0.0, s) for s in SPEEDS]
    counter += [("balloon shipped", 500.0, 5.0, 0.03), ("balloon paper Table 2", 500.0, 5.0, 0.03)]
    for key in counter:
        g, segs = runs[key]
        assert g.in_region()
        worst, dmax, s_max = force_summary(g, segs)
        assert worst > 1e3 and dmax > 0.0, (key, worst, dmax)       # V_f rises: claim false
        assert not true_condition(g, s_max), key
    # across the sweep most runs inside the paper's region see V_f rise
    rising = sum(force_summary(g, segs)[0] > 1e3 for g, segs in runs.values())
    assert rising >= len(runs) // 2, rising


def test_negative_controls_the_checks_can_fail():
    """Outside the region the same checks must fire. (a) kd < 0 (eq. 13 positive): V_p rises.
    (b) A run that passes (kp2 = 0, b_f = 900 on 500 N/m, true condition met) with b_f = 0.5,
    lambda = 0 (fails (12) and (14)): V_f rises. (c) M = 2, kp2 = 0, b_f = lambda = 0 (fails
    (12), P(0) indefinite): V_f < 0 on the trajectory, item 1 fails."""
    g = replace(GAINS["paper Fig. 5 (b_f 900)"], kd=-10.0)
    seg = run_hybrid(g, 0.3)[0]
    V = v_position(g, *position_errors(seg))
    assert rise(V) > 1e6 * TOL * V[0]
    good = replace(GAINS["kp2 0, b_f 900"], k_e=500.0, b_e=0.0)
    segs = run_hybrid(good, 0.3)
    assert true_condition(good, force_summary(good, segs)[2])
    assert force_summary(good, segs)[0] <= 1.0
    bad = replace(good, bf=0.5, lam=0.0)
    assert not bad.in_region()
    assert force_summary(bad, run_hybrid(bad, 0.3))[0] > 1e6
    indefinite = replace(good, M=2.0, bf=0.0, lam=0.0)
    assert np.linalg.eigvalsh(p0(indefinite))[0] < 0
    vmin = min(float(np.min(v_force(indefinite, s.x, s.v)))
               for s in run_hybrid(indefinite, 0.3) if s.mode == "force")
    assert vmin < 0


def sampled(rate_hz: float):
    return load("config/paper_sim.yaml", [
        "controller.kp2=10", "controller.bf=20", "environment.damping=0",
        "learning.method=known", "trial.duration=0.3", f"trial.rate_hz={rate_hz}",
        f"sensor.rate_hz={rate_hz}", "simulation.dt=1.0e-4"])


@pytest.mark.parametrize("rate_hz", [1000.0, 1100.0])
def test_continuous_conditions_say_nothing_about_the_sampled_loop(rate_hz):
    """The gains of config/paper_sim.yaml with kp2 = 10, b_f = 20 on an undamped 1e4 N/m wall
    at 2 m/s meet every continuous-time condition (paper_conditions), and in continuous time
    (integrated here) the loop bounces a finite number of times and then stays in contact.
    Sampled at 1.0-1.1 kHz (``simulate``, paper plant) it bounces for ever: contact is lost
    every ~55 ms to the end of the hold. The sampled-loop model of ``semiactive check``
    (:func:`loop_model`, the spectral radius behind ``analyse(cfg).verdict``; ``analyse``
    itself takes ~1 s) sees it: radius > 1 at the set point and at impact, i.e. verdict
    "unstable", and < 1 at 10 kHz."""
    cfg = sampled(rate_hz)
    c, k = cfg.controller, truth_stiffness(cfg)
    x_fd = c.force_setpoint / k
    assert all(cond.holds for cond in paper_conditions(c.mass, c.kp1, c.kp2, c.bf, c.lam, k,
                                                       x_fd))
    # continuous time: one bounce here, then contact for the rest
    g = Loop(c.mass, c.kp1, c.kd, c.kp2, c.bf, c.lam, k, 0.0, c.force_setpoint)
    segs = run_hybrid(g, 2.0, t_contact=0.3, at_surface=True)
    assert segs[-1].mode == "force" and len(segs) <= 5
    assert segs[-1].t[-1] - segs[-1].t[0] > 0.2
    # sampled: bounces to the end
    cols = simulate(cfg).columns()
    t, ic = cols["timestamp"], cols["in_contact"] > 0.5
    losses = t[1:][ic[:-1] & ~ic[1:]]
    assert losses.size >= 5 and losses[-1] > t[-1] - 0.1, losses
    model = loop_model(cfg)
    bv_imp = min(c.lam * x_fd, c.bv_max, bv_limit(c.mass, c.bf, rate_hz, c.integrator))
    assert model.radius(k, 0.0) > 1.0 and model.radius(k, bv_imp) > 1.0
    # the same model at 10 kHz (config/paper_sim.yaml's rate, where the bouncing ends): < 1
    assert loop_model(sampled(10000.0)).radius(k, bv_imp) < 1.0

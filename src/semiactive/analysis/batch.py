"""Batch simulation: many trials at once, one numpy element per case (gain set x wall
stiffness x command transport delay), for ``semiactive tune`` and the nonlinear part of
``semiactive check``.

It runs the functions the one trial loop (:mod:`semiactive.trial.loop`) runs over
:class:`~semiactive.worlds.sim.SimWorld`, fed arrays, in the order the loop calls them:

* the loop's timeline: zeroing (phase 0) until ``sensor.bias_samples`` distinct samples, the
  bias subtracted from the sensor-frame wrench and projected with
  :func:`~semiactive.trial.meter.axis_projection`, deadlines ``+= T``, robot states dated by
  their controller timestamp through :class:`~semiactive.core.timing.RemoteClock`, the time
  bound :func:`~semiactive.trial.loop.trial_time_bound`;
* plant: :class:`~semiactive.models.robot.SpeedLRobot` in a
  :class:`~semiactive.models.robot.WorkCell` with (6, N) pose and speed (speedL slew at the
  configured acceleration, trapezoidal pose), the start pose and surface of ``sim``, the robot
  tick phase of the seed, the command applied at the first tick after its arrival
  (``robot.transport_delay``, or one delay per case);
* wall: :func:`~semiactive.models.environment.make_contact_model` with an array stiffness;
* sensor: :class:`~semiactive.models.sensor.SimForceSensor` (rate, phase, low-pass, latency,
  bias), and the force dated as ``sim`` dates it;
* time alignment: :class:`~semiactive.core.timing.TimeAligner`, given the cycle index as
  its "position" (it picks the bracketing states; the travel arrays are interpolated);
* contact: :func:`~semiactive.core.pipeline.contact_switch` at the detector's levels (from
  the tare's sigma) and :func:`~semiactive.core.pipeline.surface_from_history` (per case);
* law: :func:`~semiactive.core.control.contact_force_command`, ``free_motion_force``,
  ``approach_reference`` (scalar: evaluated once per cycle for the common approach and per
  case after a contact loss), ``semi_active_damping``, ``admittance_step`` with the
  configured ``controller.integrator`` and the law's damping coefficient, ``bv_limit`` (per
  gain set);
* x_fd: :func:`~semiactive.estimation.estimators.safe_x_fd` of the configured estimator's
  estimate (see below);
* the supervisor's checks that can trip in this model, with its limits
  (:class:`~semiactive.core.supervisor.Limits`) and reason names: force, workspace
  (travel, penetration, approach time), the sensor pull before contact, the speed clamp.

Simplifications (named):

* the estimator is not run: a learning estimator (``lbfgs``/``rls``) keeps the prior's
  ``x_fd`` for the first ``n_trust`` learning updates, then ``x_fd`` uses the wall's true
  secant stiffness (an estimate that is exact once trusted); ``known``/``fixed``/``none`` are
  their constant estimates; the surface offset estimate (``learning.offset``) is taken as 0;
* the trial ends with the hold (no retract); no sensor staleness, invalid samples, overruns
  or sensor checks; the speedl plant only (``simulation.plant: paper`` is refused).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from semiactive.config import Config, updated
from semiactive.core import supervisor as sv
from semiactive.core.control import (
    admittance_step,
    approach_reference,
    bv_limit,
    contact_force_command,
    free_motion_force,
    semi_active_damping,
)
from semiactive.core.pipeline import (
    PHASE_APPROACH,
    PHASE_CONTACT,
    PHASE_DONE,
    PHASE_STOPPED,
    PULL_FACTOR,
    SURFACE_HISTORY,
    SurfaceDetector,
    build_estimator,
    contact_switch,
    surface_from_history,
)
from semiactive.core.tare import phase0
from semiactive.core.timing import RemoteClock, TimeAligner
from semiactive.estimation.estimators import Estimate, safe_x_fd
from semiactive.models.environment import make_contact_model
from semiactive.models.robot import SpeedLRobot, WorkCell, start_pose_above
from semiactive.models.sensor import SensorErrors, SimForceSensor
from semiactive.trial.loop import trial_time_bound
from semiactive.trial.meter import axis_projection
from semiactive.trial.metrics import BAND
from semiactive.worlds.sim import CONTROLLER_UPTIME, START_POSITION, sim_force_delay

#: stop codes of :func:`simulate_batch` and the supervisor reason each stands for
STOP_NONE, STOP_FORCE, STOP_SPEED, STOP_WORKSPACE, STOP_SENSOR, STOP_INTERNAL = range(6)
STOP_NAMES = {STOP_NONE: sv.COMPLETED, STOP_FORCE: sv.FORCE_LIMIT, STOP_SPEED: sv.SPEED_LIMIT,
              STOP_WORKSPACE: sv.WORKSPACE, STOP_SENSOR: sv.SENSOR_INVALID,
              STOP_INTERNAL: sv.INTERNAL_ERROR}
#: the window [s] at the end of the hold in which ``late_losses`` and ``ripple_N`` are taken
LATE_WINDOW = 1.0


def secant_stiffness(cfg: Config, k: float) -> float:
    """Secant stiffness [N/m] at F_d of the configured wall model with stiffness ``k``."""
    env = cfg.environment
    return make_contact_model(env.model, k, env.damping, env.exponent).secant_stiffness(
        cfg.controller.force_setpoint)


def _x_fd(cfg: Config, est: Estimate) -> float:
    """The pipeline's x_fd for an estimate (as ``ContactPipeline.step`` computes it)."""
    lc = cfg.learning
    x0 = est.x0 if est.trusted and math.isfinite(est.x0) else 0.0
    return max(0.0, x0 + safe_x_fd(est, cfg.controller.force_setpoint, float(lc.z0[0]),
                                   lc.k_min, lc.k_max))


def x_fd_before_after(cfg: Config, stiffness: float) -> tuple[float, float]:
    """(x_fd before the estimate is trusted, x_fd after) [m] for a wall of ``stiffness``."""
    k_sec = secant_stiffness(cfg, stiffness)
    est = build_estimator(cfg, truth_stiffness=k_sec).estimate
    before = _x_fd(cfg, est)
    if cfg.learning.method in ("lbfgs", "rls"):
        return before, _x_fd(cfg, Estimate(k_sec, 0.0, 0.0, 1, True))
    return before, before


def _travel_at(aligner: TimeAligner, states: deque, index0: int, t_force: float, s_now):
    """The travel arrays at ``t_force`` as the pipeline pairs them: ``TimeAligner.at`` (fed
    cycle indices) picks the bracketing states or refuses beyond its tolerance (then
    ``s_now``); the travel is interpolated with its weight ``(t_force - t_lo) / (t_hi - t_lo)``
    between the states ``(t, s)`` kept here."""
    at = aligner.at(t_force)
    if at is None:
        return s_now
    lo = int(math.floor(at[0])) - index0
    t_lo, s_lo = states[lo]
    if lo + 1 >= len(states) or t_force <= t_lo:
        return s_lo
    t_hi, s_hi = states[lo + 1]
    w = (t_force - t_lo) / (t_hi - t_lo)
    return s_lo + w * (s_hi - s_lo)


def _last_hold_row(t_contact: float, period: float, duration: float) -> float:
    """Time [s] of the last cycle of a full hold that starts at ``t_contact``: the last
    deadline ``t`` (``t += period`` from ``t_contact``, as the loop counts) with
    ``t - t_contact < duration``."""
    t = t_contact
    while t + period - t_contact < duration:
        t += period
    return t


class _BatchWorld:
    """:class:`semiactive.worlds.sim.SimWorld`'s speedl plant for N cases at once: one
    (6, N) :class:`SpeedLRobot` in a :class:`WorkCell` with an array stiffness, one
    :class:`SimForceSensor` fed the N forces, the same start pose, robot tick phase, sensor
    phase and command transport (one delay per case), and the same noise: one force-noise
    draw per sensor sample and one position-noise draw per robot read from the seed's
    generators, as ``SimWorld`` draws them for its one robot (every case sees the same
    noise sequence)."""

    def __init__(self, cfg: Config, stiffness: np.ndarray, delay: np.ndarray,
                 seed: int | None) -> None:
        self.cfg = cfg
        n = stiffness.size
        rng = np.random.default_rng(cfg.simulation.seed if seed is None else seed)
        env, sc, rc = cfg.environment, cfg.sensor, cfg.robot
        contact = make_contact_model(env.model, stiffness, env.damping, env.exponent)
        self.sensor = SimForceSensor(sc.rate_hz, SensorErrors.from_config(cfg), sc.lowpass_hz,
                                     sc.latency, phase=float(rng.uniform(0.0, 1.0 / sc.rate_hz)),
                                     seed=int(rng.integers(2**31)), shared_noise=True)
        self.rng = rng
        self.pos_noise = env.position_noise
        axis = np.asarray(rc.axis, dtype=float)
        self.axis = axis / np.linalg.norm(axis)
        self.rot_t = np.asarray(sc.rotation, dtype=float).T
        self.tick = cfg.robot_period()
        surface_point = START_POSITION + rc.start_distance * self.axis
        pose0 = start_pose_above(self.axis, surface_point, rc.start_distance)
        self.robot = SpeedLRobot(pose=np.repeat(pose0[:, None], n, axis=1),
                                 speed=np.zeros((6, n)), target=np.zeros((6, n)))
        self.cell = WorkCell(self.robot, contact, self.axis, surface_point)
        self.t_tick = float(rng.uniform(-self.tick, 0.0))
        self.sensor.observe(self.t_tick - self.sensor.period, np.zeros(n))
        self.delay = delay
        self.delay_max = float(delay.max())
        self.pending: deque = deque()   # (arrival time per case, command per case)
        self.u = np.zeros(n)            # the command the robot follows
        self._controller_tick()

    def _controller_tick(self) -> None:
        """``SimWorld._controller_tick`` for N cases: the state measured at ``t_tick`` is
        published (and the sensor's force knot taken), then the commands that arrived by now
        are latched, then the motion runs to the next tick."""
        self.sensor.observe(self.t_tick, self.cell.contact_force())
        self.pub_pose = self.robot.pose.copy()
        self.pub_speed = self.robot.speed.copy()
        for arrival, cmd in self.pending:
            self.u = np.where(arrival <= self.t_tick, cmd, self.u)
        while self.pending and self.pending[0][0].max() <= self.t_tick:
            self.pending.popleft()
        target = np.zeros(self.robot.speed.shape)
        target[:3] = np.multiply.outer(self.axis, self.u)
        self.robot.speed_l(target, self.cfg.robot.acceleration)
        self.cell.tick(self.tick)

    def advance(self, t: float) -> None:
        """Tick the robot up to the last tick <= ``t``; a command is latched at the first
        tick after its arrival and shows in the state one tick later."""
        while self.t_tick + self.tick <= t:
            self.t_tick += self.tick
            self._controller_tick()

    def read_pose(self) -> list:
        """The TCP position components the robot port reports (the published pose, plus the
        position noise drawn per read along the axis)."""
        p = self.pub_pose
        if not self.pos_noise:
            return [p[0], p[1], p[2]]
        n = float(self.rng.normal(0.0, self.pos_noise))
        return [p[i] + n * float(self.axis[i]) for i in range(3)]

    def send(self, t: float, v: np.ndarray) -> None:
        self.pending.append((t + self.delay, v))

    def wrench(self, force):
        """The sensor-frame force components [N] the sensor port reports for ``force``."""
        return self.rot_t @ np.multiply.outer(-self.axis, force) if np.ndim(force) \
            else self.rot_t @ (-force * self.axis)

    def zero(self, direction) -> tuple[float, list[float], RemoteClock, float]:
        """Phase 0 as the loop runs it (cycles every period with the robot still until
        ``sensor.bias_samples`` distinct samples, then :func:`~semiactive.core.tare.phase0`):
        (time the motion starts [s], the bias (sensor-frame wrench, 6), the RemoteClock fed
        the zeroing reads, the tare's contact-axis noise sigma [N])."""
        period = 1.0 / self.cfg.trial.rate_hz
        need = self.cfg.sensor.bias_samples
        rclock = RemoteClock()
        acc: list[list[float]] = []
        times: list[float] = []
        last = None
        t = 0.0
        while len(acc) < need:
            r = self.sensor.receive(t)
            if r is not None and r.counter != last:
                last = r.counter
                f = self.wrench(float(np.ravel(r.force)[0]))  # at rest: the same for all
                acc.append([float(f[0]), float(f[1]), float(f[2]), 0.0, 0.0, 0.0])
                times.append(r.t_received)
            self.read_pose()   # the loop reads the robot every zeroing cycle
            rclock.update(CONTROLLER_UPTIME + self.t_tick, t)
            t += period
            self.advance(t)
        verdict = phase0(times, acc, direction, self.cfg)
        return t, list(verdict.result.bias), rclock, verdict.sigma


def simulate_batch(cfg: Config, lam, bf, bv_max, stiffness, transport_delay=None,
                   n_trust: int = 0, seed: int | None = None, progress=None,
                   penetration_limit: bool = True) -> dict[str, np.ndarray]:
    """Simulate one trial per element of ``lam`` [N s/m^2], ``bf``, ``bv_max``
    [N s/m], wall ``stiffness`` (``environment.stiffness`` units) and ``transport_delay``
    [s] (default ``robot.transport_delay``), broadcast to a common shape (N,).

    n_trust: learning updates before a learning estimator's x_fd leaves the prior (module
    docstring). seed: the ``sim.simulate`` seed whose robot tick phase and sensor phase are
    used (default ``simulation.seed``). progress: ``callable(fraction)`` or None.

    Returns per element: overshoot_pct, settling_time_s (inf if not settled), peak_force_N,
    max_speed (largest |command| before the clamp, m/s), contact_losses, contact_time_s
    (from the first cycle), final_force_N (mean of the last 0.5 s of a full hold), late_losses,
    late_outside and ripple_N (contact losses, whether the force left the +/-5 % band, and its
    peak to peak, in the last ``LATE_WINDOW`` s of a full hold), stop (STOP_* code),
    completed (the hold ran its full duration).
    """
    if cfg.simulation.plant != "speedl":
        raise ValueError("the batch simulator models simulation.plant 'speedl' only")
    rc, tc, sc, c = cfg.robot, cfg.trial, cfg.sensor, cfg.controller
    delay0 = rc.transport_delay if transport_delay is None else transport_delay
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                   for a in (lam, bf, bv_max, stiffness, delay0)))
    lam, bf, bv_max, k_env, delay = (np.array(a, dtype=float).ravel() for a in arrays)
    n = lam.size
    lim = sv.Limits.from_config(cfg)
    if not penetration_limit:  # check's margin runs: a soft wall is not a workspace stop
        lim = dataclasses.replace(lim, max_penetration=math.inf)
    T = 1.0 / tc.rate_hz
    M, fd = c.mass, c.force_setpoint
    bv_lim = np.minimum(bv_max, np.array([bv_limit(M, b, tc.rate_hz, c.integrator)
                                          for b in bf]))
    # x_fd before / after a learning estimator is trusted, per wall
    walls = np.unique(k_env)
    xfd = np.array([x_fd_before_after(cfg, k) for k in walls])[np.searchsorted(walls, k_env)]
    xfd_prior, xfd_trusted = xfd[:, 0], xfd[:, 1]
    if cfg.learning.method not in ("lbfgs", "rls"):
        n_trust = 0
    command_velocity = c.velocity_source == "command"

    world = _BatchWorld(cfg, k_env, delay, seed)
    meter_axis = [float(v) for v in rc.axis]
    start = [float(np.ravel(q)[0]) for q in world.read_pose()]   # the loop's first read
    proj = axis_projection(meter_axis, sc.rotation).tolist()
    t_start, bias, rclock, sigma = world.zero(proj)
    levels = SurfaceDetector(tc.contact_threshold, tc.release_threshold, tc.surface_distance,
                             noise_sigma=sigma, sigma_k=tc.contact_sigma_k,
                             debounce=tc.contact_debounce)
    f_delay = sim_force_delay(cfg)

    # pipeline state
    phase = np.full(n, PHASE_APPROACH)
    v_cmd = np.zeros(n)
    in_contact = np.zeros(n, dtype=bool)
    t_c = np.full(n, np.nan)
    t_last = np.full(n, np.nan)   # time of the last hold row (the hold's full duration)
    surface = np.full(n, np.nan if tc.surface_distance is None else tc.surface_distance)
    restarted = np.zeros(n, dtype=bool)
    ref_t0, ref_s0, ref_v0 = np.zeros(n), np.zeros(n), np.zeros(n)
    hist: deque = deque(maxlen=SURFACE_HISTORY)
    run = np.zeros(n, dtype=np.int64)
    aligner = TimeAligner()
    states: deque = deque(maxlen=aligner.capacity)  # (t, s) of the states the aligner holds
    index = 0
    last_ft = np.full(n, -math.inf)
    n_upd = np.zeros(n, dtype=np.int64)
    clamp_run = np.zeros(n, dtype=np.int64)
    stop = np.zeros(n, dtype=np.int64)
    # metrics over the hold rows (phase 2), as trial.metrics.trial_metrics defines them
    peak = np.full(n, -np.inf)
    settle = np.zeros(n)
    outside_last = np.zeros(n, dtype=bool)
    losses = np.zeros(n, dtype=np.int64)
    late_losses = np.zeros(n, dtype=np.int64)
    prev_hold_contact = np.zeros(n, dtype=bool)
    fin_sum, fin_cnt = np.zeros(n), np.zeros(n)
    late_max, late_min = np.full(n, -np.inf), np.full(n, np.inf)
    late_out = np.zeros(n, dtype=bool)
    max_v = np.zeros(n)

    n_cycles = int(math.ceil(trial_time_bound(cfg) / T)) + 1
    expect = None
    t = t_start            # the loop's deadlines: t_start, then += T (the clock's t0 is 0)
    for kk in range(n_cycles):
        if kk:
            t += T
            world.advance(t)
        reading = world.sensor.receive(t)
        w = world.wrench(reading.force)
        force = proj[0] * (w[0] - bias[0]) + proj[1] * (w[1] - bias[1]) \
            + proj[2] * (w[2] - bias[2])
        force_t = reading.t_received - f_delay
        state_t = rclock.update(CONTROLLER_UPTIME + world.t_tick, t)
        p, ps = world.read_pose(), world.pub_speed
        ax = meter_axis
        s = (p[0] - start[0]) * ax[0] + (p[1] - start[1]) * ax[1] + (p[2] - start[2]) * ax[2]
        sdot = ps[0] * ax[0] + ps[1] * ax[1] + ps[2] * ax[2]

        # supervisor.check, then the pipeline's approach checks
        act = (phase == PHASE_APPROACH) | (phase == PHASE_CONTACT)
        bad_f = np.abs(force) > lim.max_force
        with np.errstate(invalid="ignore"):
            bad_w = (s > lim.max_travel) | (s < -lim.max_travel) \
                | (s - surface > lim.max_penetration)
        approaching = (phase == PHASE_APPROACH) & np.isnan(t_c)
        late_app = approaching & (t - t_start > tc.max_approach_time)
        pull = approaching & (force < -PULL_FACTOR * levels.threshold)
        now_stop = act & (bad_f | bad_w | late_app | pull)
        if now_stop.any():
            peak = np.where(now_stop & np.isfinite(t_c), np.maximum(peak, force), peak)
            code = np.where(bad_f, STOP_FORCE, np.where(bad_w | late_app, STOP_WORKSPACE,
                                                         STOP_SENSOR))
            stop[now_stop] = code[now_stop]
            phase[now_stop] = PHASE_STOPPED
            v_cmd[now_stop] = 0.0
            act &= ~now_stop

        # time alignment and contact detection
        if aligner.push(state_t, float(index), 0.0):
            states.append((state_t, s))
            index += 1
        s_at = _travel_at(aligner, states, index - len(states), force_t, s)
        was = in_contact
        s_at = np.broadcast_to(s_at, (n,))
        hist.append((s_at, force))
        state, run_new = contact_switch(was, run, force, levels.threshold, levels.release,
                                        levels.debounce, levels.certain_contact,
                                        levels.certain_release)
        in_contact = np.where(act, state, was)
        run = np.where(act, run_new, run)
        new = in_contact & ~was & np.isnan(surface)
        for i in np.flatnonzero(new):
            s0 = surface_from_history([(float(h[0][i]), float(h[1][i])) for h in hist],
                                      levels.floor)
            surface[i] = s_at[i] if s0 is None else s0
        first = act & in_contact & np.isnan(t_c)
        if first.any():
            t_c[first] = t
            phase[first] = PHASE_CONTACT
            t_last[first] = _last_hold_row(t, T, tc.duration)
        lost = act & was & ~in_contact & (phase == PHASE_CONTACT)
        if lost.any():
            restarted |= lost
            ref_t0[lost], ref_s0[lost] = t, s[lost]
            ref_v0[lost] = np.maximum(sdot[lost], 0.0)
        ended = act & (phase == PHASE_CONTACT) & (t - t_c >= tc.duration)
        phase[ended] = PHASE_DONE
        v_cmd[ended] = 0.0
        act &= ~ended

        # learning updates and x_fd
        upd = act & (phase == PHASE_CONTACT) & in_contact & (force_t > last_ft)
        last_ft[upd] = force_t
        n_upd += upd
        x_fd = np.where(n_upd > n_trust, xfd_trusted, xfd_prior)

        # the law and the admittance step
        xdot = v_cmd if command_velocity else sdot
        x = s - surface
        bv = semi_active_damping(x, x_fd, lam, bv_lim, True)
        fc_contact = contact_force_command(fd, c.kp2, bf, bv, force, xdot)
        ref = approach_reference(t - t_start, 0.0, tc.approach_speed, tc.approach_accel)
        xr, vr, ar = np.full(n, ref.x), np.full(n, ref.v), np.full(n, ref.a)
        free_again = restarted & act & ~in_contact
        for i in (np.flatnonzero(free_again) if free_again.any() else ()):
            if ref_v0[i] > 0.0:   # restarted while still moving inward: cruise on
                xr[i] = ref_s0[i] + tc.approach_speed * (t - ref_t0[i])
                vr[i], ar[i] = tc.approach_speed, 0.0
            else:
                r = approach_reference(t - ref_t0[i], ref_s0[i], tc.approach_speed,
                                       tc.approach_accel)
                xr[i], vr[i], ar[i] = r.x, r.v, r.a
        fc_free = free_motion_force(M, c.kp1, c.kd, s, xdot, xr, vr, ar)
        in_law = (phase == PHASE_CONTACT) & in_contact
        f_c = np.where(in_law, fc_contact, fc_free)
        damping = np.where(in_law, bf + bv, c.kd)   # the law's coefficient of -xdot
        v_new = admittance_step(v_cmd, f_c, np.where(in_contact, force, 0.0), M, T, damping,
                                c.integrator)

        # supervisor.clamp
        finite = np.isfinite(v_new)
        av = np.where(finite, np.abs(v_new), 0.0)
        max_v = np.where(act, np.maximum(max_v, av), max_v)
        over = act & (av > lim.max_speed)
        clamp_run = np.where(over, clamp_run + 1, np.where(act, 0, clamp_run))
        v_new = np.clip(np.where(finite, v_new, 0.0), -lim.max_speed, lim.max_speed)
        bad = act & (~finite | (clamp_run >= lim.speed_clamp_cycles))
        peak = np.where(bad & np.isfinite(t_c), np.maximum(peak, force), peak)  # stop rows
        stop[bad] = np.where(finite[bad], STOP_SPEED, STOP_INTERNAL)
        phase[bad] = PHASE_STOPPED
        act &= ~bad
        v_cmd = np.where(act, v_new, 0.0)

        # metrics over this cycle's row, if it is a hold row
        hold = phase == PHASE_CONTACT
        dropped = hold & prev_hold_contact & ~in_contact
        losses += dropped
        prev_hold_contact = np.where(hold, in_contact, prev_hold_contact)
        peak = np.where(hold, np.maximum(peak, force), peak)
        out = np.abs(force - fd) > BAND * fd
        settle = np.where(hold & ~out & outside_last, t - t_c, settle)
        outside_last = np.where(hold, out, outside_last)
        tail = hold & (t >= t_last - 0.5)
        fin_sum += np.where(tail, force, 0.0)
        fin_cnt += tail
        late = hold & (t >= t_last - LATE_WINDOW)
        late_losses += late & dropped
        late_out |= late & out
        late_max = np.where(late, np.maximum(late_max, force), late_max)
        late_min = np.where(late, np.minimum(late_min, force), late_min)

        if progress is not None and kk % 20 == 0:
            if expect is None and not np.isnan(t_c).all():
                expect = (np.nanmax(t_c) - t_start + tc.duration) / T + 2
            progress(min(1.0, kk / (expect if expect else n_cycles)))
        if not act.any():
            break
        world.send(t, v_cmd)
    completed = phase == PHASE_DONE
    with np.errstate(invalid="ignore", divide="ignore"):
        final = fin_sum / fin_cnt
    return {"overshoot_pct": np.where(np.isfinite(peak),
                                      np.maximum(0.0, (peak - fd) / fd * 100.0), np.inf),
            "settling_time_s": np.where(~outside_last & completed, settle, np.inf),
            "peak_force_N": peak, "max_speed": max_v, "contact_losses": losses,
            "contact_time_s": t_c, "final_force_N": final,
            "late_losses": late_losses, "late_outside": late_out,
            "ripple_N": late_max - late_min, "stop": stop,
            "completed": completed}


def learning_n_trust(cfg: Config) -> int:
    """Learning updates before the configured estimator is trusted, from one
    ``sim.simulate`` of ``cfg`` (0 for the constant estimators)."""
    if cfg.learning.method not in ("lbfgs", "rls"):
        return 0
    from semiactive.worlds.sim import simulate

    # the estimate is trusted early in the hold, or never
    short = updated(cfg, {"trial.duration": min(cfg.trial.duration, 3.0),
                          "trial.retract": False})
    cols = simulate(short).columns()
    hold = (cols["phase"] == PHASE_CONTACT) & (cols["in_contact"] > 0.5)
    prior = x_fd_before_after(cfg, cfg.environment.stiffness)[0]
    xf = cols["x_fd"][hold]
    changed = np.flatnonzero(np.abs(xf - prior) > 1e-9 * max(prior, 1e-12))
    return int(changed[0]) if changed.size else int(xf.size)

"""Delay calibration in free space: small speed steps along the contact axis, through the same
ports as a trial (:mod:`semiactive.trial.ports`), so it runs on a robot, against the mock and
in simulation alike.

The tool moves a few millimetres: ``CYCLES`` times +v for ``STEP_S``, rest, -v, rest (net zero
travel), at the control rate. Between control cycles the robot state is polled every
``POLL_S`` so that each controller tick is seen soon after it is published (the tick times
are then known to a fraction of a millisecond on the host clock, through the controller
timestamp and :class:`~semiactive.core.timing.RemoteClock`). The same supervisor as a trial
watches every cycle: travel limits, robot faults, and the force limit when a sensor is given.

:func:`semiactive.core.delay.fit_delay` then finds the command-to-motion (transport) delay and
the acceleration the speed actually slewed at. The sensor's latency is not measured here: it
needs a contact (say so in the report).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from semiactive.core import supervisor as safety
from semiactive.core.delay import DelayFit, fit_delay
from semiactive.core.supervisor import Limits, Measurement, Supervisor
from semiactive.core.timing import RemoteClock
from semiactive.trial.ports import Clock, RobotPort, SensorPort

STEP_S = 0.25  # [s] each small speed step lasts this long
FAST_S = 0.1  # [s] each fast step (for the acceleration) lasts this long
CYCLES = 2  # (+v, rest, -v, rest) repeated, for each of the two step sizes
POLL_S = 0.0005  # [s] state polling between control cycles
STEP_SPEED = 0.01  # [m/s] small step (capped at a fifth of safety.max_speed)
FAST_SPEED = 0.05  # [m/s] fast step: the speed slews over several ticks (same cap)
JITTER_S = 0.01  # [s] each step starts up to this much late (seeded): commands then meet
#                  the controller's ticks at many phases, which resolves the delay below a tick


@dataclass
class CalibrationRecord:
    """What the calibration saw: commands (host time [s], axis speed [m/s]) and ticks (host
    time of the controller tick [s], axis speed [m/s]); stop_reason; fit (None on a stop)."""

    cmd_t: list[float] = field(default_factory=list)
    cmd_v: list[float] = field(default_factory=list)
    tick_t: list[float] = field(default_factory=list)
    tick_v: list[float] = field(default_factory=list)
    stop_reason: str = safety.COMPLETED
    fit: DelayFit | None = None
    step_speed: float = 0.0
    max_travel_mm: float = 0.0


def step_plan(cfg, seed: int = 0) -> list[tuple[float, float]]:
    """The speed steps ``(axis speed [m/s], duration [s])``, net travel zero: small steps,
    then fast ones; durations jittered by up to :data:`JITTER_S` (seeded)."""
    import random

    rnd = random.Random(seed)
    cap = 0.2 * cfg.safety.max_speed
    plan = []
    for v, dur in ((min(STEP_SPEED, cap), STEP_S), (min(FAST_SPEED, cap), FAST_S)):
        for _ in range(CYCLES):
            for sv, rest in ((v, False), (0.0, True), (-v, False), (0.0, True)):
                plan.append((sv, (2 * dur if rest and dur == FAST_S else dur)
                             + rnd.uniform(0.0, JITTER_S)))
    return plan


def run_calibration(cfg, robot: RobotPort, clock: Clock, sensor: SensorPort | None = None,
                    interrupts=lambda: 0) -> CalibrationRecord:
    """Move the steps of :func:`step_plan`, record, stop, fit. Every exit sends ``speedStop``."""
    rec = CalibrationRecord()
    plan = step_plan(cfg)
    rec.step_speed = max(abs(v) for v, _ in plan)
    period = 1.0 / cfg.trial.rate_hz
    axis = [float(a) for a in cfg.robot.axis]
    sup = Supervisor(Limits.from_config(cfg))
    rclock = RemoteClock()
    start = robot.read()
    s0 = [float(v) for v in start.pose[:3]]
    last_ts = math.nan
    baseline = None  # the first force reading: free space, the robot still

    def travel(st):
        q, v = st.pose, st.speed
        s = sum((q[i] - s0[i]) * axis[i] for i in range(3))
        return s, sum(v[i] * axis[i] for i in range(3))

    def observe(st) -> None:
        nonlocal last_ts
        if math.isfinite(st.timestamp) and st.timestamp != last_ts:
            last_ts = st.timestamp
            t_host = rclock.update(st.timestamp, st.t_host)
            rec.tick_t.append(t_host)
            rec.tick_v.append(travel(st)[1])

    try:
        if not robot.arm_watchdog():
            rec.stop_reason = safety.INTERNAL_ERROR
            return rec
        t_step = clock.now()
        for v, dur in plan:
            t = t_step
            t_step = end = t_step + dur
            while t < end - 1e-9:
                st = robot.read()
                observe(st)
                s, sdot = travel(st)
                rec.max_travel_mm = max(rec.max_travel_mm, abs(s) * 1000.0)
                sample = sensor.latest() if sensor is not None else None
                f = 0.0
                if sample is not None:
                    w = [float(x) for x in sample.wrench[:3]]
                    baseline = baseline or w
                    # any force change against the free-space reading counts
                    f = math.dist(w, baseline)
                m = Measurement(clock.now(), s, sdot, f, clock.now(), True,
                                robot_ok=st.connected and st.program_running,
                                protective_stop=st.protective_stop)
                reason = sup.check(m, None)
                if reason is None and abs(s) > 0.02:
                    reason = safety.WORKSPACE  # a calibration never travels 2 cm
                if reason is None and interrupts():
                    reason = safety.INTERRUPTED
                if reason is not None:
                    rec.stop_reason = reason
                    return rec
                cmd, reason = sup.clamp(v)
                # stamped before the send: a stall of this host can only lengthen the
                # measured delay, never shorten it (the delay is a safety-relevant input)
                t_cmd = clock.now()
                if reason is not None or not robot.send([a * cmd for a in axis] + [0.0] * 3):
                    rec.stop_reason = reason or safety.ROBOT_DISCONNECTED
                    return rec
                rec.cmd_t.append(t_cmd)
                rec.cmd_v.append(cmd)
                t = min(t + period, end)
                while clock.now() < t - POLL_S:  # poll the state until the next cycle
                    clock.sleep_until(clock.now() + POLL_S)
                    observe(robot.read())
                clock.sleep_until(t)
    finally:
        robot.speed_stop()
        robot.stop_script()
    rec.fit = fit_delay(rec.cmd_t, rec.cmd_v, rec.tick_t, rec.tick_v, cfg.robot.acceleration)
    return rec


def calibration_overlay(cfg, rec: CalibrationRecord) -> str:
    """The overlay YAML that ``check``, ``simulate``, ``tune`` and ``run`` accept
    (``--overlay FILE``): the measured transport delay; the measured acceleration as a
    comment (it is a command parameter, not a model one)."""
    fit = rec.fit
    assert fit is not None
    acc = f"{fit.acceleration:.3f}" if fit.acceleration is not None else "not measured"
    return "\n".join([
        f"# semiactive calibrate: {cfg.name}, {len(rec.cmd_t)} commands, {fit.ticks} ticks,",
        f"# steps of {rec.step_speed * 1000:.1f} mm/s; speed residual {fit.rms * 1000:.3f} mm/s",
        f"# speedL acceleration measured {acc} m/s^2 (commanded {cfg.robot.acceleration:g})",
        "# sensor latency: not measured (needs a contact)",
        "robot:",
        f"  transport_delay: {fit.delay:.4f}   # command to motion beyond the tick wait [s]",
        "",
    ])

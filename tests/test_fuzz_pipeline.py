"""Fuzzed control cycles: random Measurement sequences through ContactPipeline.step.

NaN, inf, absurd forces and positions, time going backwards, robot and sensor faults: the
returned v_cmd is always finite and within the speed limit, a stop carries one of the
safety.py reasons, a hazard stops the pipeline on the cycle it appears, and once stopped
v_cmd stays 0.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive import config
from semiactive.core import supervisor as safety
from semiactive.core.pipeline import (
    PHASE_DONE,
    PHASE_STOPPED,
    ContactPipeline,
)
from semiactive.core.supervisor import Measurement, Supervisor
from semiactive.estimation.build import build_estimator

ROOT = Path(__file__).resolve().parents[1]
REASONS = {safety.COMPLETED, safety.FORCE_LIMIT, safety.SPEED_LIMIT, safety.WORKSPACE,
           safety.SENSOR_STALE, safety.SENSOR_INVALID, safety.ROBOT_DISCONNECTED,
           safety.PROTECTIVE_STOP, safety.INTERRUPTED, safety.OVERRUN, safety.INTERNAL_ERROR}
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

CONFIGS = {
    "balloon": config.load(ROOT / "config" / "balloon.yaml", ["trial.duration=0.3"]),
    "rls": config.load(ROOT / "config" / "balloon.yaml",
                       ["learning.method=rls", "trial.duration=0.3"]),
    # the widest limits a config may ask for (the code ceilings); _run widens the supervisor's
    # own limits beyond them (UNBOUNDED) so that absurd values reach the controller and estimator
    "unbounded": config.load(ROOT / "config" / "balloon.yaml",
                             ["safety.max_force=200", "safety.max_travel=0.5",
                              "safety.max_penetration=0.1", "trial.duration=0.3",
                              "safety.speed_clamp_cycles=100"]),
}
UNBOUNDED = {"max_force": math.inf, "max_travel": 1e300, "max_penetration": 1e300,
             "speed_clamp_cycles": 1000000}

wild = st.floats(allow_nan=True, allow_infinity=True)
absurd = st.one_of(wild, st.sampled_from([0.0, -0.0, 1e-320, 1e308, -1e308, 5e-3, 0.02]))


@st.composite
def measurement_steps(draw):
    """(dt, s, sdot, force, force_age, valid, robot_ok, pstop): mostly sane, sometimes not."""
    sane = draw(st.integers(0, 4)) > 0
    if sane:
        dt = draw(st.sampled_from([0.01, 0.01, 0.01, 0.02, 0.0]))
        s = draw(st.floats(-0.01, 0.05))
        sdot = draw(st.floats(-0.1, 0.1))
        force = draw(st.floats(-2.0, 30.0))
        age = draw(st.sampled_from([0.002, 0.002, 0.012, 0.05]))
        return dt, s, sdot, force, age, True, True, False
    dt = draw(st.one_of(st.sampled_from([0.01, -0.01, -5.0, 1e6]), wild))
    return (dt, draw(absurd), draw(absurd), draw(absurd), draw(absurd), draw(st.booleans()),
            draw(st.booleans()), draw(st.booleans()))


def _run(cfg, steps, unbounded=False):
    pipe = ContactPipeline(cfg, build_estimator(cfg), start_time=0.0)
    if unbounded:
        lim = dataclasses.replace(pipe.supervisor.limits, **UNBOUNDED)
        pipe.supervisor = Supervisor(lim)
        pipe.params = dataclasses.replace(pipe.params, limits=lim)
    t = 0.0
    stopped_at = None
    results = []
    for k, (dt, s, sdot, force, age, valid, ok, pstop) in enumerate(steps):
        t = t + dt
        m = Measurement(t, s, sdot, force, t - age, valid, ok, pstop)
        res = pipe.step(m)
        results.append((m, res))
        assert math.isfinite(res.v_cmd), (k, m, res)
        # config validation keeps retract_speed <= max_speed: one bound for every phase
        assert abs(res.v_cmd) <= cfg.safety.max_speed + 1e-12, (k, m, res)
        if res.stop_reason is not None:
            assert res.stop_reason in REASONS, res.stop_reason
        if stopped_at is not None:
            assert res.v_cmd == 0.0 and res.phase in (PHASE_STOPPED, PHASE_DONE)
            assert pipe.v_cmd == 0.0
        if res.phase in (PHASE_STOPPED, PHASE_DONE) and stopped_at is None:
            stopped_at = k
            assert res.v_cmd == 0.0
            assert pipe.stop_reason in REASONS
    return pipe, results, stopped_at


@SETTINGS
@given(st.sampled_from(sorted(CONFIGS)), st.lists(measurement_steps(), min_size=1,
                                                   max_size=80))
def test_random_measurements_never_give_a_bad_command(name, steps):
    _run(CONFIGS[name], steps, unbounded=name == "unbounded")


HAZARDS = {
    # kind: (measurement fields to change, expected reason)
    "protective_stop": ({"protective_stop": True}, safety.PROTECTIVE_STOP),
    "robot_lost": ({"robot_ok": False}, safety.ROBOT_DISCONNECTED),
    "s_nan": ({"s": math.nan}, safety.ROBOT_DISCONNECTED),
    "s_inf": ({"s": math.inf}, safety.ROBOT_DISCONNECTED),
    "t_nan": ({"t": math.nan}, safety.INTERNAL_ERROR),
    "sdot_inf": ({"sdot": -math.inf}, safety.INTERNAL_ERROR),
    "t_backwards": ({"t": -1.0}, safety.INTERNAL_ERROR),
    "force_absurd": ({"force": 1e9}, safety.FORCE_LIMIT),
    "force_negative_absurd": ({"force": -1e300}, safety.FORCE_LIMIT),
    "s_absurd": ({"s": 1e6}, safety.WORKSPACE),
    "s_behind": ({"s": -1e6}, safety.WORKSPACE),
}


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(HAZARDS)),
       st.lists(st.tuples(st.floats(0.0, 0.02), st.floats(-1.0, 20.0)), min_size=0,
                max_size=60),
       st.integers(1, 30))
def test_a_hazard_stops_on_its_cycle(kind, sane, tail):
    """Sane cycles (approach, contact), then one hazard: stopped on that cycle with the named
    reason; the following cycles (sane again) command 0."""
    cfg = CONFIGS["balloon"]
    pipe = ContactPipeline(cfg, build_estimator(cfg), start_time=0.0)
    t = 0.0
    for s, f in sane:
        t += 0.01
        res = pipe.step(Measurement(t, s, 0.0, f, t - 0.002))
        if res.phase in (PHASE_STOPPED, PHASE_DONE):
            return  # a sane sequence may finish (hold over) before the hazard
    fields = {"t": t + 0.01, "s": 0.01, "sdot": 0.0, "force": 5.0, "force_t": t + 0.008}
    change, reason = HAZARDS[kind]
    fields.update(change)
    if kind == "t_backwards":
        fields["t"] = t - 1.0 if t > 0 else -1.0
        if not sane:  # no previous cycle: nothing went backwards; prime one
            pipe.step(Measurement(0.5, 0.0, 0.0, 0.0, 0.5))
    res = pipe.step(Measurement(**fields))
    assert res.phase == PHASE_STOPPED and res.v_cmd == 0.0
    assert res.stop_reason == reason and pipe.stop_reason == reason
    for _ in range(tail):
        t += 10.0
        res = pipe.step(Measurement(t, 0.0, 0.0, 5.0, t))
        assert res.v_cmd == 0.0 and res.phase == PHASE_STOPPED and res.stop_reason is None
    assert pipe.stop_reason == reason


@settings(max_examples=80, deadline=None)
@given(st.lists(st.one_of(st.just("nan"), st.just("inf"), st.just("flag"), st.just("ok")),
                min_size=1, max_size=40))
def test_bad_sensor_runs_stop_with_sensor_invalid(kinds):
    """Invalid samples are tolerated singly; ``safety.invalid_samples`` in a row stop."""
    cfg = CONFIGS["balloon"]
    n = cfg.safety.invalid_samples
    pipe = ContactPipeline(cfg, build_estimator(cfg), start_time=0.0)
    run = 0
    for k, kind in enumerate(kinds):
        t = 0.01 * (k + 1)
        f, valid = {"nan": (math.nan, True), "inf": (math.inf, True),
                    "flag": (3.0, False), "ok": (0.0, True)}[kind]
        res = pipe.step(Measurement(t, 0.0, 0.0, f, t - 0.002, valid))
        run = 0 if kind == "ok" else run + 1
        assert math.isfinite(res.v_cmd)
        if run >= n:
            assert res.stop_reason == safety.SENSOR_INVALID and res.v_cmd == 0.0
            return
        assert res.phase not in (PHASE_STOPPED, PHASE_DONE), (k, res)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 20), st.floats(0.0, 0.5))
def test_frozen_sensor_stops_with_sensor_stale(fresh, frozen_t):
    """A sample whose time stops advancing: sensor_stale after stale_periods periods."""
    cfg = CONFIGS["balloon"]
    lim = cfg.safety.stale_periods / cfg.trial.rate_hz
    pipe = ContactPipeline(cfg, build_estimator(cfg), start_time=0.0)
    t = 0.0
    for _ in range(fresh):
        t += 0.01
        assert pipe.step(Measurement(t, 0.0, 0.0, 0.0, t)).stop_reason is None
    ft = t - frozen_t
    t_last_new = t
    first = True
    while True:
        t += 0.01
        res = pipe.step(Measurement(t, 0.0, 0.0, 0.0, ft))
        if first and fresh == 0:
            t_last_new = t  # the first sample ever is new whatever its time
        first = False
        if res.stop_reason is not None:
            assert res.stop_reason == safety.SENSOR_STALE
            assert t - t_last_new > lim - 1e-9
            assert t - t_last_new <= lim + 0.01 + 1e-9
            break
        assert t - t_last_new <= lim + 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=60))
def test_late_cycles_stop_with_overrun(late):
    """``safety.overrun_cycles`` late cycles in a row give overrun; fewer never do."""
    cfg = CONFIGS["balloon"]
    n = cfg.safety.overrun_cycles
    sup = ContactPipeline(cfg, build_estimator(cfg)).supervisor
    run = 0
    for k, is_late in enumerate(late):
        run = run + 1 if is_late else 0
        verdict = sup.cycle_timing(is_late)
        assert verdict == (safety.OVERRUN if run >= n else None), (k, late)

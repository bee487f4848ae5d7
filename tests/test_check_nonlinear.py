"""``semiactive check`` backed by the nonlinear model: the failure rule, the verdict and which
criterion decided it, and its agreement with ``simulate`` on cases it must get right."""

import math

import numpy as np
import pytest

from semiactive.analysis.check import (
    PHASE_SEEDS,
    margin_grid,
    nonlinear_verdict,
    refusal,
    run_failure,
    trace_failure,
)
from semiactive.analysis.tune import _with_gains, sample_gains
from semiactive.config import load
from semiactive.worlds.sim import simulate

BALLOON = "config/balloon_fixed.yaml"
PLATE = "config/aluminum_plate_fixed.yaml"
NOMINAL = ["safety.check_stiffness_margin=1", "safety.check_delay_ticks=0"]
TRUTH = ["trial.retract=false", "safety.max_penetration=0.25"]  # as check's runs (ceiling)
#: the paper's balloon gains (Table 2); the shipped balloon.yaml carries tuned ones
PAPER = ["controller.lambda=2e4", "controller.bf=50", "controller.bv_max=.inf"]


def test_failure_rule_names_each_criterion():
    fd = 10.0
    assert run_failure("completed", 0, False, 0.5, fd) is None
    assert run_failure("force_limit", 0, False, 0.0, fd) == "stop: force_limit"
    assert run_failure("completed", 2, True, 20.0, fd) == "bounce"
    assert run_failure("completed", 0, True, 0.5, fd) == "does not settle"
    assert run_failure("completed", 0, False, 1.01, fd) == "limit cycle"   # > 2 x 5 % of F_d
    assert run_failure("completed", 0, False, 0.99, fd) is None


def test_margin_grid_spans_the_configured_margin():
    factors, ticks = margin_grid(load(BALLOON))
    assert factors[0] == pytest.approx(0.5) and factors[-1] == pytest.approx(2.0)
    assert 1.0 in factors and len(factors) == 5
    d = load(BALLOON).safety.check_delay_ticks
    assert ticks == [0.0, 0.5 * d, d]
    assert margin_grid(load(BALLOON, NOMINAL)) == ([1.0], [0.0])


def test_paper_balloon_gains_stable_as_configured_but_bounce_on_a_stiffer_wall():
    nominal = nonlinear_verdict(load(BALLOON, PAPER + NOMINAL))
    assert nominal.stable and nominal.decided_by == "all criteria passed"
    assert len(nominal.runs) == PHASE_SEEDS and all(r.failure is None for r in nominal.runs)
    v = nonlinear_verdict(load(BALLOON, PAPER))
    assert not v.stable and v.linear_stable      # the linear radius alone said stable
    # the corrected plant: they already fail to settle at x1.4, and bounce at x2
    assert v.decided_by.startswith("nonlinear model: ") and "(x1.4)" in v.decided_by
    assert len(v.runs) == 5 * 3 * PHASE_SEEDS
    failed = [r for r in v.runs if r.failure]
    # mostly on the stiffer walls (and with the extra tick of delay at the nominal one)
    assert sum(r.factor > 1.0 for r in failed) > sum(r.factor <= 1.0 for r in failed)
    assert any(r.failure == "bounce" for r in failed)
    assert any(f.startswith("nonlinear model: bounce") for f in v.failures)
    # simulate agrees: the same gains on a wall twice as stiff still lose contact at the end
    res = simulate(load(BALLOON, PAPER + TRUTH + ["environment.stiffness=1000",
                                          "robot.transport_delay=0.0085"]))
    assert trace_failure(res.columns(), res.stop_reason, 6.0, 10.0) is not None


def test_linear_criterion_decides_when_the_radius_is_above_one():
    cfg = load(PLATE, NOMINAL + ["controller.lambda=0", "controller.bf=1800",
                                 "environment.stiffness=1e5"])
    v = nonlinear_verdict(cfg)
    assert not v.stable and not v.linear_stable
    assert v.decided_by == "linear spectral radius"
    assert any(f.startswith("nonlinear model") for f in v.failures)   # both are listed


def test_paper_plant_is_judged_by_the_linear_criterion_and_says_so():
    v = nonlinear_verdict(load("config/paper_sim.yaml"))
    assert v.runs == [] and "speedl plant only" in v.notes[0]
    assert v.decided_by.startswith("linear spectral radius")


def test_check_predicts_simulate_on_random_gain_sets():
    """Seeded random sets on both configs at the configured stiffness and delay: the
    verdict matches simulate's outcome on at least 90 % and never calls stable a set that
    fails in simulate (tools/check_agreement.py measures this on 200 sets per config)."""
    agree = wrong_stable = n = 0
    for path in (BALLOON, PLATE):
        cfg = load(path, NOMINAL + TRUTH)
        for lam, bf, bv in sample_gains(cfg, 5, np.random.default_rng(21)):
            c2 = _with_gains(cfg, lam, bf, bv)
            res = simulate(c2)
            truth = trace_failure(res.columns(), res.stop_reason, c2.trial.duration,
                                  c2.controller.force_setpoint) is None
            v = nonlinear_verdict(c2)
            agree += v.stable == truth
            wrong_stable += v.stable and not truth
            n += 1
    assert n == 10
    assert agree >= math.ceil(0.9 * n)
    assert wrong_stable == 0


def test_refusal_for_the_run_preflight_is_one_line_and_can_be_overridden():
    msg = refusal(load(BALLOON, PAPER))
    assert msg is not None and "\n" not in msg
    assert "(x1.4)" in msg and "allow_unstable_gains" in msg
    assert refusal(load(BALLOON, PAPER + ["safety.allow_unstable_gains=true"])) is None
    assert refusal(load(BALLOON, PAPER + NOMINAL)) is None
    assert refusal(load(BALLOON)) is None  # the shipped (tuned) gains pass

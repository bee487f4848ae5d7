"""Stability analysis: the paper's conditions and the sampled, delayed loop."""

import math

import numpy as np
import pytest

from semiactive.analysis.stability import (
    admittance_matrix,
    analyse,
    failed_conditions,
    format_analysis,
    loop_delay_spread,
    loop_model,
    paper_conditions,
    spectral_radius,
)
from semiactive.config import load
from semiactive.core.control import bv_limit
from semiactive.worlds.sim import simulate


def test_no_delay_matches_the_hand_derived_polynomial():
    # u_n = u_{n-1} - g(K x_n + b u_{n-1}), x_{n+1} = x_n + T u_n:
    # z^2 - (2 - g b - g K T) z + (1 - g b) = 0
    M, kp2, b, k, T = 10.0, 10.0, 1800.0, 1.2e4, 0.01
    g, K = T / M, (1 + kp2) * k
    roots = np.roots([1.0, -(2 - g * b - g * K * T), 1 - g * b])
    A = admittance_matrix(M, kp2, b, k, 0.0, T, 0.0)
    assert spectral_radius(A) == pytest.approx(max(abs(roots)))


def test_papers_plate_gains_fail_on_a_stiff_environment_and_with_delay():
    cfg = load("config/aluminum_plate_fixed.yaml", ["controller.lambda=0", "controller.bf=1800"])
    assert analyse(cfg).verdict == "stable"          # the effective stiffness we assume
    stiff = load("config/aluminum_plate_fixed.yaml", ["controller.lambda=0", "controller.bf=1800",
                                                "environment.stiffness=1e5"])
    assert analyse(stiff).verdict == "unstable"
    a = analyse(load("config/aluminum_plate_fixed.yaml", ["controller.lambda=0",
                                                    "controller.bf=1800",
                                                    "environment.stiffness=1.2e4"]))
    assert a.radius_setpoint < 1.0                    # at the configured ~1.26 cycles
    assert a.radius_by_delay[2][0] > 1.0              # two cycles: unstable


def test_max_stiffness_is_the_boundary():
    a = analyse(load("config/balloon_fixed.yaml"))
    k = a.max_stiffness_setpoint
    cfg = load("config/balloon_fixed.yaml", [f"environment.stiffness={k * 0.98}"])
    assert analyse(cfg).radius_setpoint < 1.0
    cfg = load("config/balloon_fixed.yaml", [f"environment.stiffness={k * 1.05}"])
    assert analyse(cfg).radius_setpoint > 1.0


def test_shipped_configs_are_stable():
    """The paper-law configs at their environment, the scheduled ones over their range."""
    from semiactive.analysis.schedule_check import analyse_schedule

    for name in ("balloon_fixed", "aluminum_plate_fixed", "paper_sim"):
        assert analyse(load(f"config/{name}.yaml")).stable, name
    for name in ("balloon", "aluminum_plate"):
        assert analyse_schedule(load(f"config/{name}.yaml")).stable, name


def test_paper_conditions_at_the_papers_simulation_gains():
    conds = {c.name.split(":")[0]: c.holds for c in
             paper_conditions(1.0, 5000.0, 100.0, 1.0, 0.0, 1e4, 1e-3)}
    assert conds["eq. (42)"]
    assert conds["eq. (14)"]                          # b_f = M = 1: just
    # the paper says b_f = 1 satisfies (12); 1 + b_f - 2M = 0 is not > 0
    assert not conds["eq. (12) at the set point"]


def test_semi_implicit_no_delay_matches_the_hand_derived_polynomial():
    # u_n = c (u_{n-1} - g K x_n), c = 1 / (1 + g b), x_{n+1} = x_n + T u_n:
    # z^2 - (1 + c - c g K T) z + c = 0
    M, kp2, b, k, T = 10.0, 10.0, 1800.0, 1.2e4, 0.01
    g, K = T / M, (1 + kp2) * k
    c = 1.0 / (1.0 + g * b)
    roots = np.roots([1.0, -(1.0 + c - c * g * K * T), c])
    A = admittance_matrix(M, kp2, b, k, 0.0, T, 0.0, integrator="semi-implicit")
    assert spectral_radius(A) == pytest.approx(max(abs(roots)))


@pytest.mark.parametrize("delay", [0.0, 1.26, 2.5])
def test_bv_limit_is_where_the_velocity_update_stops_being_monotone(delay):
    # without an environment the loop's velocity eigenvalue is 1 - g b (explicit): zero at
    # control.bv_limit, negative (sign-reversing) beyond; semi-implicit 1/(1 + g b) > 0 always
    M, bf, T = 10.0, 400.0, 0.01
    cap = bv_limit(M, bf, 1.0 / T, "explicit")
    for bv in (0.9 * cap, 1.1 * cap):
        eig = np.linalg.eigvals(admittance_matrix(M, 10.0, bf + bv, 0.0, 0.0, T, delay))
        velocity_mode = 1.0 - T * (bf + bv) / M
        assert np.any(np.isclose(eig, velocity_mode))
        assert (velocity_mode > 0.0) == (bv < cap)
    for b in (1e2, 1e4, 1e6):
        eig = np.linalg.eigvals(admittance_matrix(M, 10.0, b, 0.0, 0.0, T, delay,
                                                  integrator="semi-implicit"))
        assert np.all(eig.real >= -1e-12) and np.all(np.abs(eig) <= 1.0 + 1e-12)
    assert bv_limit(M, bf, 1.0 / T, "semi-implicit") == math.inf


def test_paper_sim_verdict_names_the_failed_eq_12():
    cfg = load("config/paper_sim.yaml")
    failed = failed_conditions(cfg)
    assert failed and failed[0].startswith("eq. (12) at the set point")
    verdict = format_analysis(analyse(cfg), cfg).splitlines()[-1]
    assert "eq. (12) at the set point" in verdict


def test_check_reports_the_bv_max_it_caps():
    paper = ["controller.bf=400", "controller.lambda=5e5", "controller.bv_max=1500"]
    cfg = load("config/aluminum_plate_fixed.yaml", paper + ["controller.integrator=explicit"])
    text = format_analysis(analyse(cfg), cfg)
    assert "controller.bv_max: configured 1500, used 600" in text
    cfg = load("config/aluminum_plate_fixed.yaml", paper + ["controller.integrator=semi-implicit"])
    assert "controller.bv_max" not in format_analysis(analyse(cfg), cfg)


# Linear regime of the speedL loop: lambda = 0 (b = b_f frozen), known stiffness, no noise,
# the limits at the code's ceilings (a settled run never meets them; an unstable one stops),
# 1 kHz sensor, 2 ms robot tick.
LINEAR = ["learning.method=known", "robot.acceleration=50", "safety.max_speed=0.25",
          "safety.max_force=200", "safety.max_penetration=0.25", "safety.max_travel=0.5",
          "environment.force_noise=0", "trial.retract=false", "trial.duration=3",
          "robot.profile=e-series", "sensor.rate_hz=1000", "controller.lambda=0",
          "environment.damping=0"]
N_RANDOM = 24     # gain sets per integrator
SEED = 20261215


def _settled(res, fd):
    f = res.columns()["F"][-50:]
    return abs(f.mean() - fd) < 0.01 * fd and f.std() < 0.01 * fd


@pytest.mark.parametrize("integrator", ["explicit", "semi-implicit"])
def test_loop_model_predicts_simulation_on_random_gain_sets(integrator):
    """N_RANDOM random (kp2, b_f, k_e, transport delay) sets per integrator, drawn with SEED:
    the discrete analysis for that integrator, at both ends of the delay one run can see
    (mean +/- loop_delay_spread: the run's fixed sensor and tick phases), calls each stable
    or unstable, and the simulator (the real pipeline on the speedL plant) settles exactly
    when it says stable. Sets whose ends disagree, or within 2 % of the boundary, cannot be
    decided by the mean-delay model and are skipped."""
    rng = np.random.default_rng(SEED)
    seen = {True: 0, False: 0}
    for _ in range(N_RANDOM):
        kp2 = rng.uniform(1.0, 20.0)
        bf = 10 ** rng.uniform(1.7, 3.7)          # 50 .. 5000 N s/m
        k = 10 ** rng.uniform(2.5, 4.3)           # 316 .. 2e4 N/m
        delay = rng.uniform(0.0, 0.015)           # 0 .. 1.5 control periods of transport
        cfg = load("config/aluminum_plate_fixed.yaml", LINEAR + [
            f"controller.integrator={integrator}", f"controller.kp2={kp2}",
            f"controller.bf={bf}", f"environment.stiffness={k}",
            f"robot.transport_delay={delay}"])
        model, spread = loop_model(cfg), loop_delay_spread(cfg)
        ends = [model.radius(k, 0.0, model.delay + e) for e in (-spread, spread)]
        if (ends[0] < 1.0) != (ends[1] < 1.0) or any(0.98 <= r <= 1.02 for r in ends):
            continue
        res = simulate(cfg)
        assert _settled(res, cfg.controller.force_setpoint) == (ends[0] < 1.0), \
            (kp2, bf, k, delay, ends)
        seen[ends[0] < 1.0] += 1
    assert seen[True] >= 3 and seen[False] >= 3, seen


@pytest.mark.parametrize("integrator", ["explicit", "semi-implicit"])
def test_damping_pencil_reproduces_the_matrix_at_any_damping(integrator):
    cfg = load("config/aluminum_plate_fixed.yaml", [f"controller.integrator={integrator}"])
    model = loop_model(cfg)
    a0, da, s = model.damping_pencil(4000.0)
    for b in (0.0, 37.0, 400.0, 1900.0, 2.5e4):
        np.testing.assert_allclose(a0 + s(b) * da, model.matrix(4000.0, b), atol=1e-12)

"""Closed-loop simulation: the paper's controller on the speedL and force-driven plants."""

import numpy as np
import pytest

from semiactive.config import load
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate

# the widest the code ceilings allow (semiactive.config.limits)

def run(name, overrides=()):
    cfg = load(f"config/{name}.yaml", list(overrides))
    res = simulate(cfg)
    return cfg, res, trial_metrics(res.columns(), cfg.controller.force_setpoint)


@pytest.mark.parametrize("method", ["known", "lbfgs", "rls"])
def test_balloon_force_settles_at_setpoint(method):
    cfg, res, m = run("balloon", [f"learning.method={method}"])
    assert res.stop_reason == "completed"
    assert abs(m["final_force_N"] - 10.0) <= 0.1  # within 1 %
    assert m["contact_losses"] == 0


def test_lbfgs_learns_balloon_stiffness_within_5_percent():
    _, _, m = run("balloon", ["learning.method=lbfgs"])
    assert abs(m["k_e_estimate"] - 500.0) <= 25.0


def test_semi_active_damping_cuts_overshoot_on_balloon():
    """Semi-active damping (shipped lambda = 9e5, bv_max = 300) against the same b_f = 100 with
    lambda = 0, on the default config/balloon_fixed.yaml (semi-implicit step), the damping law
    isolated from learning (learning.method=known), seeds 1-4 (sensor and robot-tick phases,
    noise). Measured (seeds 0-8): overshoot 5.7-7.8 % against 47.8-57.0 %, ratio 0.115-0.139
    (seeds 1-4: 0.119, 0.123, 0.117, 0.132). Bound: the ratio below 0.25 at every seed, about
    twice the worst seen, so it fails if semi-active damping stops cutting the overshoot by
    at least a factor 4; and lambda = 0 must still overshoot over 40 % (else the comparison
    says nothing)."""
    ratios = []
    for seed in (1, 2, 3, 4):
        pct = []
        for extra in ([], ["controller.lambda=0"]):
            cfg = load("config/balloon_fixed.yaml", ["learning.method=known", *extra])
            assert cfg.controller.integrator == "semi-implicit"
            res = simulate(cfg, seed=seed)
            assert res.stop_reason == "completed"
            pct.append(trial_metrics(res.columns(), cfg.controller.force_setpoint)
                       ["overshoot_pct"])
        with_sa, without = pct
        assert without > 40.0, (seed, without)
        ratios.append(with_sa / without)
    assert max(ratios) < 0.25, ratios


def test_surface_is_detected_not_given():
    cfg, res, _ = run("balloon", ["learning.method=known", "environment.force_noise=0.05"])
    cols = res.columns()
    surface = (cols["s"] - cols["x"])[np.isfinite(cols["x"])]
    assert cfg.trial.surface_distance is None
    # the truth (start 3 cm before the surface) is only in the plant
    assert abs(surface[0] - cfg.robot.start_distance) < 1e-3


def test_plate_settles_with_both_published_controllers():
    for extra in ([], ["controller.lambda=0", "controller.bf=1800"]):
        _, res, m = run("aluminum_plate", ["learning.method=known", *extra])
        assert res.stop_reason == "completed"
        assert abs(m["final_force_N"] - 50.0) <= 0.5


def test_hunt_crossley_balloon_learns_the_secant_stiffness():
    cfg, res, m = run("balloon_hunt_crossley")
    assert res.stop_reason == "completed"
    assert abs(m["final_force_N"] - 10.0) <= 0.2
    secant = res.truth["stiffness"]          # F_d / x(F_d) of the true wall
    assert abs(secant - 500.0) < 1.0
    assert abs(m["k_e_estimate"] - secant) <= 0.1 * secant


def test_paper_plant_reaches_setpoint_and_learns():
    cfg, res, m = run("paper_sim", ["trial.duration=0.3"])
    assert res.stop_reason == "completed"
    assert abs(m["final_force_N"] - 10.0) < 0.1
    assert abs(m["k_e_estimate"] - 1e4) < 100.0


# "the discrete analysis predicts the simulator's stable/unstable split" is specified in
# tests/test_stability.py::test_loop_model_predicts_simulation_on_random_gain_sets (both
# integrators, judged at both ends of the delay a run can see) and, for `check`'s full verdict,
# tests/test_check_nonlinear.py::test_check_predicts_simulate_on_random_gain_sets.

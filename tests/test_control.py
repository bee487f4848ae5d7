"""The paper's control law and the admittance step, against hand-computed values."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from semiactive.config import ConfigError, load
from semiactive.core.control import (
    Gains,
    HybridController,
    admittance_step,
    approach_reference,
    bv_limit,
    contact_force_command,
    free_motion_force,
    gains_from_config,
    imposed_limits,
    integrated_force,
    semi_active_damping,
)

finite = st.floats(-1e3, 1e3, allow_nan=False)
positive = st.floats(0.0, 1e6, allow_nan=False)


def test_free_motion_force_is_eq3_top():
    # M xdd_d + kp1 (x_d - x) + kd (xdot_d - xdot) = 1*2 + 5000*0.1 + 100*(-0.5) = 452
    assert free_motion_force(1.0, 5000.0, 100.0, x=-0.6, xdot=1.5, x_d=-0.5, xdot_d=1.0,
                             xdd_d=2.0) == pytest.approx(452.0)


def test_contact_force_is_eq9_bottom():
    # F_d + kp2 (F_d - F) - (b_f + b_v) xdot = 10 + 10*(10-4) - (50+200)*0.02 = 65
    assert math.isclose(contact_force_command(10.0, 10.0, 50.0, 200.0, force=4.0, xdot=0.02),
                        65.0)


def test_semi_active_damping_is_eq7():
    assert semi_active_damping(0.0, 0.02, 20000.0, math.inf, True) == 400.0
    assert semi_active_damping(0.03, 0.02, 20000.0, 150.0, True) == 150.0
    assert semi_active_damping(0.02, 0.02, 20000.0, math.inf, True) == 0.0
    assert semi_active_damping(-0.01, 0.02, 20000.0, math.inf, False) == 0.0


@given(x=finite, x_fd=finite, lam=positive, bv_max=positive, contact=st.booleans())
def test_virtual_damping_is_nonnegative_saturated_and_zero_in_free_motion(x, x_fd, lam, bv_max,
                                                                         contact):
    bv = semi_active_damping(x, x_fd, lam, bv_max, contact)
    assert 0.0 <= bv <= bv_max
    if not contact:
        assert bv == 0.0


def test_lambda_zero_gives_controller_3():
    g = Gains(10.0, 1000.0, 10.0, 10.0, 50.0, 0.0, math.inf, 10.0)
    out = HybridController(g).force(True, x=0.005, xdot=0.01, force=3.0, x_fd=0.02)
    assert out.bv == 0.0
    assert math.isclose(out.f_c, 10.0 + 10.0 * 7.0 - 50.0 * 0.01)


def test_controller_switches_law_with_contact():
    g = Gains(10.0, 1000.0, 10.0, 10.0, 50.0, 20000.0, math.inf, 10.0)
    c = HybridController(g)
    free = c.force(False, x=-0.01, xdot=0.03, force=0.0, x_fd=0.02, x_d=-0.009, xdot_d=0.03)
    touch = c.force(True, x=0.0, xdot=0.03, force=1.0, x_fd=0.02)
    assert not free.in_contact and math.isclose(free.f_c, 1000.0 * 0.001)
    assert touch.in_contact and math.isclose(touch.bv, 400.0)
    assert math.isclose(touch.f_c, 10.0 + 90.0 - 450.0 * 0.03)


@given(v=finite, fc=finite, fe=finite, m=st.floats(0.1, 100.0), dt=st.floats(1e-4, 0.1),
       n=st.integers(1, 50))
def test_admittance_step_is_exact_for_constant_force(v, fc, fe, m, dt, n):
    w = v
    for _ in range(n):
        w = admittance_step(w, fc, fe, m, dt)
    assert math.isclose(w, v + n * dt * (fc - fe) / m, rel_tol=1e-9, abs_tol=1e-9)


def test_approach_reference_reproduces_paper_trajectory():
    # accel 2 from rest at -1: x_d = t^2 - 1
    for t in (0.0, 0.25, 0.5, 0.99):
        r = approach_reference(t, -1.0, 100.0, 2.0)
        assert math.isclose(r.x, t * t - 1.0, abs_tol=1e-12)
        assert math.isclose(r.v, 2.0 * t, abs_tol=1e-12)
    cruise = approach_reference(1.0, 0.0, 0.03, 0.5)
    assert cruise.v == 0.03 and cruise.a == 0.0


# --- the admittance integrators (controller.integrator) -----------------------------------

def test_semi_implicit_step_is_the_issue_formula():
    # v+ = (v + T/M (F_d + kp2 (F_d - F) - F_e)) / (1 + T (b_f + b_v) / M), by hand:
    # v = 0.02, F = F_e = 4, F_d = 10, kp2 = 10, b = 50 + 200, M = 10, T = 0.01
    # numerator 0.02 + 0.001 * (10 + 60 - 4) = 0.086; denominator 1 + 0.25 = 1.25
    g = Gains(10.0, 1000.0, 10.0, 10.0, 50.0, 20000.0, 200.0, 10.0, "semi-implicit")
    out = HybridController(g).force(True, x=0.0, xdot=0.02, force=4.0, x_fd=0.02)
    assert out.bv == 200.0 and out.damping == 250.0
    v = admittance_step(0.02, out.f_c, 4.0, 10.0, 0.01, out.damping, "semi-implicit")
    assert math.isclose(v, 0.086 / 1.25, rel_tol=1e-12)


def test_explicit_step_ignores_the_damping_argument():
    assert admittance_step(0.02, 65.0, 4.0, 10.0, 0.01, 1e6, "explicit") == \
        admittance_step(0.02, 65.0, 4.0, 10.0, 0.01)


@given(b=st.floats(0.0, 1e7), v0=st.floats(-1.0, 1.0), integrator=st.sampled_from(
    ["explicit", "semi-implicit"]))
def test_velocity_update_is_monotone_up_to_bv_limit_and_always_when_semi_implicit(b, v0,
                                                                                  integrator):
    # no force error: only the damping acts on the speed; monotone = no sign reversal and
    # no growth
    M, T = 10.0, 0.01
    if b > bv_limit(M, 0.0, 1.0 / T, integrator):
        return
    v = admittance_step(v0, -b * v0, 0.0, M, T, b, integrator)
    assert abs(v) <= abs(v0) + 1e-15 and v * v0 >= 0.0


def test_bv_limit_is_m_over_t_minus_bf_explicit_and_none_semi_implicit():
    assert bv_limit(10.0, 400.0, 100.0, "explicit") == 600.0
    assert bv_limit(10.0, 1200.0, 100.0, "explicit") == 0.0
    assert bv_limit(10.0, 400.0, 100.0, "semi-implicit") == math.inf
    with pytest.raises(ValueError, match="integrator"):
        bv_limit(10.0, 400.0, 100.0, "implicit")


@pytest.mark.parametrize("integrator", ["explicit", "semi-implicit"])
def test_admittance_step_is_elementwise_on_arrays(integrator):
    rng = np.random.default_rng(3)
    v, fc, fe, b = rng.normal(size=(4, 50)) * [[0.1], [50.0], [20.0], [1e3]]
    b = np.abs(b)
    vec = admittance_step(v, fc, fe, 10.0, 0.01, b, integrator)
    one = [admittance_step(float(v[i]), float(fc[i]), float(fe[i]), 10.0, 0.01, float(b[i]),
                           integrator) for i in range(50)]
    assert vec.shape == (50,) and np.array_equal(vec, np.array(one))


def test_semi_active_damping_is_elementwise_on_arrays():
    x = np.array([0.0, 0.03, 0.02, -0.01])
    contact = np.array([True, True, True, False])
    bv = semi_active_damping(x, 0.02, np.array([2e4, 2e4, 2e4, 2e4]), 150.0, contact)
    assert bv.tolist() == [150.0, 150.0, 0.0, 0.0]
    assert semi_active_damping(x, 0.02, 2e4, np.inf, contact) == pytest.approx([400.0, 200.0,
                                                                                0.0, 0.0])


def test_imposed_limits_name_the_capped_bv_max_and_nothing_when_semi_implicit():
    paper = ["controller.bf=400", "controller.lambda=5e5", "controller.bv_max=1500"]
    cfg = load("config/aluminum_plate_fixed.yaml", paper + ["controller.integrator=explicit"])
    lims = imposed_limits(cfg)
    assert [(k, c, u) for k, c, u, _ in lims] == [("controller.bv_max", 1500.0, 600.0)]
    assert gains_from_config(cfg).bv_max == 600.0
    cfg = load("config/aluminum_plate_fixed.yaml", paper + ["controller.integrator=semi-implicit"])
    assert imposed_limits(cfg) == []
    assert gains_from_config(cfg).bv_max == 1500.0


def test_imposed_limits_report_the_stale_time_floor():
    cfg = load("config/balloon_fixed.yaml", ["trial.rate_hz=500", "sensor.rate_hz=500",
                                       "controller.integrator=semi-implicit"])
    (lim,) = imposed_limits(cfg)
    assert lim.key == "safety.stale_periods" and lim.configured == pytest.approx(0.006)
    assert lim.used == pytest.approx(0.015)       # the 15 ms floor (3 periods are 6 ms)


def test_semi_implicit_with_measured_velocity_is_refused():
    with pytest.raises(ConfigError, match="controller.integrator"):
        load("config/balloon_fixed.yaml", ["controller.integrator=semi-implicit",
                                     "controller.velocity_source=measured"])


@given(v=st.floats(-1.0, 1.0), fc=finite, fe=finite, b=st.floats(0.0, 1e6),
       integrator=st.sampled_from(["explicit", "semi-implicit"]))
def test_integrated_force_is_the_force_the_step_integrated(v, fc, fe, b, integrator):
    # the logged F_c (and what a force-driven plant receives) reproduces the new speed
    v_new = admittance_step(v, fc, fe, 10.0, 0.01, b, integrator)
    f = integrated_force(fc, b, v, v_new, integrator)
    assert math.isclose(v + 0.01 * (f - fe) / 10.0, v_new, rel_tol=1e-9, abs_tol=1e-9)
    if integrator == "explicit":
        assert f == fc


def test_imposed_limits_report_a_prior_stiffness_outside_k_min_k_max():
    cfg = load("config/balloon_fixed.yaml", ["learning.k_min=100"])      # z0[0] = 50
    (lim,) = imposed_limits(cfg)
    assert (lim.key, lim.configured, lim.used) == ("learning.z0[0]", 50.0, 100.0)


@pytest.mark.parametrize("integrator, method", [("explicit", "euler"),
                                                ("semi-implicit", "backward_diff")])
def test_integrators_are_scipys_euler_and_backward_difference_of_the_damper(integrator,
                                                                             method):
    # outside reference: the damper M vdot = u - b v discretised by scipy.signal
    # (forward Euler / backward difference), u = F_d + kp2 (F_d - F) - F_e held over the step
    from scipy.signal import cont2discrete

    M, b, T, v, u = 10.0, 1900.0, 0.01, 0.05, 37.0
    (ad,), (bd,) = cont2discrete((np.array([[-b / M]]), np.array([[1.0 / M]]),
                                  np.array([[1.0]]), np.array([[0.0]])), T, method=method)[:2]
    f_c = u - b * v                      # the law's force with its damping at the current v
    assert admittance_step(v, f_c, 0.0, M, T, b, integrator) == pytest.approx(
        ad[0] * v + bd[0] * u, rel=1e-12)

"""Algorithm 1 as the paper writes it (``learning.variant: paper``), Wang et al. 2020 eqs.
(17)-(31): one-sample cost, raw variables, B0 = I, weak Wolfe, epsilon on the raw gradient."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import ConfigError, from_dict
from semiactive.core.pipeline import ContactPipeline
from semiactive.estimation.build import build_estimator
from semiactive.estimation.estimators import WindowedEstimator, safe_x_fd
from semiactive.estimation.optimiser import lbfgs_minimize, weak_wolfe_line_search
from semiactive.estimation.paper import PaperLbfgsEstimator, sample_cost

K, B = 500.0, 5.0  # the balloon of config/balloon.yaml [N/m, N s/m]


def kelvin_voigt_press(k=K, b=B, fs=100.0, duration=3.0, depth=0.02, tau=0.15):
    """Noiseless (x, xdot, F) of a press into a Kelvin-Voigt wall: x(t) rises to ``depth``
    with a decaying ripple (excites both x and xdot), F = k x + b xdot exactly."""
    out = []
    for i in range(1, int(duration * fs)):
        t = i / fs
        e = math.exp(-t / tau)
        x = depth * (1.0 - e * math.cos(12.0 * t))
        v = depth * e * (math.cos(12.0 * t) / tau + 12.0 * math.sin(12.0 * t))
        out.append((x, v, k * x + b * v))
    return out


def test_the_cost_is_eq17_and_its_gradient_eq20():
    fun = sample_cost(0.01, 0.05, 7.0)
    j, g = fun((400.0, 10.0))
    r = 7.0 - 400.0 * 0.01 - 10.0 * 0.05
    assert j == pytest.approx(r * r)
    assert g == pytest.approx((-2 * 0.01 * r, -2 * 0.05 * r))


def test_the_hessian_is_plus_two_phi_phi_t_not_eq21s_minus():
    """Finite differences of the gradient (20): the Hessian is +2 phi phi^T (convex), so the
    minus signs printed in eq. (21) are a slip."""
    x, v = 0.01, 0.05
    fun = sample_cost(x, v, 7.0)
    z, h = np.array([400.0, 10.0]), 1e-3
    hess = np.array([(np.array(fun(tuple(z + h * e))[1]) - np.array(fun(tuple(z - h * e))[1]))
                     / (2 * h) for e in np.eye(2)])
    assert hess == pytest.approx(2.0 * np.outer([x, v], [x, v]), rel=1e-6)
    assert np.all(np.linalg.eigvalsh(hess) >= -1e-12)


def test_every_sample_reduces_its_own_cost():
    est = PaperLbfgsEstimator(z0=(50.0, 0.0), epsilon=1e-4)
    reduced = 0
    for x, v, f in kelvin_voigt_press():
        fun = sample_cost(x, v, f)
        before = fun((est.estimate.k, est.estimate.b))[0]
        e = est.update(x, v, f)
        after = fun((e.k, e.b))[0]
        assert after <= before
        reduced += after < before
    assert reduced > 100


def test_weak_wolfe_conditions_hold_at_every_accepted_step():
    steps = []
    d1, d2 = 0.1, 0.5

    def record(res, z_old, j_old, g_old, d):
        steps.append((res, z_old, j_old, g_old, d))

    est = PaperLbfgsEstimator(z0=(50.0, 0.0), delta1=d1, delta2=d2, epsilon=1e-4, on_step=record)
    for s in kelvin_voigt_press():
        n0 = len(steps)
        est.update(*s)
        fun = sample_cost(*s)
        for res, z_old, j_old, g_old, d in steps[n0:]:
            slope0 = float(np.dot(d, g_old))
            assert slope0 < 0.0
            assert res.x == pytest.approx(np.add(z_old, np.multiply(res.alpha, d)))  # (28)
            j_new, g_new = fun(res.x)
            assert j_new <= j_old + d1 * res.alpha * slope0 + 1e-12 * abs(j_old)  # (30)
            assert float(np.dot(d, g_new)) >= d2 * slope0  # (31)
    assert len(steps) > 200


def test_weak_wolfe_search_accepts_a_step_the_strong_conditions_would_reject():
    """(31) bounds the slope from below only: a step past the minimum with a positive slope
    of any size is acceptable, unlike the strong |phi'(a)| <= delta2 |phi'(0)|."""
    def fun(z):
        return (z[0] - 1.0) ** 2, (2.0 * (z[0] - 1.0),)

    res = weak_wolfe_line_search(fun, (0.0,), (1.0,), delta1=0.1, delta2=0.5, alpha0=1.6)
    assert res.success and res.alpha == 1.6
    slope0, slope = -2.0, 2.0 * (res.x[0] - 1.0)
    assert slope > 0.5 * abs(slope0)  # strong Wolfe would reject it
    assert not weak_wolfe_line_search(fun, (0.0,), (-1.0,)).success  # ascent direction


def test_b0_is_the_identity_first_direction_is_minus_the_raw_gradient():
    seen = []
    x, v, f = 0.01, 0.05, 7.0
    PaperLbfgsEstimator(z0=(50.0, 0.0), on_step=lambda *a: seen.append(a)).update(x, v, f)
    _, _, _, g0, d0 = seen[0]
    assert d0 == pytest.approx([-g for g in g0])


def test_recovers_k_on_a_noiseless_kelvin_voigt_trace():
    e = None
    est = PaperLbfgsEstimator(z0=(50.0, 0.0), epsilon=1e-6)
    for s in kelvin_voigt_press():
        e = est.update(*s)
    assert e.k == pytest.approx(K, rel=0.01)
    assert e.trusted  # the paper feeds every estimate into x_fd


def test_epsilon_acts_on_the_raw_gradient():
    """At x = 1 mm, xdot = 0 the raw gradient is 2 x r: with epsilon = 0.1 a residual of 40 N
    (gradient 0.08) is already converged, one of 60 N (0.12) is not. The windowed estimator
    compares epsilon with the scaled gradient 2 r and moves for either."""
    z0, x = (1000.0, 0.0), 1e-3
    for r, moves in [(40.0, False), (60.0, True)]:
        est = PaperLbfgsEstimator(z0=z0, epsilon=0.1)
        e = est.update(x, 0.0, z0[0] * x + r)
        assert (e.k != z0[0]) is moves
        assert est.last.converged
        g = sample_cost(x, 0.0, z0[0] * x + r)((e.k, e.b))[1]
        assert math.hypot(*g) < 0.1
        assert WindowedEstimator(z0=z0).update(x, 0.0, z0[0] * x + r).k != z0[0]


def test_carrying_the_memory_across_samples_also_descends():
    est = PaperLbfgsEstimator(z0=(50.0, 0.0), epsilon=1e-4, carry_memory=True)
    for x, v, f in kelvin_voigt_press():
        fun = sample_cost(x, v, f)
        before = fun((est.estimate.k, est.estimate.b))[0]
        e = est.update(x, v, f)
        assert fun((e.k, e.b))[0] <= before


def test_lbfgs_minimize_with_fixed_identity_h0_uses_no_scaling():
    """fixed_h0: the direction after a pair is (29) applied to B0^-1 = I, not s.y/y.y I."""
    a = np.diag([1.0, 100.0])

    def fun(z):
        v = np.asarray(z)
        return float(v @ a @ v), tuple(2.0 * a @ v)

    res = lbfgs_minimize(fun, (1.0, 1.0), epsilon=1e-8, max_iterations=50, h0=1.0, weak=True,
                         fixed_h0=True)
    assert res.converged and np.allclose(res.x, 0.0, atol=1e-8)


def _cfg(**learning):
    return from_dict({"learning": {"method": "lbfgs", "z0": [50.0, 0.0], **learning}}, "t.yaml")


def test_variant_paper_builds_algorithm1_and_feeds_x_fd_from_the_first_sample():
    cfg = _cfg(variant="paper", offset=False, epsilon=1e-3)
    est = build_estimator(cfg)
    assert isinstance(est, PaperLbfgsEstimator)
    assert isinstance(build_estimator(_cfg()), WindowedEstimator)
    e = est.update(0.02, 0.0, 10.0)
    assert e.trusted and e.k == pytest.approx(500.0, rel=1e-3)
    assert safe_x_fd(e, 10.0, 50.0, 1.0, 1e7) == pytest.approx(0.02, rel=1e-3)
    ContactPipeline(cfg, est)  # the pipeline accepts it


@pytest.mark.parametrize("bad", [{"offset": True}, {"window": 5}])
def test_variant_paper_refuses_window_and_offset(bad):
    with pytest.raises(ConfigError, match="learning.variant"):
        _cfg(variant="paper", **{"offset": False, **bad})


def test_in_simulation_every_contact_sample_sets_x_fd_from_k_hat():
    """The paper's use (section 5, x_fd = F_d / k_e): in the hold, x_fd follows k_hat from the
    first sample on, with no trust delay."""
    from semiactive.config import load
    from semiactive.worlds.sim import simulate

    cfg = load("config/balloon.yaml", ["learning.variant=paper", "learning.offset=false",
                                       "trial.duration=1.0"])
    cols = simulate(cfg).columns()
    hold = (cols["phase"] == 2) & (cols["in_contact"] > 0.5)
    k = np.clip(cols["k_hat"][hold], cfg.learning.k_min, cfg.learning.k_max)
    assert hold.sum() > 50
    assert cols["x_fd"][hold] == pytest.approx(cfg.controller.force_setpoint / k, rel=1e-9)
    assert len(set(np.round(cols["k_hat"][hold], 6))) > 5  # it does learn

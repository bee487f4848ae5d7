"""Specifications for semiactive.estimation (impedance learning, paper section 4)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.core.timing import TimeAligner
from semiactive.estimation.estimators import (
    BatchLeastSquares,
    Estimate,
    FixedEstimator,
    PaperLbfgsEstimator,
    RlsEstimator,
    WindowedEstimator,
    lbfgs_direction,
    lbfgs_minimize,
    safe_x_fd,
    secant_stiffness_hc,
    weak_wolfe_line_search,
    wolfe_line_search,
)

STIFF = {"M": 1.0, "k": 1e4, "b": 20.0, "v0": 2.0}  # the paper's simulation
BALLOON = {"M": 1.0, "k": 500.0, "b": 5.0, "v0": 0.03}


def impact(M, k, b, v0, fs=100.0, phase=0.5, push=0.0, duration=1.0, x_offset=0.0):
    """Exact samples (x, xdot, F) of M xdd = push - k x - b xdot from x=0, xdot=v0.

    Samples at t_i = (i + phase) / fs after contact, until contact is lost (x <= 0) or
    ``duration``. ``x_offset`` shifts the reported x (surface at x = x_offset).
    """
    w = math.sqrt(k / M)
    zeta = b / (2.0 * math.sqrt(k * M))
    wd = w * math.sqrt(1.0 - zeta * zeta)
    xs = push / k
    c1 = -xs
    c2 = (v0 + zeta * w * c1) / wd
    out = []
    i = 0
    while (t := (i + phase) / fs) <= duration:
        e = math.exp(-zeta * w * t)
        cs, sn = math.cos(wd * t), math.sin(wd * t)
        x = xs + e * (c1 * cs + c2 * sn)
        v = e * (-zeta * w * (c1 * cs + c2 * sn) + wd * (-c1 * sn + c2 * cs))
        if x <= 0.0:
            break
        out.append((x + x_offset, v, k * x + b * v))
        i += 1
    return out


def lbfgs(**kw):
    return lambda: WindowedEstimator((1000.0, 0.0), **kw)


def feed(est, samples):
    e = est.estimate
    for s in samples:
        e = est.update(*s)
    return e


def crlb(samples, sigma, offset=False):
    """Cramer-Rao bound sigma^2 (sum phi phi^T)^-1 for exact regressors."""
    phi = np.array([[x, v, 1.0][: 3 if offset else 2] for x, v, _ in samples])
    return sigma**2 * np.linalg.inv(phi.T @ phi)


# ---------------------------------------------------------------- noise-free convergence

NOISE_FREE = [
    ("lbfgs_window0", lbfgs()),
    ("lbfgs_window2", lbfgs(window=2)),
    ("lbfgs_window5", lbfgs(window=5)),
    ("rls", lambda: RlsEstimator((1000.0, 0.0))),
]


@pytest.mark.parametrize("name,make", NOISE_FREE, ids=[n for n, _ in NOISE_FREE])
@pytest.mark.parametrize("wall", [STIFF, BALLOON], ids=["paper_sim", "balloon"])
@pytest.mark.parametrize("phase", [0.05, 0.3, 0.6, 0.95])
def test_noise_free_impact_within_three_samples(name, make, wall, phase):
    samples = impact(**wall, fs=100.0, phase=phase)
    assert len(samples) >= 3
    e = feed(make(), samples[:3])
    assert e.k == pytest.approx(wall["k"], rel=1e-3)
    assert e.b == pytest.approx(wall["b"], rel=1e-3)
    assert e.samples == 3


def test_window1_single_sample_cost_does_not_identify_b():
    """window=1 minimises one residual: after 3 samples it has not found b (a line of minima)."""
    samples = impact(**STIFF, fs=100.0, phase=0.5)
    e = feed(WindowedEstimator((1000.0, 0.0), window=1), samples[:3])
    assert abs(e.b - STIFF["b"]) > 0.05 * STIFF["b"]
    assert not e.trusted


# ---------------------------------------------------------------- noisy data versus the CRLB

NOISY = [
    ("lbfgs_window0", lbfgs()),
    ("rls", lambda: RlsEstimator((1000.0, 0.0))),
    ("batch", BatchLeastSquares),
]


@pytest.mark.parametrize("name,make", NOISY, ids=[n for n, _ in NOISY])
@pytest.mark.parametrize("sigma", [0.05, 0.5])
@pytest.mark.parametrize(
    "wall,fs,push",
    [(STIFF, 1000.0, 0.0), (BALLOON, 100.0, 5.0)],
    ids=["paper_sim_1kHz_first_contact", "balloon_100Hz_pushed"],
)
def test_noisy_k_error_within_four_crlb_sigma(name, make, sigma, wall, fs, push):
    """|k - k_e| <= 4 sqrt(CRLB_kk) for every seed.

    CRLB = sigma^2 (sum phi phi^T)^-1 with the realised (exact) regressors of the record,
    i.e. the inverse Fisher information. An efficient estimator exceeds 4 sigma with
    probability 6e-5; an estimator far from least squares (e.g. window=1) fails.
    """
    exact = impact(**wall, fs=fs, phase=0.37, push=push)
    std_k = math.sqrt(crlb(exact, sigma)[0, 0])
    assert 4.0 * std_k < 0.2 * wall["k"]  # the tolerance is not vacuous
    for seed in range(8):
        rng = random.Random(seed)
        data = [(x, v, f + rng.gauss(0.0, sigma)) for x, v, f in exact]
        e = feed(make(), data)
        assert abs(e.k - wall["k"]) <= 4.0 * std_k, (seed, e.k, std_k)


def test_window1_misses_the_crlb():
    """The CRLB test above can fail: the single-sample cost is far from efficient."""
    exact = impact(**BALLOON, fs=100.0, phase=0.37, push=5.0)
    std_k = math.sqrt(crlb(exact, 0.5)[0, 0])
    errs = []
    for seed in range(8):
        rng = random.Random(seed)
        data = [(x, v, f + rng.gauss(0.0, 0.5)) for x, v, f in exact]
        errs.append(abs(feed(WindowedEstimator(window=1), data).k - BALLOON["k"]))
    assert max(errs) > 4.0 * std_k


# ---------------------------------------------------------------- line search and two-loop


def rosenbrock(x):
    a, b = x
    f = (1.0 - a) ** 2 + 100.0 * (b - a * a) ** 2
    g = (-2.0 * (1.0 - a) - 400.0 * a * (b - a * a), 200.0 * (b - a * a))
    return f, g


def data_cost():
    """The raw (unscaled, badly conditioned) quadratic cost J(k, b) of impact data."""
    samples = impact(**BALLOON, fs=100.0, phase=0.4, push=5.0)

    def fun(z):
        k, b = z
        f = gk = gb = 0.0
        for x, v, force in samples:
            r = force - k * x - b * v
            f += r * r
            gk -= 2.0 * r * x
            gb -= 2.0 * r * v
        return f, (gk, gb)

    return fun


def quadratic3():
    a = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 0.1]])
    c = np.array([1.0, -2.0, 0.5])

    def fun(z):
        z = np.asarray(z)
        return float(0.5 * z @ a @ z - c @ z), tuple(a @ z - c)

    return fun


def assert_wolfe(res, x, f, g, d, delta1, delta2, fun, strong=True):
    dphi0 = float(np.dot(g, d))
    assert res.success and res.alpha > 0.0
    assert dphi0 < 0.0
    f_new, g_new = fun(res.x)
    assert f_new == pytest.approx(res.f, rel=1e-12, abs=1e-300)
    assert np.allclose(res.x, np.asarray(x) + res.alpha * np.asarray(d), rtol=1e-12, atol=0)
    dphi = float(np.dot(g_new, d))
    assert f_new <= f + delta1 * res.alpha * dphi0 + 1e-12 * abs(f)  # (30)
    assert dphi >= delta2 * dphi0  # (31)
    if strong:
        assert abs(dphi) <= delta2 * abs(dphi0)  # strong form


@pytest.mark.parametrize("delta1,delta2", [(0.1, 0.5), (1e-4, 0.9), (0.3, 0.3)])
@pytest.mark.parametrize(
    "fun,x0",
    [(rosenbrock, (-1.2, 1.0)), (data_cost(), (1000.0, 0.0)), (quadratic3(), (3.0, -1.0, 2.0))],
    ids=["rosenbrock", "raw_data_cost", "quadratic3"],
)
def test_every_lbfgs_step_satisfies_wolfe(fun, x0, delta1, delta2):
    steps = []

    def check(res, x, f, g, d):
        assert_wolfe(res, x, f, g, d, delta1, delta2, fun)
        steps.append(res.alpha)

    out = lbfgs_minimize(
        fun, x0, delta1, delta2, epsilon=1e-12, memory=5, max_iterations=200, on_step=check
    )
    assert len(steps) == out.iterations > 0
    if fun is rosenbrock:
        assert out.converged or out.f < 1e-14
        assert np.allclose(out.x, (1.0, 1.0), atol=1e-5)


@settings(max_examples=60, deadline=None)
@given(
    x=st.tuples(st.floats(-2, 2), st.floats(-1, 3)),
    angle=st.floats(0, 2 * math.pi),
    alpha0=st.sampled_from([1e-6, 1e-3, 1.0, 1e3]),
)
def test_line_search_on_rosenbrock_random_directions(x, angle, alpha0):
    f, g = rosenbrock(x)
    d = (math.cos(angle), math.sin(angle))
    if np.dot(g, d) > -1e-6 * np.linalg.norm(g):
        d = (-g[0], -g[1])
    if np.linalg.norm(g) < 1e-9:
        return
    res = wolfe_line_search(rosenbrock, x, d, f, g, 0.1, 0.5, alpha0=alpha0)
    assert_wolfe(res, x, f, g, d, 0.1, 0.5, rosenbrock)


@settings(max_examples=60, deadline=None)
@given(
    x=st.tuples(st.floats(-2, 2), st.floats(-1, 3)),
    angle=st.floats(0, 2 * math.pi),
    alpha0=st.sampled_from([1e-6, 1e-3, 1.0, 1e3]),
)
def test_weak_line_search_on_rosenbrock_random_directions(x, angle, alpha0):
    f, g = rosenbrock(x)
    if np.linalg.norm(g) < 1e-9:
        return
    d = (math.cos(angle), math.sin(angle))
    if np.dot(g, d) > -1e-6 * np.linalg.norm(g):
        d = (-g[0], -g[1])
    res = weak_wolfe_line_search(rosenbrock, x, d, f, g, 0.1, 0.5, alpha0=alpha0)
    assert_wolfe(res, x, f, g, d, 0.1, 0.5, rosenbrock, strong=False)


@pytest.mark.parametrize("delta1,delta2", [(0.1, 0.5), (1e-4, 0.9)])
@pytest.mark.parametrize(
    "fun,x0",
    [(rosenbrock, (-1.2, 1.0)), (data_cost(), (1000.0, 0.0)), (quadratic3(), (3.0, -1.0, 2.0))],
    ids=["rosenbrock", "raw_data_cost", "quadratic3"],
)
def test_weak_wolfe_lbfgs_with_identity_h0_satisfies_30_31_and_converges(fun, x0, delta1,
                                                                         delta2):
    """The paper's variant of the optimiser (weak Wolfe, H0 = I fixed) on generic objectives."""
    steps = []

    def check(res, x, f, g, d):
        assert_wolfe(res, x, f, g, d, delta1, delta2, fun, strong=False)
        steps.append(res.alpha)

    out = lbfgs_minimize(fun, x0, delta1, delta2, epsilon=1e-10, memory=5, max_iterations=500,
                         h0=1.0, on_step=check, weak=True, fixed_h0=True, max_evaluations=200)
    assert len(steps) == out.iterations > 0
    if fun is rosenbrock:
        assert np.allclose(out.x, (1.0, 1.0), atol=1e-4)


def test_line_search_rejects_ascent_direction():
    f, g = rosenbrock((0.0, 0.0))
    res = wolfe_line_search(rosenbrock, (0.0, 0.0), g, f, g)
    assert not res.success and res.alpha == 0.0


def dense_bfgs_inverse(h, s, y):
    """Eq. (29): B^-1 <- (I - s y'/y's) B^-1 (I - y s'/y's) + s s'/y's."""
    rho = 1.0 / float(y @ s)
    eye = np.eye(len(s))
    return (eye - rho * np.outer(s, y)) @ h @ (eye - rho * np.outer(y, s)) + rho * np.outer(s, s)


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("seed", range(5))
def test_two_loop_matches_dense_bfgs_update(n, seed):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, n))
    a = m @ m.T + 0.1 * np.eye(n)
    pairs = []
    for i in range(6):
        s = rng.normal(size=n)
        y = a @ s + 0.05 * rng.normal(size=n)
        if i == 3:  # a pair with y's <= 0 must be skipped
            y = -s
        pairs.append((tuple(s), tuple(y)))
    g = rng.normal(size=n)
    for h0 in (0.7, None):
        valid = [(np.array(s), np.array(y)) for s, y in pairs if np.dot(s, y) > 0]
        gamma = (
            h0
            if h0 is not None
            else float(valid[-1][0] @ valid[-1][1] / (valid[-1][1] @ valid[-1][1]))
        )
        h = gamma * np.eye(n)
        for s, y in valid:
            h = dense_bfgs_inverse(h, s, y)
        d = lbfgs_direction(tuple(g), pairs, h0)
        assert np.allclose(d, -h @ g, rtol=1e-10, atol=1e-12)


def test_two_loop_without_pairs_is_scaled_steepest_descent():
    assert lbfgs_direction((1.0, -2.0), [], 0.5) == [-0.5, 1.0]
    assert lbfgs_direction((1.0, -2.0, 3.0), []) == [-1.0, 2.0, -3.0]


# ---------------------------------------------------------------- surface offset


@pytest.mark.parametrize(
    "make",
    [
        lambda: WindowedEstimator((50.0, 0.0), offset=True),
        lambda: RlsEstimator((50.0, 0.0), offset=True),
        lambda: BatchLeastSquares(offset=True),
    ],
    ids=["lbfgs", "rls", "batch"],
)
def test_offset_recovers_surface_position(make):
    x0 = 1e-4  # surface 0.1 mm beyond the nominal contact position
    data = impact(**BALLOON, fs=100.0, phase=0.3, push=2.0, x_offset=x0)
    e = feed(make(), data)
    assert e.k == pytest.approx(BALLOON["k"], rel=5e-3)
    assert abs(e.x0 - x0) <= 1e-5
    biased = feed(WindowedEstimator((50.0, 0.0)), data)
    assert abs(biased.k / BALLOON["k"] - 1.0) > 0.01  # offset=False shows the bias
    assert biased.x0 == 0.0


# ---------------------------------------------------------------- excitation gating


def transient_then_steady(sigma, steady_s=5.0, fs=100.0, xdot_noise=0.0, seed=0):
    rng = random.Random(seed)
    tr = impact(**BALLOON, fs=fs, phase=0.5, push=5.0, duration=1.0)
    tr = [(x, v, f + rng.gauss(0.0, sigma)) for x, v, f in tr]
    xs = 5.0 / BALLOON["k"]
    steady = [
        (xs, rng.gauss(0.0, xdot_noise), BALLOON["k"] * xs + rng.gauss(0.0, sigma))
        for _ in range(int(steady_s * fs))
    ]
    return tr, steady


GATED = [
    ("rls_forgetting_0.98", lambda: RlsEstimator((1000.0, 0.0), forgetting=0.98)),
    ("lbfgs_window20", lbfgs(window=20)),
    ("lbfgs_window0", lbfgs()),
]


@pytest.mark.parametrize("xdot_noise", [0.0, 5e-4])
@pytest.mark.parametrize("name,make", GATED, ids=[n for n, _ in GATED])
def test_steady_contact_does_not_move_b(name, make, xdot_noise):
    tr, steady = transient_then_steady(sigma=0.05, xdot_noise=xdot_noise)
    est = make()
    b_end_transient = feed(est, tr).b
    e = feed(est, steady)
    assert abs(e.b - b_end_transient) <= 0.05 * BALLOON["b"]
    assert e.k == pytest.approx(BALLOON["k"], rel=0.01)


@pytest.mark.parametrize(
    "make",
    [
        lambda: RlsEstimator((1000.0, 0.0), forgetting=0.98, gate_xdot=0.0),
        lambda: WindowedEstimator((1000.0, 0.0), window=20, gate_xdot=0.0, gate_fraction=0.0),
    ],
    ids=["rls", "lbfgs_window20"],
)
def test_without_gating_b_drifts(make):
    """The gating test can fail: the same data ungated lose b."""
    tr, steady = transient_then_steady(sigma=0.05, xdot_noise=5e-4)
    est = make()
    b_end_transient = feed(est, tr).b
    e = feed(est, steady)
    assert abs(e.b - b_end_transient) > 0.2 * BALLOON["b"]


def test_rls_learns_b_during_the_transient():
    data = impact(**STIFF, fs=1000.0, phase=0.5)
    rng = random.Random(1)
    e = feed(
        RlsEstimator((1000.0, 0.0), forgetting=0.98),
        [(x, v, f + rng.gauss(0, 0.05)) for x, v, f in data],
    )
    assert e.b == pytest.approx(STIFF["b"], rel=0.02)


def test_window_matches_batch_least_squares_on_last_samples():
    rng = random.Random(4)
    data = [
        (x, v, f + rng.gauss(0.0, 0.05))
        for x, v, f in impact(**STIFF, fs=1000.0, phase=0.2, push=10.0, duration=0.3)
    ]
    est = WindowedEstimator((1000.0, 0.0), window=17, gate_xdot=0.0, gate_fraction=0.0)
    for i, s in enumerate(data):
        e = est.update(*s)
        if i >= 17 and i % 7 == 0:
            ref = feed(BatchLeastSquares(), data[i - 16 : i + 1])
            assert e.k == pytest.approx(ref.k, rel=1e-6)
            assert e.b == pytest.approx(ref.b, rel=1e-5, abs=1e-6)


# ---------------------------------------------------------------- trust and guards


def test_trust_rule():
    data = impact(**STIFF, fs=1000.0, phase=0.5)
    for est in (WindowedEstimator(), RlsEstimator(), BatchLeastSquares()):
        e = est.update(*data[0])
        assert not e.trusted
        e = feed(est, data[1:10])
        assert e.trusted
        est.reset()
        assert not est.estimate.trusted and est.estimate.samples == 0
    # one sample per cost bounds nothing
    assert not feed(WindowedEstimator(window=1), data).trusted
    # heavy noise, few samples: the 95 % half-width of k exceeds 5 %
    rng = random.Random(0)
    few = [(x, v, f + rng.gauss(0, 20.0)) for x, v, f in impact(**BALLOON, fs=100.0)[:6]]
    assert not feed(BatchLeastSquares(), few).trusted
    assert FixedEstimator(800.0).estimate.trusted


def test_fixed_estimator():
    est = FixedEstimator(800.0, 3.0)
    e = est.update(1e-3, 0.0, 0.8)
    assert (e.k, e.b, e.x0, e.samples, e.trusted) == (800.0, 3.0, 0.0, 1, True)
    est.update(math.nan, 0.0, 1.0)
    assert est.estimate.samples == 1


def make_all():
    return [
        WindowedEstimator(),
        WindowedEstimator(window=3),
        WindowedEstimator(window=1),
        WindowedEstimator(offset=True),
        RlsEstimator(),
        RlsEstimator(offset=True),
        BatchLeastSquares(),
        BatchLeastSquares(offset=True),
        FixedEstimator(500.0),
        PaperLbfgsEstimator(),
        PaperLbfgsEstimator(carry_memory=True),
    ]


def test_nan_and_inf_samples_are_rejected():
    data = impact(**STIFF, fs=1000.0, phase=0.5)[:20]
    for est in make_all():
        feed(est, data[:10])
        before = est.estimate
        for bad in [
            (math.nan, 0.1, 1.0),
            (1e-3, math.inf, 1.0),
            (1e-3, 0.1, -math.inf),
            (1e-3, 0.1, math.nan),
            (2.0, 0.0, 1.0),
            (1e-3, 0.0, 1e9),
        ]:
            assert est.update(*bad) == before
        e = feed(est, data[10:])
        assert e.samples == 20
        assert math.isfinite(e.k)


garbage = st.tuples(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(0.0), st.floats(-1e-2, 1e-2)),
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(0.0), st.floats(-1.0, 1.0)),
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e6, 1e6), st.just(1e300)),
)


@settings(max_examples=150, deadline=None)
@given(
    samples=st.lists(garbage, max_size=25),
    fd=st.floats(allow_nan=True, allow_infinity=True),
    k_prior=st.floats(allow_nan=True, allow_infinity=True),
    k_min=st.floats(allow_nan=True, allow_infinity=True),
    k_max=st.floats(allow_nan=True, allow_infinity=True),
)
def test_garbage_never_raises_and_x_fd_is_safe(samples, fd, k_prior, k_min, k_max):
    for est in make_all():
        for s in samples:
            e = est.update(*s)
            for args in ((10.0, 1000.0, 100.0, 1e5), (fd, k_prior, k_min, k_max)):
                x_fd = safe_x_fd(e, *args)
                assert math.isfinite(x_fd) and x_fd >= 0.0
            assert 0.0 < safe_x_fd(e, 10.0, 1000.0, 100.0, 1e5) <= 0.1


@pytest.mark.parametrize(
    "samples",
    [
        [(0.0, 0.0, 5.0)] * 50,  # zero motion
        [(1e-3 * (1 + i % 3), 0.01 * (i % 2), -500.0 * 1e-3 * (1 + i % 3)) for i in range(50)],
        [(1e-3, 0.0, 1e5)] * 20 + [(1e-3, 0.0, -1e5)] * 20,  # huge forces
        [(1e-300, 1e-300, 1.0)] * 10,
    ],
    ids=["zero_motion", "negative_stiffness", "huge_forces", "denormal_motion"],
)
def test_garbage_sequences(samples):
    for est in make_all():
        e = feed(est, samples)
        for k_prior in (800.0, math.nan, -1.0):
            x_fd = safe_x_fd(e, 10.0, k_prior, 100.0, 1e5)
            assert math.isfinite(x_fd) and 0.0 <= x_fd <= 10.0 / 100.0


def test_safe_x_fd_rule():
    trusted = Estimate(2000.0, 5.0, 0.0, 10, True)
    untrusted = Estimate(2000.0, 5.0, 0.0, 10, False)
    assert safe_x_fd(trusted, 10.0, 500.0, 100.0, 1e5) == pytest.approx(5e-3)
    assert safe_x_fd(untrusted, 10.0, 500.0, 100.0, 1e5) == pytest.approx(2e-2)
    assert safe_x_fd(trusted, 10.0, 500.0, 100.0, 1000.0) == pytest.approx(1e-2)  # clamped
    assert safe_x_fd(trusted, 10.0, 500.0, 5000.0, 1e5) == pytest.approx(2e-3)  # clamped
    neg = Estimate(-2000.0, 5.0, 0.0, 10, True)
    assert safe_x_fd(neg, 10.0, 500.0, 100.0, 1e5) == pytest.approx(2e-2)  # prior
    nan = Estimate(math.nan, 5.0, 0.0, 10, True)
    assert safe_x_fd(nan, 10.0, 50.0, 100.0, 1e5) == pytest.approx(0.1)  # clamped prior
    assert safe_x_fd(trusted, -10.0, 500.0, 100.0, 1e5) == 0.0
    assert safe_x_fd(trusted, 10.0, math.nan, math.nan, math.nan) == pytest.approx(5e-3)


# ---------------------------------------------------------------- Hunt-Crossley, time alignment


def test_secant_stiffness_hunt_crossley():
    assert secant_stiffness_hc(500.0, 1.0, 3.0) == pytest.approx(500.0)
    k, n, f = 2e5, 1.5, 10.0
    x = (f / k) ** (1.0 / n)
    assert secant_stiffness_hc(k, n, f) == pytest.approx(f / x)
    assert secant_stiffness_hc(k, n, 20.0) > secant_stiffness_hc(k, n, 10.0)
    for bad in [(0.0, 1.5, 1.0), (1.0, -1.0, 1.0), (1.0, 1.5, 0.0), (math.nan, 1.0, 1.0)]:
        with pytest.raises(ValueError):
            secant_stiffness_hc(*bad)


def test_time_skew_looks_like_damping_and_alignment_removes_it():
    """F(t - tau) ~ k x + (b - k tau) xdot: a 0.5 ms skew on 10 kN/m removes 5 N s/m."""
    fs, tau = 1000.0, 5e-4
    wall = dict(STIFF, v0=0.05)
    force = impact(**wall, fs=fs, phase=0.1, push=10.0, duration=0.05)  # t_i = (i + .1) / fs
    robot = impact(**wall, fs=fs, phase=0.1 + tau * fs, push=10.0, duration=0.05)  # t_i + tau
    n = min(len(robot), len(force))
    skewed = [(robot[i][0], robot[i][1], force[i][2]) for i in range(1, n)]
    e = feed(BatchLeastSquares(), skewed)
    assert e.b == pytest.approx(wall["b"] - wall["k"] * tau, abs=1.0)
    ta = TimeAligner(capacity=64)
    aligned = []
    for i in range(n):
        ta.push((i + 0.1) / fs + tau, robot[i][0], robot[i][1])
        if i >= 1:
            xv = ta.at((i + 0.1) / fs)  # at the force sample's own time
            assert xv is not None
            aligned.append((xv[0], xv[1], force[i][2]))
    e = feed(BatchLeastSquares(), aligned)
    assert e.b == pytest.approx(wall["b"], abs=1.0)

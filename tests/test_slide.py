"""Beyond one axis: the force is held on the surface normal while the tool slides.

Specification (issue "Beyond one axis"): on the tilted plate and on the sphere, in
``simulate`` and over the wire against the mock, the normal force stays within 10 % of F_d
after the impact transient while the tool slides at 20 mm/s, without a contact loss; the
semi-active damping shows its benefit at the impact of a slide trial. The normal force is
judged from the truth (the logged TCP pose and speed against the configured surface and
contact model), not from the controller's own estimate of it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from host_margins import MARGINS

from semiactive.config import ConfigError, load, updated
from semiactive.core.normal import NormalEstimator
from semiactive.core.path import Path, path_points, profile, profile_duration, task_frame
from semiactive.core.slide import lift
from semiactive.mock.ur.process import MockProcess, free_loopback
from semiactive.models.environment import make_contact_model
from semiactive.models.robot import START_POSITION
from semiactive.models.surface import Cylinder, Friction, Plane, Sphere, make_surface
from semiactive.trial.metrics import trial_metrics
from semiactive.trial.recorder import read_csv
from semiactive.worlds.sim import simulate
from semiactive.worlds.ur_trial import run_trial

SLIDES = ["plate_slide", "balloon_slide"]
QUIET = {"confirm": False, "progress": False, "echo": False}
PHASE_SLIDE = 6


def truth(cfg, cols) -> tuple[np.ndarray, np.ndarray]:
    """(true normal force [N], true inward normal (n, 3)) at every row's TCP state."""
    axis = np.asarray(cfg.robot.axis, dtype=float)
    point = np.asarray(START_POSITION) + cfg.robot.start_distance * axis
    surface = make_surface(cfg.environment, axis, point)
    env = cfg.environment
    contact = make_contact_model(env.model, env.stiffness, env.damping, env.exponent)
    p = np.stack([cols[f"actual_TCP_pose_{i}"] for i in range(3)], axis=1)
    v = np.stack([cols[f"actual_TCP_speed_{i}"] for i in range(3)], axis=1)
    f, normals = [], []
    for pi, vi in zip(p, v):
        x, n = surface.penetration(pi)
        f.append(contact.force(x, float(n @ vi)))
        normals.append(n)
    return np.array(f), np.array(normals)


def slide_rows(cols) -> np.ndarray:
    return cols["phase"] == PHASE_SLIDE


def assert_slide_holds_the_force(cfg, cols, label):
    fd = cfg.controller.force_setpoint
    sl = slide_rows(cols)
    assert sl.sum() * (1.0 / cfg.trial.rate_hz) >= 0.9 * Path(
        path_points(cfg.slide), cfg.slide.speed, cfg.slide.accel).duration, label
    f_true, _ = truth(cfg, cols)
    err = np.abs(f_true[sl] - fd) / fd
    assert err.max() <= 0.10, f"{label}: normal force off by {100 * err.max():.1f} % of F_d"
    c = cols["in_contact"][sl] > 0.5
    assert c.all(), f"{label}: contact lost while sliding"
    # the path was followed: the reference reached its end and the tool stayed near it
    assert np.nanmax(cols["path_s"][sl]) == pytest.approx(
        Path(path_points(cfg.slide), 1.0, 1.0).length, rel=1e-6)
    assert np.nanmax(cols["path_err"][sl]) < 3e-3, label
    # at cruise the tool moves at the configured tangential speed
    v = np.stack([cols[f"actual_TCP_speed_{i}"] for i in range(3)], axis=1)[sl]
    speed = np.linalg.norm(v, axis=1)
    assert np.median(speed) == pytest.approx(cfg.slide.speed, rel=0.1), label


# ------------------------------------------------------------------ the geometry
def test_a_plane_measures_depth_along_its_inward_normal_in_batches_too():
    n = np.array([0.0, math.sin(0.2), -math.cos(0.2)])
    plane = Plane(np.array([0.0, 0.0, 0.1]), n)
    x, normal = plane.penetration(np.array([0.0, 0.0, 0.09]))
    assert x == pytest.approx(0.01 * math.cos(0.2)) and np.allclose(normal, n)
    xs, _ = plane.penetration(np.array([[0.0, 0.0], [0.0, 0.0], [0.09, 0.11]]))
    assert xs.shape == (2,) and xs[0] == pytest.approx(-xs[1])


def test_a_sphere_and_a_cylinder_push_back_toward_their_outside():
    ball = Sphere(np.zeros(3), 0.1)
    x, n = ball.penetration(np.array([0.0, 0.0, 0.095]))
    assert x == pytest.approx(0.005) and np.allclose(n, [0.0, 0.0, -1.0])
    tube = Cylinder(np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.1)
    x, n = tube.penetration(np.array([5.0, 0.0, 0.11]))  # along the axis does not matter
    assert x == pytest.approx(-0.01) and np.allclose(n, [0.0, 0.0, -1.0])


def test_the_approach_axis_meets_each_shape_at_the_configured_surface_point():
    base = load("config/balloon_slide.yaml")
    axis = np.array(base.robot.axis)
    point = np.array([0.1, 0.2, 0.3])
    for shape in ("plane", "sphere", "cylinder"):
        cfg = updated(base, {"environment.shape": shape})
        surface = make_surface(cfg.environment, axis, point)
        x, n = surface.penetration(point)
        assert x == pytest.approx(0.0, abs=1e-12) and np.allclose(n, axis), shape


def test_friction_opposes_the_sliding_velocity_and_scales_with_the_normal_force():
    fr = Friction(mu=0.3, viscous=2.0)
    f = fr.force(10.0, np.array([0.02, 0.0, 0.0]))
    assert f[0] == pytest.approx(-(0.3 * 10.0 * math.tanh(20.0) + 2.0 * 0.02))
    assert np.allclose(fr.force(10.0, np.zeros(3)), 0.0)
    assert np.allclose(fr.force(0.0, np.array([0.02, 0.0, 0.0])), 0.0)  # no contact


# ------------------------------------------------------------------ path and lift
def test_a_rest_to_rest_profile_covers_the_length_and_ends_still():
    length, speed, accel = 0.08, 0.02, 0.1
    T = profile_duration(length, speed, accel)
    assert T == pytest.approx(0.08 / 0.02 + 0.02 / 0.1)
    assert profile(T, length, speed, accel) == (length, 0.0, 0.0)
    s_mid, v_mid, _ = profile(T / 2, length, speed, accel)
    assert v_mid == pytest.approx(speed) and s_mid == pytest.approx(length / 2)
    short = profile_duration(1e-4, speed, accel)  # a triangle: never reaches cruise
    assert profile(short / 2, 1e-4, speed, accel)[1] < speed


def test_an_arc_path_starts_at_the_contact_point_on_its_circle():
    cfg = load("config/balloon_slide.yaml")
    pts = path_points(cfg.slide)
    r = cfg.slide.arc_radius
    centre = np.array([0.0, r])  # heading 0, turning left
    assert np.allclose(pts[0], 0.0)
    assert np.allclose(np.linalg.norm(pts - centre, axis=1), abs(r), atol=1e-12)
    end_angle = math.radians(cfg.slide.arc_angle_deg)
    assert np.allclose(pts[-1], centre + r * np.array([math.sin(end_angle),
                                                       -math.cos(end_angle)]))


def test_the_lifted_slide_speed_keeps_its_task_plane_part_and_does_not_push_in():
    frame = task_frame([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])
    assert np.allclose(frame @ frame.T, np.eye(3))
    n = np.array([math.sin(0.3), 0.0, -math.cos(0.3)])
    u = 0.02 * frame[0]
    w = lift(u, n, frame[2])
    assert w @ n == pytest.approx(0.0, abs=1e-15)
    assert np.allclose(frame[:2] @ w, frame[:2] @ u)


# ------------------------------------------------------------------ normal estimation
def test_the_normal_is_found_under_friction_from_the_force_and_the_path():
    """A tool sliding on a plane tilted 15 deg with mu = 0.5: the raw force direction is
    26.6 deg off the normal; the estimate, from the force without its component along the
    surface point's travel, converges onto the normal."""
    n = np.array([math.sin(math.radians(15.0)), 0.0, -math.cos(math.radians(15.0))])
    t = np.array([math.cos(math.radians(15.0)), 0.0, math.sin(math.radians(15.0))])
    k, f_n, mu, T = 4000.0, 50.0, 0.5, 0.01
    est = NormalEstimator([0.0, 0.0, -1.0], tau=0.05, period=T, min_force=10.0)
    push = f_n * n + mu * f_n * t
    raw = math.degrees(math.acos(push @ n / np.linalg.norm(push)))
    assert raw > 25.0
    for i in range(300):
        p = 0.02 * T * i * t + (f_n / k) * n  # 20 mm/s along the surface, constant depth
        est.update(-push, p, loaded=True, sliding=True, stiffness=k)
    err = math.degrees(math.acos(min(1.0, float(est.normal @ n))))
    assert err < 0.1, err


def test_without_sliding_the_estimate_follows_the_force_direction():
    n = np.array([0.0, math.sin(0.1), -math.cos(0.1)])
    est = NormalEstimator([0.0, 0.0, -1.0], tau=0.05, period=0.01, min_force=1.0)
    for _ in range(200):
        est.update(-20.0 * n, np.zeros(3), loaded=True)
    assert np.allclose(est.normal, n, atol=1e-6)
    unloaded = NormalEstimator([0.0, 0.0, -1.0], tau=0.05, period=0.01, min_force=1.0)
    unloaded.update(-0.5 * n, np.zeros(3), loaded=True)  # below min_force: not trusted
    assert np.allclose(unloaded.normal, [0.0, 0.0, -1.0])


# ------------------------------------------------------------------ configs
@pytest.mark.parametrize("sets, key", [
    (["slide.speed=0.5"], "slide.speed"),
    (["slide.path=waypoints"], "slide.waypoints"),
    (["slide.x_axis=[0, 0, 1]"], "slide.x_axis"),
    (["simulation.plant=paper"], "slide.path"),
    (["slide.length=1.0"], "slide.path"),
    (["environment.normal=[1, 0, -0.1]"], "environment.normal"),
    (["environment.shape=cylinder", "environment.cylinder_axis=[0, 0, 1]"],
     "environment.cylinder_axis"),
    (["slide.x_axis=[0, 0, 0]"], "slide.x_axis"),
])
def test_a_slide_the_robot_cannot_follow_is_refused_naming_the_key(sets, key):
    with pytest.raises(ConfigError) as e:
        load("config/plate_slide.yaml", sets)
    assert key in str(e.value) and "\n" not in str(e.value)


def test_a_waypoint_bomb_is_refused():
    pts = ", ".join(["[0.001, 0.0]"] * 1001)
    with pytest.raises(ConfigError, match="slide.waypoints"):
        load("config/plate_slide.yaml", ["slide.path=waypoints", f"slide.waypoints=[{pts}]"])


# ------------------------------------------------------------------ closed loop
@pytest.mark.parametrize("name", SLIDES)
def test_simulate_holds_the_normal_force_while_sliding(name):
    cfg = load(f"config/{name}.yaml")
    for seed in (1, 2, 3):
        res = simulate(cfg, seed=seed)
        assert res.stop_reason == "completed", (name, seed, res.outcome.error)
        cols = res.columns()
        assert_slide_holds_the_force(cfg, cols, f"{name} seed {seed}")
        _, n_true = truth(cfg, cols)
        sl = slide_rows(cols)
        n_est = np.stack([cols["n_x"], cols["n_y"], cols["n_z"]], axis=1)[sl]
        angle = np.degrees(np.arccos(np.clip((n_est * n_true[sl]).sum(axis=1), -1, 1)))
        assert np.median(angle) < 5.0, (name, seed, np.median(angle))


def test_a_slide_on_a_waypoint_path_over_a_cylinder_completes():
    cfg = load("config/balloon_slide.yaml", [
        "environment.shape=cylinder", "environment.cylinder_axis=[0, 1, 0]",
        "slide.path=waypoints", "slide.waypoints=[[0.02, 0.0], [0.02, 0.02], [0.04, 0.02]]"])
    res = simulate(cfg)
    assert res.stop_reason == "completed", res.outcome.error
    assert_slide_holds_the_force(cfg, res.columns(), "cylinder waypoints")


def test_semi_active_damping_tames_the_impact_of_a_slide_trial():
    """Same b_f, with and without the semi-active term: the impact of the balloon slide
    overshoots at least twice as much without it."""
    cfg = load("config/balloon_slide.yaml")
    fd = cfg.controller.force_setpoint

    def overshoot(c):
        cols = simulate(c).columns()
        return trial_metrics({k: v[cols["phase"] != 0] for k, v in cols.items()},
                             fd)["overshoot_pct"]

    with_sa = overshoot(cfg)
    without = overshoot(updated(cfg, {"controller.lambda": 0.0}))
    assert without >= 2.0 * with_sa and without > 20.0, (with_sa, without)


def test_a_fixed_normal_on_a_tilted_plate_reads_the_force_along_the_axis():
    """``slide.normal: fixed`` pushes along robot.axis: on a 10 deg plate the force along
    the axis is cos(10 deg) of the normal force, and the estimate stays the axis."""
    cfg = load("config/plate_slide.yaml", ["slide.normal=fixed", "environment.friction=0"])
    res = simulate(cfg)
    assert res.stop_reason == "completed", res.outcome.error
    cols = res.columns()
    sl = slide_rows(cols)
    assert np.allclose(cols["n_z"][sl], -1.0)
    f_true, _ = truth(cfg, cols)
    ratio = np.median(cols["F"][sl] / f_true[sl])
    assert ratio == pytest.approx(math.cos(math.radians(10.0)), abs=0.01)


@pytest.mark.parametrize("name", SLIDES)
@pytest.mark.wire
def test_a_slide_over_the_wire_holds_the_normal_force(name, tmp_path):
    cfg = load(f"config/{name}.yaml", MARGINS)
    with MockProcess(cfg, host=free_loopback()) as mock:
        code, summary = run_trial(cfg, mock.host, tmp_path / "wire", **QUIET)
    assert code == 0 and summary["stop_reason"] == "completed", summary
    assert summary["retracted"] is True
    cols = read_csv(tmp_path / "wire" / "trial.csv")
    assert_slide_holds_the_force(cfg, cols, f"{name} over the wire")
    fd = cfg.controller.force_setpoint
    assert summary["slide_contact_losses"] == 0
    assert summary["slide_force_max_err_N"] <= 0.10 * fd, summary
    # the commanded twist has a tangential part: the sent speedL is a 6-vector
    sl = slide_rows(cols)
    cmd = np.stack([cols[f"cmd_speed_{i}"] for i in range(3)], axis=1)[sl]
    assert np.median(np.linalg.norm(cmd[:, :2], axis=1)) > 0.5 * cfg.slide.speed


def test_the_supervisor_clamps_the_tangential_speed_and_stops_when_it_keeps_clamping():
    from semiactive.core.supervisor import Limits, Supervisor

    cfg = load("config/plate_slide.yaml")
    sup = Supervisor(Limits.from_config(cfg))
    lim = cfg.safety.max_speed
    w, why = sup.clamp_tangential((3.0 * lim, 4.0 * lim, 0.0))
    assert why is None and math.hypot(*w) == pytest.approx(lim)
    assert w[0] / w[1] == pytest.approx(0.75)  # direction kept
    for _ in range(cfg.safety.speed_clamp_cycles - 2):
        assert sup.clamp_tangential((2.0 * lim, 0.0, 0.0))[1] is None
    assert sup.clamp_tangential((2.0 * lim, 0.0, 0.0))[1] == "speed_limit"
    assert sup.clamp_tangential((math.nan, 0.0, 0.0)) == ((0.0, 0.0, 0.0), "internal_error")

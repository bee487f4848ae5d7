"""UR10 / UR10e kinematics: the DH forward kinematics agrees with UR's published table and
with an independent product-of-exponentials model built from the arm's geometry; the
analytic inverse returns all 8 branches, each reproducing the pose; joint limits hold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from semiactive.mock.ur import kinematics as k

ARMS = [k.UR10, k.UR10E]


def _hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _poe_forward(arm: k.ArmModel, q) -> np.ndarray:
    """Flange transform from screws read off the zero configuration (arm stretched along
    -x, shoulder axis along -y): an independent model, not the DH product."""
    a2, a3 = arm.a[1], arm.a[2]
    d1, d4, d5, d6 = arm.d[0], arm.d[3], arm.d[4], arm.d[5]
    axes = [((0, 0, 1), (0, 0, 0)), ((0, -1, 0), (0, 0, d1)), ((0, -1, 0), (a2, 0, d1)),
            ((0, -1, 0), (a2 + a3, 0, d1)), ((0, 0, -1), (a2 + a3, -d4, d1)),
            ((0, -1, 0), (a2 + a3, -d4, d1 - d5))]
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # Rx(pi/2)
    m[:3, 3] = (a2 + a3, -d4 - d6, d1 - d5)
    t = np.eye(4)
    for (w, p), qi in zip(axes, q):
        w, p = np.array(w, float), np.array(p, float)
        xi = np.zeros((4, 4))
        xi[:3, :3] = _hat(w)
        xi[:3, 3] = -np.cross(w, p)
        t = t @ expm(xi * qi)
    return t @ m


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_zero_and_upright_poses_follow_from_the_published_table(arm):
    a2, a3 = arm.a[1], arm.a[2]
    d1, d4, d5, d6 = arm.d[0], arm.d[3], arm.d[4], arm.d[5]
    p0 = k.forward(arm, [0] * 6)
    assert p0[:3] == pytest.approx([a2 + a3, -(d4 + d6), d1 - d5], abs=1e-12)
    assert p0[3:] == pytest.approx([math.pi / 2, 0, 0], abs=1e-12)
    up = k.forward(arm, [0, -math.pi / 2, 0, -math.pi / 2, 0, 0])
    assert up[:3] == pytest.approx([0, -(d4 + d6), d1 - a2 - a3 + d5], abs=1e-12)


def test_ur10_and_ur10e_tables_are_ur_s_numbers():
    assert k.UR10.d == (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
    assert k.UR10.a[1:3] == (-0.612, -0.5723)
    assert k.UR10E.d == (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
    assert k.UR10E.a[1:3] == (-0.6127, -0.57155)


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_dh_forward_matches_product_of_exponentials(arm):
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        assert k.forward_matrix(arm, q) == pytest.approx(_poe_forward(arm, q), abs=1e-12)


def test_rotation_vector_round_trip_including_near_pi():
    rng = np.random.default_rng(3)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0, math.pi)
        rv = axis * angle
        m = k.rotvec_to_matrix(rv)
        assert m == pytest.approx(expm(_hat(rv)), abs=1e-12)
        assert k.matrix_to_rotvec(m) == pytest.approx(rv, abs=1e-9)
    # exactly pi: either sign of the axis is the same rotation
    rv = k.matrix_to_rotvec(k.rotvec_to_matrix([0, math.pi, 0]))
    assert abs(rv[1]) == pytest.approx(math.pi) and abs(rv[0]) + abs(rv[2]) < 1e-12


def test_rotation_vector_agrees_with_math3d():
    import math3d as m3d
    rng = np.random.default_rng(5)
    for _ in range(20):
        rv = rng.normal(size=3)
        rv *= rng.uniform(0, 3.1) / np.linalg.norm(rv)
        theirs = np.array(m3d.Orientation(rv).array)
        assert k.rotvec_to_matrix(rv) == pytest.approx(theirs, abs=1e-12)


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_inverse_returns_eight_branches_that_reproduce_the_pose(arm):
    rng = np.random.default_rng(11)
    eight = 0
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, 6)
        t = k.forward_matrix(arm, q)
        sols = k.inverse_all(arm, t)
        for s in sols:
            assert k.forward_matrix(arm, s) == pytest.approx(t, abs=1e-9)
        wrapped = [(s - q + math.pi) % (2 * math.pi) - math.pi for s in sols]
        assert min(np.abs(w).max() for w in wrapped) < 1e-8, "the generating q is a branch"
        if len(sols) == 8:
            eight += 1
            distinct = {tuple(np.round(s, 6)) for s in sols}
            assert len(distinct) == 8
    assert eight > 30  # most random poses are reachable by all 8 branches


@pytest.mark.parametrize("arm", ARMS, ids=lambda a: a.name)
def test_inverse_nearest_to_qnear_reproduces_the_pose(arm):
    rng = np.random.default_rng(13)
    for _ in range(100):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        pose = k.forward(arm, q)
        near = q + rng.normal(scale=0.05, size=6)
        sol = k.inverse(arm, pose, near)
        assert k.forward(arm, sol)[:3] == pytest.approx(pose[:3], abs=1e-9)
        assert k.within_limits(arm, sol)
        # a q_near close to the generating q picks that very q (not just an equivalent one)
        assert sol == pytest.approx(q, abs=1e-7)


def test_inverse_with_a_tcp_offset_solves_for_the_tcp():
    tcp = [0.0, 0.0, 0.2, 0.0, 0.0, 0.0]
    q = np.array([0.3, -1.2, 1.5, -1.9, -1.4, 0.4])
    pose = k.forward(k.UR10, q, tcp)
    assert k.inverse(k.UR10, pose, q, tcp=tcp) == pytest.approx(q, abs=1e-8)


def test_wrist_singularity_keeps_q6_from_qnear():
    q = np.array([0.2, -1.0, 1.2, -0.5, 0.0, 0.0])  # q5 = 0: axes 4 and 6 align
    pose = k.forward(k.UR10, q)
    near = q.copy()
    near[5] = 0.7
    sol = k.inverse(k.UR10, pose, near)
    assert k.forward(k.UR10, sol) == pytest.approx(pose, abs=1e-8)


def test_out_of_reach_pose_raises():
    with pytest.raises(k.IKError):
        k.inverse(k.UR10, [3.0, 0.0, 0.5, 0.0, math.pi, 0.0], [0] * 6)


def test_joint_limits():
    assert k.within_limits(k.UR10, [0, -1.57, 1.57, -1.57, -1.57, 0])
    assert not k.within_limits(k.UR10, [9] * 6)
    assert not k.within_limits(k.UR10E, [0, 0, 0, 0, 0, 6.3])
    assert not k.within_limits(k.UR10, [0, 0, float("nan"), 0, 0, 0])
    assert not k.within_limits(k.UR10, [0] * 5)
    # a 2 pi shift within the limits is chosen when it is nearer q_near
    q = k.nearest_in_limits(k.UR10, np.array([3.0] * 6), [-3.0] * 6)
    assert q == pytest.approx([3.0 - 2 * math.pi] * 6)

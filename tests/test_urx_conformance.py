"""``urx`` (python-urx 0.11 from the package index, with math3d) against the mock
controller (:class:`~semiactive.mock.ur.server.MockServer`, in this process: urx is plain
sockets): it connects on 30002, reads the pose and the joints, sends one-line programs that
the URScript interpreter runs, completes a ``movel`` and a ``movej``; its realtime monitor
reads 30003; a bad program is reported on 30001.

urx 0.11 recognises the robot-mode package of controllers before 3.5 only (python-urx
issues 41 and 112): against 3.15 and 5.15 its ``is_running()`` is False, so its blocking
moves raise "Robot stopped" as they do on real controllers of those versions, and the test
waits by polling the pose. (Its parser on the 3.2-3.4 formats is covered in
``test_primary_stream.py``.)
"""

from __future__ import annotations

import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest
import urx  # a dev dependency (pyproject): a broken install fails here, never skips

from semiactive import config
from semiactive.mock.ur import kinematics as kin
from semiactive.mock.ur import primary as pr
from semiactive.mock.ur.process import private_loopback
from semiactive.mock.ur.server import MockServer

pytestmark = pytest.mark.wire

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(params=["cb3", "e-series"])
def controller(request):
    cfg = config.load(ROOT / "config" / "balloon.yaml", [f"robot.profile={request.param}"])
    with MockServer(cfg, host=private_loopback(), sensor="none") as s:
        s.addr = s.host
        yield s


class _ArmView:
    """The mock's arm under its lock."""

    def __init__(self, ctl):
        self.ctl = ctl

    def __enter__(self):
        self.ctl.lock.acquire()
        return self.ctl.arm

    def __exit__(self, *exc):
        self.ctl.lock.release()

def _connect(ctl: MockServer, cls=None):
    """urx's ``URRobot`` (lists; its math3d ``Robot`` subclass needs ``tolist`` on a pose
    vector, which math3d 4 no longer has, so its ``getl`` fails whatever the robot)."""
    cls = cls or urx.urrobot.URRobot
    for _ in range(3):  # urx gives up when no state arrives within 0.5 s (a stalled machine)
        try:
            return cls(ctl.addr)
        except Exception as e:  # urx raises its own TimeoutException
            last = e
    raise last


def _wait_pose(rob, target, tol=1e-5, timeout=20.0) -> list[float]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pose = rob.getl()
        if pose is not None and np.max(np.abs(np.array(pose[:3]) - target[:3])) < tol:
            return pose
        time.sleep(0.05)
    raise AssertionError(f"pose {rob.getl()} did not reach {list(target)}")


def test_urx_reads_the_pose_and_the_joints(controller):
    rob = _connect(controller)
    try:
        with _ArmView(controller) as arm:
            pose = arm.tcp_pose()
            q = arm.q.copy()
        assert rob.getl() == pytest.approx(list(pose), abs=1e-9)
        assert rob.getj() == pytest.approx(list(q), abs=1e-9)
    finally:
        rob.close()
    rob = _connect(controller, urx.Robot)
    try:
        t = rob.get_pose()  # the math3d transform of the same pose
        assert list(t.pos) == pytest.approx(list(pose[:3]), abs=1e-9)
        assert np.array(t.orient.array) == pytest.approx(kin.rotvec_to_matrix(pose[3:]), abs=1e-9)
    finally:
        rob.close()


def test_urx_movel_and_movej_complete(controller):
    rob = _connect(controller)
    try:
        start = np.array(rob.getl())
        target = start.copy()
        target[2] += 0.05
        target[0] -= 0.03
        with pytest.raises(urx.urrobot.RobotException, match="Robot stopped"):
            rob.movel(list(target), acc=0.5, vel=0.2, wait=True)
        _wait_pose(rob, target)
        with _ArmView(controller) as arm:
            fk, pose = kin.forward(arm.model, arm.q), arm.tcp_pose()
            assert kin.pose_to_matrix(fk) == pytest.approx(kin.pose_to_matrix(pose), abs=1e-9)
        q = np.array(rob.getj())
        q_goal = q + np.array([0.2, 0, 0, 0, 0, -0.1])
        rob.movej(list(q_goal), acc=1.0, vel=0.5, wait=False)
        deadline = time.monotonic() + 20
        while np.max(np.abs(np.array(rob.getj()) - q_goal)) > 1e-5:
            assert time.monotonic() < deadline, "movej did not arrive"
            time.sleep(0.05)
        assert rob.getl()[:3] == pytest.approx(list(kin.forward(
            controller.arm.model, q_goal)[:3]), abs=1e-5)
        ends = controller.events_named("script_end")
        assert ends and ends[-1]["state"] == "finished"
    finally:
        rob.close()


def test_urx_realtime_monitor_reads_30003(controller):
    rob = _connect(controller)
    try:
        rt = rob.get_realtime_monitor()
        q = rt.q_actual(wait=True)
        with _ArmView(controller) as arm:
            expect = arm.q.copy()
        assert list(q) == pytest.approx(list(expect), abs=1e-6)
    finally:
        rob.close()


def test_a_bad_program_is_reported_on_the_primary_port(controller):
    with socket.create_connection((controller.addr, 30001), timeout=5) as s:
        s.sendall(b"def bad():\n  x = 1\n  popup(\"no\")\nend\n")
        buf = b""
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            buf += s.recv(65536)
            found = _runtime_exceptions(buf)
            if found:
                break
        assert found == [(3, "compile_error_name_not_found:popup:")]


def _runtime_exceptions(buf: bytes) -> list[tuple[int, str]]:
    out, i = [], 0
    while i + 5 <= len(buf):
        size, typ = struct.unpack(">iB", buf[i:i + 5])
        if i + size > len(buf):
            break
        if typ == pr.ROBOT_MESSAGE and buf[i + 14] == pr.MSG_RUNTIME_EXCEPTION:
            line, _ = struct.unpack(">ii", buf[i + 15:i + 23])
            out.append((line, buf[i + 23:i + size].decode()))
        i += size
    return out

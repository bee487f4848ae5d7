"""The URScript subset: what a program does to the arm, the I/O and itself, cycle by cycle,
and how the controller refuses or stops a bad one."""

from __future__ import annotations

import math
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from semiactive import config
from semiactive.mock.ur import kinematics as kin
from semiactive.mock.ur import primary as pr
from semiactive.mock.ur.process import private_loopback
from semiactive.mock.ur.rawclient import wait_until
from semiactive.mock.ur.server import MockServer
from semiactive.mock.ur.urscript import Arm, IOState, ScriptError, ScriptRun, Trapezoid
from semiactive.models.robot import SpeedLRobot

DT = 0.008  # CB3: 125 Hz
HOME = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]


def same_pose(a, b, tol=1e-9) -> bool:
    """Equal as transforms (two rotation vectors describe a rotation by pi)."""
    return bool(np.abs(kin.pose_to_matrix(a) - kin.pose_to_matrix(b)).max() < tol)


def make_arm(q=HOME, model=kin.UR10) -> Arm:
    return Arm(model, SpeedLRobot(), q)


def run_script(src: str, arm: Arm | None = None, io: IOState | None = None,
               max_cycles: int = 5000, trace: bool = False):
    arm = arm or make_arm()
    io = io or IOState()
    msgs: list[str] = []
    run = ScriptRun(src, arm, io, DT, on_text=msgs.append)
    poses, qs = [], []
    while run.running and run.cycles < max_cycles:
        run.step()
        arm.tick(DT)
        if trace:
            poses.append(arm.tcp_pose())
            qs.append(arm.q.copy())
    return run, arm, io, msgs, np.array(poses), np.array(qs)


def test_trapezoid_duration_is_the_closed_form():
    # d > v^2/a: accelerate, cruise, decelerate
    p = Trapezoid.plan(0.1, v=0.25, a=1.2)
    assert p.duration == pytest.approx(2 * 0.25 / 1.2 + (0.1 - 0.25**2 / 1.2) / 0.25)
    assert p.position(p.duration / 2) == pytest.approx(0.05)
    # d < v^2/a: a triangle reaching sqrt(a d)
    p = Trapezoid.plan(0.01, v=0.25, a=1.2)
    assert p.peak == pytest.approx(math.sqrt(1.2 * 0.01))
    assert p.duration == pytest.approx(2 * math.sqrt(0.01 / 1.2))
    # with a time: lasts exactly t
    p = Trapezoid.plan(0.1, v=0.25, a=1.2, t=2.0)
    assert p.duration == 2.0 and p.position(2.0) == pytest.approx(0.1)


def test_movel_moves_the_tcp_on_a_straight_line_with_the_trapezoid_and_joints_follow():
    src = """def prog():
  start = get_actual_tcp_pose()
  movel(pose_trans(start, p[0, 0, 0.1, 0, 0, 0]), a=1.2, v=0.25)
end
"""
    arm = make_arm()
    start = arm.tcp_pose()
    run, arm, _, _, poses, qs = run_script(src, arm, trace=True)
    assert run.state == "finished", run.error
    goal = kin.pose_trans(start, [0, 0, 0.1, 0, 0, 0])
    assert arm.tcp_pose()[:3] == pytest.approx(goal[:3], abs=1e-9)
    # straight: every sample on the segment start-goal
    d = goal[:3] - start[:3]
    u = d / np.linalg.norm(d)
    off = poses[:, :3] - start[:3]
    assert np.abs(off - np.outer(off @ u, u)).max() < 1e-9
    # the speed profile: cruise at v, duration as planned (within one cycle)
    speeds = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / DT
    assert speeds.max() == pytest.approx(0.25, rel=1e-3)
    planned = Trapezoid.plan(0.1, 0.25, 1.2).duration
    assert abs(run.cycles * DT - planned) <= 2 * DT
    # joint state consistent with the TCP at every cycle
    for q, pose in zip(qs[::5], poses[::5]):
        assert kin.forward(kin.UR10, q)[:3] == pytest.approx(pose[:3], abs=1e-9)


def test_movej_moves_all_joints_together_with_the_leading_joint_at_v():
    src = "movej([2.0, -1.2, 1.0, -1.5, -1.5, 0.3], a=1.4, v=1.05)\n"
    run, arm, _, _, poses, qs = run_script(src, trace=True)
    assert run.state == "finished", run.error
    goal = np.array([2.0, -1.2, 1.0, -1.5, -1.5, 0.3])
    assert arm.q == pytest.approx(goal, abs=1e-12)
    travel = goal - np.array(HOME)
    frac = (qs - np.array(HOME)) / np.where(travel == 0, 1, travel)
    moving = np.abs(travel) > 1e-9
    assert np.ptp(frac[:, moving], axis=1).max() < 1e-9  # all joints at the same fraction
    lead = np.argmax(np.abs(travel))
    qd_lead = np.abs(np.diff(qs[:, lead])) / DT
    assert qd_lead.max() == pytest.approx(1.05, rel=1e-3)
    planned = Trapezoid.plan(abs(travel[lead]), 1.05, 1.4).duration
    assert abs(run.cycles * DT - planned) <= 2 * DT
    assert same_pose(kin.forward(kin.UR10, arm.q), arm.tcp_pose(), 1e-12)


def test_movej_to_a_pose_uses_the_inverse_kinematics():
    arm = make_arm()
    target = kin.forward(kin.UR10, [0.3, -1.4, 1.4, -1.6, -1.5, 0.1])
    src = "movej(p[{}])\n".format(", ".join(repr(float(x)) for x in target))
    run, arm, *_ = run_script(src, arm)
    assert run.state == "finished", run.error
    assert arm.tcp_pose()[:3] == pytest.approx(target[:3], abs=1e-9)


def test_speedl_for_a_time_moves_at_the_speed_and_the_program_end_ramps_to_rest():
    src = "speedl([0, 0, 0.05, 0, 0, 0], a=0.5, t=0.5)\n"
    arm = make_arm()
    z0 = arm.tcp_pose()[2]
    run = ScriptRun(src, arm, IOState(), DT)
    while run.running:
        run.step()
        arm.tick(DT)
    assert run.state == "finished"
    assert run.cycles == math.ceil(0.5 / DT) + 1
    # the stop ramp (3 m/s^2) starts in the cycle the program ends
    assert arm.tcp_speed()[2] == pytest.approx(0.05 - 3.0 * DT, abs=1e-9)
    for _ in range(200):  # after the program: ramp at the stop deceleration
        arm.tick(DT)
    assert arm.at_rest()
    z_ramp = 0.5 * 0.05**2 / 0.5 + 0.05 * (0.5 - 0.1) + 0.5 * 0.05**2 / 3.0
    assert arm.tcp_pose()[2] - z0 == pytest.approx(z_ramp, abs=5e-4)
    assert same_pose(kin.forward(kin.UR10, arm.q), arm.tcp_pose(), 1e-8)


def test_speedj_then_stopj_brings_the_joints_to_rest():
    src = """speedj([0.2, 0, 0, 0, 0, 0], a=1.0, t=0.4)
stopj(2.0)
textmsg("q0=", get_actual_joint_positions()[0])
"""
    run, arm, _, msgs, _, _ = run_script(src)
    assert run.state == "finished", run.error
    assert arm.at_rest()
    # 0.2 s ramp up (0.02 rad), 0.2 s at 0.2 rad/s (0.04 rad), 0.1 s ramp down (0.01 rad)
    assert arm.q[0] == pytest.approx(0.07, abs=2e-3)
    assert msgs == [f"q0={float(arm.q[0])!r}"]


def test_sleep_and_sync_take_controller_cycles():
    run, *_ = run_script("sleep(0.1)\n")
    assert run.cycles == math.ceil(0.1 / DT) + 1  # the final cycle notices the end
    run, *_ = run_script("sync()\nsync()\nsync()\n")
    assert run.cycles == 4


def test_control_flow_functions_and_scoping():
    src = """def prog():
  global total = 0
  def add(x, k=2):
    total = total + x * k
    local tmp = 1
    return x + tmp
  end
  i = 0
  while True:
    i = i + 1
    if i > 5:
      break
    elif i % 2 == 0:
      continue
    else:
      r = add(i)
    end
  end
  textmsg("total=", total)
  textmsg("r=", r)
  if not (1 < 2 and 3 >= 3) or False xor True:
    textmsg("xor")
  end
end
"""
    run, _, _, msgs, _, _ = run_script(src)
    assert run.state == "finished", run.error
    # add() reads the global total but assigns a local one: the global stays 0
    assert msgs == ["total=0", "r=6", "xor"]


def test_registers_and_digital_outputs():
    src = """write_output_integer_register(3, 42)
write_output_float_register(47, 1.5)
write_output_boolean_register(127, True)
set_standard_digital_out(2, True)
set_configurable_digital_out(1, True)
set_tool_digital_out(0, True)
textmsg(read_output_integer_register(3) + read_input_integer_register(5))
textmsg(get_standard_digital_out(2), get_standard_digital_in(0))
"""
    io = IOState()
    io.registers[("input", "int", 5)] = 8
    run, _, io, msgs, _, _ = run_script(src, io=io)
    assert run.state == "finished", run.error
    assert io.register("output", "float", 47) == 1.5
    assert io.register("output", "bool", 127) is True
    assert io.out_bits == (1 << 2) | (1 << 9) | (1 << 16)
    assert msgs == ["50", "TrueFalse"]


def test_register_address_out_of_range_is_a_runtime_error_with_the_line():
    run, *_ = run_script("x = 1\nwrite_output_integer_register(48, 1)\n")
    assert run.state == "error"
    assert run.error.line == 2 and "address" in run.error.text


def test_inverse_kinematics_and_limits_answer_for_real():
    src = """q = get_inverse_kin(get_forward_kin([0.3, -1.4, 1.4, -1.6, -1.5, 0.1]))
textmsg(q)
textmsg(is_within_safety_limits([9, 9, 9, 9, 9, 9]))
textmsg(is_within_safety_limits(get_actual_joint_positions()))
"""
    arm = make_arm([0.3, -1.4, 1.4, -1.6, -1.5, 0.1])
    run, _, _, msgs, _, _ = run_script(src, arm)
    assert run.state == "finished", run.error
    q = [float(x) for x in msgs[0].strip("[]").split(",")]
    assert q == pytest.approx([0.3, -1.4, 1.4, -1.6, -1.5, 0.1], abs=1e-9)
    assert msgs[1:] == ["False", "True"]


def test_unreachable_movel_stops_the_program_with_a_runtime_error():
    run, arm, *_ = run_script("movel(p[3, 0, 0.5, 0, 3.14, 0])\n")
    assert run.state == "error" and run.error.line == 1
    assert "runtime_error" in run.error.text
    assert arm.at_rest()


def test_unknown_function_is_refused_before_the_program_starts():
    arm = make_arm()
    with pytest.raises(ScriptError) as e:
        ScriptRun("def p():\n  movej(get_actual_joint_positions())\n  popup(\"x\")\nend\n",
                  arm, IOState(), DT)
    assert e.value.kind == "compile" and e.value.line == 3
    assert e.value.text == "compile_error_name_not_found:popup:"
    with pytest.raises(ScriptError) as e:
        ScriptRun("def p():\n  t = run nothread()\nend\n", arm, IOState(), DT)
    assert e.value.line == 2 and e.value.text == "compile_error_name_not_found:nothread:"
    # no Python is ever evaluated: a Python builtin is just an unknown name
    with pytest.raises(ScriptError):
        ScriptRun('__import__("os")\n', arm, IOState(), DT)


@pytest.mark.parametrize("src, line", [
    ("def p():\n  x = (1 + \nend\n", 3),
    ("def p():\n  if True\n  end\nend\n", 2),
    ("movej([0,0,0,0,0,0]\n", 2),
    ("x = 1 +* 2\n", 1),
    ("def p():\n  x = 1\n", 3),
    ("thread t(x):\nend\n", 1),
    ("sec s():\n  sync()\n", 3),
])
def test_syntax_errors_name_their_line(src, line):
    with pytest.raises(ScriptError) as e:
        ScriptRun(src, make_arm(), IOState(), DT)
    assert e.value.kind == "compile" and e.value.line == line
    assert e.value.text.startswith(f"syntax_error_on_line:{line}:")


def test_threads_run_beside_the_main_program_and_end_with_it():
    src = """def prog():
  global ticks = 0
  global stop_it = False
  thread counter():
    while not stop_it:
      global ticks = ticks + 1
      sync()
    end
  end
  thread once():
    textmsg("once")
  end
  h = run counter()
  g = run once()
  join g
  sleep(0.08)
  stop_it = True
  join h
  textmsg("ticks=", ticks)
  k = run counter()
  kill k
end
"""
    run, _, _, msgs, _, _ = run_script(src)
    assert run.state == "finished", run.error
    n = int(msgs[1].split("=")[1])
    assert msgs[0] == "once" and 10 <= n <= 13  # one per cycle over about 0.08 s / 8 ms
    assert not run.threads


def test_a_polyscope_generated_script_runs():
    src = """def Program():
  set_tcp(p[0.0,0.0,0.0,0.0,0.0,0.0])
  set_payload(1.0, [0.0, 0.0, 0.0])
  set_gravity([0.0, 0.0, 9.82])
  set_safety_mode_transition_hardness(1)
  set_tool_voltage(0)
  set_standard_analog_input_domain(0, 1)
  set_tool_communication(False, 115200, 0, 1, 1.5, 3.5)
  set_tool_output_mode(0)
  set_tool_digital_output_mode(0, 1)
  set_input_actions_to_default()
  global step_count_1 = 0.0
  thread Step_Counter_Thread_1():
    while (True):
      step_count_1 = step_count_1 + 1.0
      sync()
    end
  end
  run Step_Counter_Thread_1()
  $ 1 "Robot Program"
  $ 2 "MoveJ"
  $ 3 "Waypoint_1" "breakAfter"
  movej([0, -1.5708, 1.5708, -1.5708, -1.5708, 0.2], a=1.3962634015954636, v=1.0471975511965976)
end
"""
    run, arm, *_ = run_script(src)
    assert run.state == "finished", run.error
    assert arm.q[5] == pytest.approx(0.2)


def test_runtime_type_error_and_undefined_variable():
    run, *_ = run_script('x = 1\ny = x + "a"\n')
    assert run.state == "error" and run.error.line == 2
    run, *_ = run_script("x = 1\nif y > 2:\n  x = 2\nend\n")
    assert run.state == "error" and run.error.text == "compile_error_name_not_found:y:"


def test_a_loop_without_a_wait_is_the_infinite_loop_error():
    run, *_ = run_script("i = 0\nwhile True:\n  i = i + 1\nend\n", max_cycles=3)
    assert run.state == "error" and "infinite loop" in run.error.text
    assert run.cycles == 1


def test_stopping_a_program_from_outside_ramps_the_arm_down():
    arm = make_arm()
    run = ScriptRun("speedl([0.1, 0, 0, 0, 0, 0], a=1.0, t=10)\n", arm, IOState(), DT)
    for _ in range(50):
        run.step()
        arm.tick(DT)
    assert np.linalg.norm(arm.tcp_speed()) == pytest.approx(0.1, abs=1e-9)
    run.stop()
    assert run.state == "stopped"
    for _ in range(20):
        arm.tick(DT)
    assert arm.at_rest()


def test_polyscope_step_markers_and_bare_statements():
    src = """def Program():
  $ 1 "Robot Program"
  $ 2 "MoveJ"
  movej([0, -1.5708, 1.5708, -1.5708, -1.5708, 0.1], a=1.4, v=1.05)
end
"""
    run, arm, *_ = run_script(src)
    assert run.state == "finished" and run.name == "Program"
    assert arm.q[5] == pytest.approx(0.1)
    run, arm, *_ = run_script("movel(p[-0.6, -0.2, 0.6, -2.2214, -2.2214, 0], a=0.5, v=0.1, r=0)")
    assert run.state == "finished", run.error
    assert run.name == "<script>"
    assert arm.tcp_pose()[:3] == pytest.approx([-0.6, -0.2, 0.6], abs=1e-9)


def test_e_series_arm_uses_its_own_kinematics():
    arm = make_arm(model=kin.UR10E)
    assert arm.tcp_pose() == pytest.approx(kin.forward(kin.UR10E, HOME))
    run, arm, _, msgs, _, _ = run_script("textmsg(get_forward_kin([0,0,0,0,0,0]))\n", arm)
    assert msgs[0].startswith(f"p[{-0.6127 - 0.57155!r}")


def test_rotation_vector_stays_continuous_through_an_angle_of_pi():
    # tool pointing down: a rotation by pi, whose rotation vector has two signs
    arm = Arm.at_pose(kin.UR10, SpeedLRobot(pose=[-0.1, -0.5, 0.3, 0, math.pi, 0]), HOME)
    assert arm.tcp_pose()[3:] == pytest.approx([0, math.pi, 0])  # kept as given
    assert same_pose(kin.forward(kin.UR10, arm.q), arm.tcp_pose())
    run, arm, _, _, poses, _ = run_script("movel(p[-0.1, -0.5, 0.2, 0, 3.14159265, 0])\n", arm,
                                          trace=True)
    assert run.state == "finished", run.error
    assert np.abs(np.diff(poses[:, 3:], axis=0)).max() < 1e-6


# ------------------------------------------------------------------ on the mock controller
def _mock_server(tmp_path, profile="cb3"):
    root = Path(__file__).resolve().parents[1]
    cfg = config.load(root / "config" / "balloon.yaml", [f"robot.profile={profile}"])
    return MockServer(cfg, host=private_loopback(), sensor="none", programs_dir=str(tmp_path))


def _robot_messages(sock, want: int, timeout: float = 10.0) -> list[tuple[int, bytes]]:
    """(message type, body) of the robot messages read from a 30001/30002 socket until
    one of type ``want`` arrives."""
    buf, out = b"", []
    deadline = time.monotonic() + timeout
    sock.settimeout(0.5)
    while time.monotonic() < deadline:
        try:
            buf += sock.recv(65536)
        except TimeoutError:
            continue
        while len(buf) >= 5:
            size, typ = struct.unpack(">iB", buf[:5])
            if len(buf) < size:
                break
            msg, buf = buf[:size], buf[size:]
            if typ == pr.ROBOT_MESSAGE:
                out.append((msg[14], msg[15:]))
                if msg[14] == want:
                    return out
    raise AssertionError(f"no robot message of type {want}: {out}")


@pytest.mark.wire
def test_a_program_on_30002_runs_and_its_textmsg_reaches_30001(tmp_path):
    with _mock_server(tmp_path) as mock:
        with socket.create_connection((mock.host, 30001)) as p1, \
                socket.create_connection((mock.host, 30002)) as p2:
            q0 = np.array(mock.value("actual_q"))
            goal = q0 + np.array([0.1, 0, 0, 0, 0, 0.1])
            q_text = ", ".join(repr(float(x)) for x in goal)
            p2.sendall((f"def move():\n  movej([{q_text}], a=1.4, v=1.05)\n"
                        "  textmsg(\"at \", get_actual_joint_positions()[0])\nend\n").encode())
            msgs = _robot_messages(p1, pr.MSG_TEXT)
            assert msgs[-1][1].startswith(b"at 1.1")
        assert wait_until(lambda: not mock.status()["program_running"])
        q = np.array(mock.value("actual_q"))
        assert q == pytest.approx(goal, abs=1e-9)
        assert same_pose(kin.forward(kin.UR10, q), mock.value("actual_TCP_pose"))


@pytest.mark.wire
def test_dashboard_plays_a_urp_through_its_script(tmp_path):
    (tmp_path / "wave.urp").write_bytes(b"\x1f\x8b not read: Polyscope's XML")
    (tmp_path / "wave.script").write_text(
        "def wave():\n  q = get_actual_joint_positions()\n  q[5] = q[5] + 0.3\n"
        "  movej(q, a=3, v=2)\n  write_output_integer_register(30, 7)\nend\n")
    with _mock_server(tmp_path, "e-series") as mock, \
            socket.create_connection((mock.host, 29999), timeout=5) as d:
        f = d.makefile("rb")
        assert f.readline().startswith(b"Connected")
        q0 = np.array(mock.value("actual_q"))
        d.sendall(b"load /programs/wave.urp\n")
        assert f.readline() == b"Loading program: /programs/wave.urp\n"
        d.sendall(b"play\n")
        assert f.readline() == b"Starting program\n"
        assert wait_until(lambda: mock.status()["out_int"][30] == 7, 10)
        assert wait_until(lambda: not mock.status()["program_running"])
        q = np.array(mock.value("actual_q"))
        assert q[5] - q0[5] == pytest.approx(0.3, abs=1e-9)
        assert same_pose(kin.forward(kin.UR10E, q), mock.value("actual_TCP_pose"))


@pytest.mark.wire
def test_a_runtime_error_stops_the_program_and_is_reported_on_30001(tmp_path):
    with _mock_server(tmp_path) as mock, socket.create_connection((mock.host, 30001)) as p1:
        p1.sendall(b"def oops():\n  sleep(0.05)\n  x = [1, 2][5]\nend\n")
        kind, body = _robot_messages(p1, pr.MSG_RUNTIME_EXCEPTION)[-1]
        line = int.from_bytes(body[:4], "big")
        assert line == 3 and b"index out of range" in body[8:]
        assert wait_until(lambda: mock.events_named("script_error"))
        assert not mock.status()["program_running"]


@pytest.mark.wire
def test_ur_rtde_moves_the_joints_and_asks_the_arm_for_its_kinematics():
    """ur_rtde's RTDEControlInterface (its own control script, emulated) on the arm: moveJ
    and moveL move the joints with the TCP; IK, FK and the limit checks answer for real."""
    import rtde_control
    import rtde_receive

    from semiactive.mock.ur.process import MockProcess
    root = Path(__file__).resolve().parents[1]
    cfg = config.load(root / "config" / "balloon.yaml")
    with MockProcess(cfg, host=private_loopback(), sensor="none") as m:
        c = rtde_control.RTDEControlInterface(m.host)
        r = rtde_receive.RTDEReceiveInterface(m.host)
        try:
            q0 = np.array(r.getActualQ())
            goal = q0 + np.array([0.2, -0.1, 0.1, 0.0, 0.0, 0.3])
            assert c.moveJ(goal.tolist(), 1.05, 1.4)
            assert wait_until(lambda: np.abs(np.array(r.getActualQ()) - goal).max() < 1e-9, 5)
            pose = np.array(r.getActualTCPPose())
            assert same_pose(kin.forward(kin.UR10, goal), pose)
            assert np.array(c.getInverseKinematics(pose.tolist())) == pytest.approx(goal, abs=1e-8)
            assert same_pose(c.getForwardKinematics(), pose)
            assert not c.isJointsWithinSafetyLimits([9.0] * 6)
            assert c.isJointsWithinSafetyLimits(goal.tolist())
            assert not c.isPoseWithinSafetyLimits([3.0, 0.0, 0.5, 0.0, 3.14, 0.0])
            target = pose.copy()
            target[2] += 0.05
            assert c.moveL(target.tolist(), 0.25, 1.2)
            assert wait_until(lambda: np.abs(np.array(r.getActualTCPPose())[:3]
                                             - target[:3]).max() < 1e-9, 5)
            q = np.array(r.getActualQ())
            assert same_pose(kin.forward(kin.UR10, q), r.getActualTCPPose())
            # speedJ turns the base; speedStop brings it to rest
            for _ in range(30):
                t = c.initPeriod()
                assert c.speedJ([0.2, 0, 0, 0, 0, 0], 1.0, 0.008)
                c.waitPeriod(t)
            assert c.speedStop(2.0)
            q1 = np.array(r.getActualQ())
            assert q1[0] - q[0] > 0.02 and np.abs(q1[1:] - q[1:]).max() < 1e-9
            # servoJ follows a joint target
            goal = q1 + np.array([0, 0, 0, 0, 0, 0.05])
            for _ in range(50):
                t = c.initPeriod()
                c.servoJ(goal.tolist(), 0.0, 0.0, 0.008, 0.1, 300)
                c.waitPeriod(t)
            c.servoStop()
            assert wait_until(lambda: abs(r.getActualQ()[5] - goal[5]) < 1e-6, 5)
            assert same_pose(kin.forward(kin.UR10, r.getActualQ()), r.getActualTCPPose())
        finally:
            c.stopScript()
            c.disconnect()
            r.disconnect()


@pytest.mark.wire
def test_a_movej_interrupted_by_a_protective_stop_finishes_after_play(tmp_path):
    with _mock_server(tmp_path) as mock, socket.create_connection((mock.host, 30002)) as p2:
        q0 = np.array(mock.value("actual_q"))
        goal = q0 + np.array([0.6, 0, 0, 0, 0, 0])
        q_text = ", ".join(repr(float(x)) for x in goal)
        p2.sendall(f"def slow():\n  movej([{q_text}], a=1.0, v=0.3)\n"
                   "  write_output_integer_register(31, 1)\nend\n".encode())
        assert wait_until(lambda: mock.value("actual_q")[0] > q0[0] + 0.1, 10)
        mock.set_protective_stop(True)
        q_stop = mock.value("actual_q")[0]
        assert mock.status()["runtime_state"] == 4  # PAUSED
        time.sleep(0.1)
        assert mock.value("actual_q")[0] == q_stop  # halted
        mock.set_protective_stop(False)
        with socket.create_connection((mock.host, 29999), timeout=5) as d:
            f = d.makefile("rb")
            f.readline()
            d.sendall(b"play\n")
            assert f.readline() == b"Starting program\n"
        assert wait_until(lambda: mock.status()["out_int"][31] == 1, 10)
        assert np.array(mock.value("actual_q")) == pytest.approx(goal, abs=1e-9)


@pytest.mark.wire
def test_a_secondary_program_runs_beside_the_main_one_and_may_not_move(tmp_path):
    with _mock_server(tmp_path) as mock, socket.create_connection((mock.host, 30002)) as p2:
        p2.sendall(b"def main():\n  while True:\n    sync()\n  end\nend\n")
        assert wait_until(lambda: mock.status()["program"] == "main")
        p2.sendall(b"sec io():\n  set_standard_digital_out(3, True)\nend\n")
        assert wait_until(lambda: mock.value("actual_digital_output_bits")[0] & 8, 5)
        assert mock.status()["program"] == "main"  # still running, not replaced
        p2.sendall(b"sec bad():\n  movej(get_actual_joint_positions())\nend\n")
        assert wait_until(lambda: mock.events_named("script_error"), 5)
        err = mock.events_named("script_error")[-1]
        assert err["name"] == "bad" and "secondary" in err["text"]
        assert mock.status()["program"] == "main"

"""Primary/secondary and realtime messages: sizes per controller version, field order read
back with layouts written from UR's Client Library (robot mode, masterboard, version and
runtime-exception messages) and with urx's own parser (an implementation we did not write)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from semiactive.mock.ur import kinematics as kin
from semiactive.mock.ur import primary as pr

CB3_OLD, CB3_32, CB3, ESERIES = (3, 1, 0, 0), (3, 4, 4, 0), (3, 15, 7, 106331), (5, 15, 0, 0)
Q = np.array([0.1, -1.4, 1.5, -1.7, -1.5, 0.2])


def state(**kw) -> pr.StreamState:
    s = pr.StreamState(q=Q, q_target=Q, qd=np.full(6, 0.01),
                       tcp_pose=kin.forward(kin.UR10, Q), tcp_offset=np.array([0, 0, .1, 0, 0, 0]))
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def split(msg: bytes) -> dict[int, bytes]:
    """Sub-packages of a robot state message by type (outer header checked)."""
    size, typ = struct.unpack(">iB", msg[:5])
    assert size == len(msg) and typ == pr.ROBOT_STATE
    out, i = {}, 5
    while i < len(msg):
        n, t = struct.unpack(">iB", msg[i:i + 5])
        out[t] = msg[i:i + n]
        i += n
    assert i == len(msg)
    return out


@pytest.mark.parametrize("version, sizes", [
    (CB3_OLD, {0: 38, 1: 251, 2: 37, 3: 72, 4: 53, 5: 225, 7: 61, 8: 8}),
    (CB3_32, {0: 46, 1: 251, 2: 37, 3: 72, 4: 101, 5: 225, 7: 61, 8: 8}),
    (CB3, {0: 47, 1: 251, 2: 37, 3: 75, 4: 101, 5: 225, 7: 61, 8: 8}),
    (ESERIES, {0: 47, 1: 251, 2: 37, 3: 75, 4: 101, 5: 225, 7: 61, 8: 9}),
])
def test_sub_package_sizes_follow_the_version(version, sizes):
    pk = split(pr.robot_state_message(state(), version))
    assert {t: len(b) for t, b in pk.items()} == sizes


def test_robot_mode_data_in_ur_client_library_field_order():
    s = state(time=12.5, program_running=True, protective_stopped=True, speed_scaling=0.5)
    body = split(pr.robot_state_message(s, ESERIES))[0][5:]
    f = struct.unpack(">Q7?BBdddB", body)
    assert f[0] == 12_500_000  # us
    connected, enabled, power, estop, pstop, running, paused = f[1:8]
    assert (connected, enabled, power, estop, pstop, running, paused) == \
        (True, True, True, False, True, True, False)
    assert f[8] == 7 and f[11] == 0.5  # robot mode RUNNING, speed scaling


def test_masterboard_carries_the_digital_bits_and_safety_mode():
    s = state(digital_in=0b101, digital_out=(1 << 2) | (1 << 16), safety_mode=3)
    body = split(pr.robot_state_message(s, CB3))[3][5:]
    din, dout = struct.unpack(">II", body[:8])
    assert din == 0b101 and dout == (1 << 2) | (1 << 16)
    assert body[8 + 2 + 16 + 2 + 16 + 16] == 3  # safety mode after the analog block


def test_kinematics_info_carries_the_dh_table():
    body = split(pr.robot_state_message(state(model=kin.UR10E), ESERIES))[5][5:]
    f = struct.unpack(">6I24dI", body)
    a, d = f[12:18], f[18:24]
    assert a == kin.UR10E.a and d == kin.UR10E.d


def test_urx_parser_reads_pose_joints_and_mode_from_a_3_4_controller():
    import urx.ursecmon as urx_mon
    p = urx_mon.ParserUtils()
    s = state(digital_out=0b1000)
    d = p.parse(pr.robot_state_message(s, CB3_32))
    assert p.version == (3, 2)
    c = d["CartesianInfo"]
    assert [c[k] for k in ("X", "Y", "Z", "Rx", "Ry", "Rz")] == pytest.approx(list(s.tcp_pose))
    assert c["tcpOffsetZ"] == pytest.approx(0.1)
    assert [d["JointData"][f"q_actual{i}"] for i in range(6)] == pytest.approx(list(Q))
    assert d["RobotModeData"]["robotMode"] == 7
    assert d["MasterBoardData"]["digitalOutputBits"] == 0b1000


def test_urx_0_11_does_not_recognise_the_47_byte_robot_mode_data_of_3_5_and_later():
    """The limitation urx users report on real 3.5+ and e-Series controllers (python-urx
    issues 41 and 112): its parser falls back to version (0, 0)."""
    import urx.ursecmon as urx_mon
    for v in (CB3, ESERIES):
        p = urx_mon.ParserUtils()
        d = p.parse(pr.robot_state_message(state(), v))
        assert p.version == (0, 0)
        assert d["CartesianInfo"]["X"] == pytest.approx(state().tcp_pose[0])


def test_version_message_in_ur_client_library_layout():
    msg = pr.version_message(CB3, time=1.0, build_date="26-09-2022, 10:00:00")
    size, typ, ts, source, kind = struct.unpack(">iBQbB", msg[:15])
    assert (size, typ, ts, kind) == (len(msg), 20, 1_000_000, 3)
    n = msg[15]
    assert msg[16:16 + n] == b"URControl"
    major, minor, bugfix, build = struct.unpack(">BBii", msg[16 + n:16 + n + 10])
    assert (major, minor, bugfix, build) == CB3
    assert msg[16 + n + 10:] == b"26-09-2022, 10:00:00"


def test_runtime_exception_and_text_messages():
    msg = pr.runtime_exception_message(3, 7, "compile_error_name_not_found:popup:")
    size, typ, _, _, kind, line, col = struct.unpack(">iBQbBii", msg[:23])
    assert (size, typ, kind, line, col) == (len(msg), 20, 10, 3, 7)
    assert msg[23:] == b"compile_error_name_not_found:popup:"
    msg = pr.text_message("hello")
    assert msg[14] == 0 and msg[15:] == b"hello"


@pytest.mark.parametrize("version, size", [(CB3_32, 1060), ((3, 7, 0, 0), 1108), (CB3, 1116),
                                           ((5, 3, 0, 0), 1108), (ESERIES, 1116)])
def test_realtime_message_sizes(version, size):
    msg = pr.realtime_message(state(), version)
    assert len(msg) == size == struct.unpack(">i", msg[:4])[0]


def test_realtime_fields_where_urx_reads_them_and_the_elbow():
    s = state(time=3.0, tcp_force=np.arange(6.0), tcp_target_pose=np.arange(6.0) + 10)
    msg = pr.realtime_message(s, CB3)
    vals = struct.unpack(f">{(len(msg) - 4) // 8}d", msg[4:])
    # the indices urx's URRTMonitor uses
    assert vals[0] == 3.0
    assert vals[31:37] == pytest.approx(list(Q))
    assert vals[67:73] == pytest.approx(list(range(6)))
    assert vals[73:79] == pytest.approx([10, 11, 12, 13, 14, 15])
    # elbow position and speed: the origin of DH frame 2 and its rate (finite difference)
    frame2 = kin.link_frames(kin.UR10, Q)[1][:3, 3]
    assert vals[132:135] == pytest.approx(list(frame2), abs=1e-12)
    h = 1e-7
    ahead = kin.link_frames(kin.UR10, Q + h * s.qd)[1][:3, 3]
    assert vals[135:138] == pytest.approx(list((ahead - frame2) / h), abs=1e-6)
    assert vals[138] == 1.0  # safety status NORMAL

"""The mock controller's RTDE protocol: pure framing/recipe code and raw-socket clients.

The server here is an in-thread :class:`MockServer` (no ``ur_rtde`` client in these tests:
its constructors hold the GIL, see test_mock_rtde.py for the process-backed MockProcess).
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from semiactive import config
from semiactive.mock.ur import rtde_protocol as rp
from semiactive.mock.ur import rtde_variables as rv
from semiactive.mock.ur.control_script import CMD_SPEEDL
from semiactive.mock.ur.faults import parse_fault
from semiactive.mock.ur.process import private_loopback
from semiactive.mock.ur.rawclient import RawRtdeClient, wait_until
from semiactive.mock.ur.server import MockServer
from semiactive.worlds.ur_constants import RUNTIME_PLAYING as PLAYING
from semiactive.worlds.ur_constants import RUNTIME_STOPPED as STOPPED

ROOT = Path(__file__).resolve().parents[1]
HOST = private_loopback()


# ------------------------------------------------------------------ pure protocol

def test_split_messages_partial_and_multiple():
    a = rp.pack_message(rp.GET_URCONTROL_VERSION)
    b = rp.pack_message(rp.DATA_PACKAGE, b"\x01abc")
    buf = bytearray(a + b + b[:2])
    msgs = rp.split_messages(buf)
    assert msgs == [(rp.GET_URCONTROL_VERSION, b""), (rp.DATA_PACKAGE, b"\x01abc")]
    assert bytes(buf) == b[:2]
    buf += b[2:]
    assert rp.split_messages(buf) == [(rp.DATA_PACKAGE, b"\x01abc")]
    assert not buf


def test_split_messages_rejects_size_below_header():
    buf = bytearray(rp.pack_message(rp.GET_URCONTROL_VERSION) + b"\x00\x01U")
    with pytest.raises(rp.ProtocolError):
        rp.split_messages(buf)
    assert bytes(buf) == b"\x00\x01U"  # the good message before it was consumed


def test_output_types_and_version_gates():
    cb3, e = (3, 15, 7, 1), (5, 15, 0, 1)
    assert rv.output_type("timestamp", cb3) == "DOUBLE"
    assert rv.output_type("actual_TCP_pose", cb3) == "VECTOR6D"
    assert rv.output_type("joint_mode", cb3) == "VECTOR6INT32"
    assert rv.output_type("actual_tool_accelerometer", cb3) == "VECTOR3D"
    assert rv.output_type("actual_digital_input_bits", cb3) == "UINT64"
    assert rv.output_type("runtime_state", cb3) == "UINT32"
    assert rv.output_type("robot_mode", cb3) == "INT32"
    assert rv.output_type("ft_raw_wrench", cb3) is None
    assert rv.output_type("ft_raw_wrench", e) == "VECTOR6D"
    assert rv.output_type("payload_inertia", (3, 14, 0, 0)) is None
    assert rv.output_type("actual_current_as_torque", e) is None  # >= 5.23
    assert rv.output_type("output_int_register_47", cb3) == "INT32"
    assert rv.output_type("output_int_register_48", cb3) is None
    assert rv.output_type("output_bit_register_64", cb3) == "BOOL"
    assert rv.output_type("output_bit_register_63", cb3) is None
    assert rv.output_type("no_such_thing", e) is None
    assert rv.input_type("input_double_register_30") == "DOUBLE"
    assert rv.input_type("output_int_register_0") is None
    assert rv.input_type("standard_digital_output_mask") == "UINT8"


def test_recipes_roundtrip():
    names = ["timestamp", "actual_TCP_pose", "robot_mode", "joint_mode",
             "actual_digital_input_bits", "payload_cog", "output_bit_register_70"]
    types = [rv.output_type(n, (5, 15)) for n in names]
    rec = rp.OutputRecipe(1, names, types, 500.0)
    values = {"timestamp": (1.5,), "actual_TCP_pose": (1, 2, 3, 4, 5, 6), "robot_mode": (7,),
              "joint_mode": (253,) * 6, "actual_digital_input_bits": (2**40,),
              "payload_cog": (0.1, 0.2, 0.3), "output_bit_register_70": (True,)}
    msg = rec.pack(values)
    buf = bytearray(msg)
    [(typ, payload)] = rp.split_messages(buf)
    assert typ == rp.DATA_PACKAGE and len(msg) == rec.size
    got = rp.decode_output_data(types, payload)
    assert got == [1.5, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), 7, (253,) * 6, 2**40,
                   (0.1, 0.2, 0.3), True]

    in_names = ["input_int_register_0", "input_double_register_0", "external_force_torque"]
    in_types = [rv.input_type(n) for n in in_names]
    irec = rp.InputRecipe(3, in_names, in_types)
    data = rp.encode_input_data(3, in_types, [10, 0.25, [1, 2, 3, 4, 5, 6]])
    [(_, payload)] = rp.split_messages(bytearray(data))
    assert irec.decode(payload) == [("input_int_register_0", (10,)),
                                    ("input_double_register_0", (0.25,)),
                                    ("external_force_torque", (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))]
    assert irec.decode(payload[:-1]) is None


def test_parse_fault():
    assert parse_fault("protective-stop@1.5") == ("protective-stop", 1.5)
    assert parse_fault("rtde-drop") == ("rtde-drop", 0.0)
    for bad in ("meteor@1", "force-spike@x", "force-spike@-1"):
        with pytest.raises(ValueError):
            parse_fault(bad)


# ------------------------------------------------------------------ raw clients

@pytest.fixture(scope="module")
def server(tmp_path_factory):
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    events = tmp_path_factory.mktemp("mock") / "events.jsonl"
    with MockServer(cfg, host=HOST, sensor="none", events_path=str(events)) as s:
        s.events_file = events
        yield s


@pytest.mark.wire
def test_handshake_recipe_ids_and_errors(server):
    with RawRtdeClient(HOST) as c:
        assert c.protocol(2)
        assert c.controller_version() == (3, 15, 7, 106331)
        rid, types = c.setup_outputs(["timestamp", "bogus_name", "robot_mode"], 125.0)
        assert types == ["DOUBLE", "NOT_FOUND", "INT32"]
        assert rid == 0
        ids = []
        for names in (["input_int_register_0"], ["input_int_register_0", "input_double_register_0"],
                      ["input_double_register_1", "standard_digital_output"]):
            rid, types = c.setup_inputs(names)
            ids.append(rid)
            assert "NOT_FOUND" not in types
        assert ids == [1, 2, 3]
        rid, types = c.setup_inputs(["input_int_register_99"])
        assert rid == 0 and types == ["NOT_FOUND"]
        # another connection may not claim the same inputs
        with RawRtdeClient(HOST) as d:
            rid, types = d.setup_inputs(["input_int_register_0", "input_int_register_5"])
            assert rid == 0 and types == ["IN_USE", "INT32"]
            # ids count per connection
            assert d.setup_inputs(["input_int_register_5"])[0] == 1
    # claims are released at disconnect
    time.sleep(0.05)
    with RawRtdeClient(HOST) as e:
        assert e.setup_inputs(["input_int_register_0"])[0] == 1
    with RawRtdeClient(HOST) as f:
        assert not f.protocol(3)


@pytest.mark.wire
def test_stream_at_requested_frequency_and_pause(server):
    with RawRtdeClient(HOST) as c:
        c.handshake(["timestamp", "actual_TCP_pose", "runtime_state"], 25.0)
        first = c.read_data()
        t0 = time.monotonic()
        stamps = [first[0]]
        while time.monotonic() - t0 < 0.4:
            stamps.append(c.read_data()[0])
        steps = [round(b - a, 6) for a, b in zip(stamps, stamps[1:], strict=False)]
        assert 8 <= len(steps) <= 12
        assert all(s == pytest.approx(0.04, abs=0.0081) for s in steps)
        assert first[1] == pytest.approx((-0.1, -0.5, 0.3, 0.0, 3.141592653589793, 0.0))
        assert first[2] == STOPPED
        assert c.pause()
        c.sock.settimeout(0.2)
        # at most packages already in flight arrive after the pause reply
        with pytest.raises(socket.timeout):
            for _ in range(3):
                c.read_message()


@pytest.mark.wire
def test_inputs_write_registers_and_io(server):
    with RawRtdeClient(HOST) as c:
        names = ["input_int_register_7", "input_double_register_9", "standard_digital_output_mask",
                 "standard_digital_output"]
        rid, types = c.setup_inputs(names)
        assert rid == 1
        c.send_input(rid, types, [42, 2.5, 0b101, 0b001])
        assert wait_until(lambda: server.value("input_int_register_7") == (42,))
        assert server.value("input_double_register_9") == (2.5,)
        assert server.value("actual_digital_output_bits") == (1,)
        # wrong size and unknown recipe: ignored and counted
        before = server.malformed
        c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([rid]) + b"\x00" * 3))
        c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([9]) + b"\x00" * 4))
        assert wait_until(lambda: server.malformed == before + 2)
        assert server.value("input_int_register_7") == (42,)


@pytest.mark.wire
def test_minimal_script_and_speedl_handshake(server):
    """A hand-made control session: upload, ready = 1, speedL (realtime) keeps 1,
    stopScript ends the program."""
    cmd_types = ["INT32"] + ["DOUBLE"] * 8
    names = ["input_int_register_0"] + [f"input_double_register_{i}" for i in range(8)]
    with RawRtdeClient(HOST) as c, socket.create_connection((HOST, 30003)) as sc:
        c.handshake(["runtime_state", "output_int_register_0", "actual_TCP_speed"], 125.0)
        rid, types = c.setup_inputs(names)
        assert types == cmd_types
        c.send_input(rid, types, [0] + [0.0] * 8)
        script = "def rtde_control():\n    global x = # int register offset\n0\n" \
                 "    while True:\n        sync()\n    end\nend\n"
        half = len(script) // 2
        sc.sendall(script[:half].encode())
        time.sleep(0.02)
        sc.sendall(script[half:].encode())
        assert wait_until(lambda: c.read_data()[:2] == [PLAYING, 1])
        c.send_input(rid, types, [CMD_SPEEDL, 0.01, 0, 0, 0, 0, 0, 1.0, 0.0])
        assert wait_until(lambda: c.read_data()[2][0] == pytest.approx(0.01))
        assert c.read_data()[1] == 1  # realtime: ready, not done
        c.send_input(rid, types, [255] + [0.0] * 8)
        assert wait_until(lambda: c.read_data()[0] == STOPPED)
    speedl = [e for e in server.events() if e["event"] == "speedL"]
    assert speedl and speedl[-1]["speed"][0] == pytest.approx(0.01)


@pytest.mark.wire
def test_events_file_is_json_lines(server):
    lines = server.events_file.read_text().splitlines()
    recs = [json.loads(line) for line in lines]
    assert recs[0]["event"] == "start"
    assert all(isinstance(r["t"], float) and "event" in r for r in recs)
    assert {"connect", "disconnect", "script", "stopScript"} <= {r["event"] for r in recs}


@pytest.mark.wire
def test_unknown_message_types_get_a_text_message_and_the_connection_stays(server):
    with RawRtdeClient(HOST) as c:
        assert c.protocol(2)
        for t in (0x00, 0x7A, 0xFF):
            c.send_raw(rp.pack_message(t, b"junk"))
        c.send_raw(rp.pack_message(rp.TEXT_MESSAGE, b"\x02hi\x02me\x03"))  # a client may
        for t in (0x00, 0x7A, 0xFF):
            level, text, source = c.read_text()
            assert level == rp.LEVEL_ERROR and source == "RTDE"
            assert f"unknown message type {t}" in text
        c.send_raw(rp.pack_message(rp.REQUEST_PROTOCOL_VERSION, b""))  # short payload
        assert c.read_message() == (rp.REQUEST_PROTOCOL_VERSION, b"\x00")
        assert c.controller_version()[0] == 3
        # O without a frequency: refused with a text message, recipe id 0
        assert c.reply(rp.pack_message(rp.CONTROL_PACKAGE_SETUP_OUTPUTS, b"ab"),
                       rp.CONTROL_PACKAGE_SETUP_OUTPUTS) == b"\x00"
        assert "without a frequency" in c.texts[-1][1]
        assert struct.unpack(">IIII", c.reply(rp.encode_get_version(),
                                              rp.GET_URCONTROL_VERSION))[1] == 15


@pytest.mark.wire
def test_usb_sensor_is_a_pty_fed_by_the_work_cell():
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    import semiactive.mock.optoforce  # noqa: F401
    with MockServer(cfg, host=private_loopback(), sensor="usb") as s:
        path = s.sensor_port
        assert isinstance(path, str) and path.startswith("/dev/")
        fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
        try:
            data = b""
            end = time.monotonic() + 2.0
            while data.count(b"\xaa\x07\x08\x10") < 2 and time.monotonic() < end:
                if select.select([fd], [], [], 0.5)[0]:
                    data += os.read(fd, 4096)
            assert data.count(b"\xaa\x07\x08\x10") >= 2
        finally:
            os.close(fd)


@pytest.mark.wire
def test_run_mock_serves_until_sigterm(tmp_path):
    events = tmp_path / "ev.jsonl"
    host = private_loopback()
    proc = subprocess.Popen(
        [sys.executable, "-m", "semiactive.mock.ur", "--config",
         str(ROOT / "config" / "balloon.yaml"), "--host", host, "--sensor", "none",
         "--events", str(events), "--fault", "force-spike@1"],
        stdout=subprocess.PIPE, text=True)
    try:
        banner = proc.stdout.readline()
        assert host in banner and "30004" in banner
        with socket.create_connection((host, 29999), timeout=2.0) as d:
            f = d.makefile("rwb", buffering=0)
            assert f.readline()
            d.sendall(b"robotmode\n")
            assert f.readline() == b"Robotmode: RUNNING\n"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5.0) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    names = [json.loads(line)["event"] for line in events.read_text().splitlines()]
    assert names[0] == "start" and "stop" in names and "dashboard" in names

"""Hypothesis-driven hostile clients on the mock controller's ports (RTDE 30004, dashboard
29999, script 30003), while a well-behaved ``ur_rtde`` RTDEReceiveInterface stays connected.

``test_mock_malformed.py`` covers a fixed list of malformed inputs; here the messages are
random: random bytes, lying size fields (truncated and oversized), random message types and
payloads, wrong recipe ids after a real input setup, clients that vanish mid-handshake (FIN or
RST). After every example the receive interface's timestamp has advanced; at the end the mock
logged no internal error and still serves new clients.
"""

from __future__ import annotations

import socket
import struct
from pathlib import Path

import pytest
import rtde_receive
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive import config
from semiactive.mock.ur import rtde_protocol as rp
from semiactive.mock.ur.process import MockProcess, private_loopback
from semiactive.mock.ur.rawclient import RawRtdeClient, wait_until

pytestmark = pytest.mark.wire


ROOT = Path(__file__).resolve().parents[1]
HOST = private_loopback()
SET = settings(max_examples=40, deadline=None,
               suppress_health_check=[HealthCheck.too_slow,
                                      HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def served():
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    with MockProcess(cfg, host=HOST, sensor="none") as mock:
        r = rtde_receive.RTDEReceiveInterface(HOST)
        try:
            yield mock, r
        finally:
            r.disconnect()
        assert not mock.events_named("error"), mock.events_named("error")[:3]
        assert not mock.events_named("crash")


def _advancing(mock, r) -> None:
    """The real client is connected and its timestamp moves (fresh data keeps coming)."""
    t1 = r.getTimestamp()
    assert wait_until(lambda: r.getTimestamp() > t1, 0.5), "timestamp stalled"
    assert r.isConnected()
    assert mock.clock() - r.getTimestamp() < 0.1


def _finish(s: socket.socket, how: str) -> None:
    if how == "rst":
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    elif how == "read":
        s.settimeout(0.02)
        try:
            s.recv(65536)
        except OSError:
            pass
    s.close()


TYPES = [rp.REQUEST_PROTOCOL_VERSION, rp.GET_URCONTROL_VERSION, rp.TEXT_MESSAGE,
         rp.DATA_PACKAGE, rp.CONTROL_PACKAGE_SETUP_OUTPUTS, rp.CONTROL_PACKAGE_SETUP_INPUTS,
         rp.CONTROL_PACKAGE_START, rp.CONTROL_PACKAGE_PAUSE]
NAMES = ["timestamp", "actual_q", "actual_TCP_pose", "input_int_register_24",
         "input_double_register_30", "speed_slider_mask", "nonsense", "", "output_int_register_0"]


@st.composite
def rtde_chunk(draw):
    kind = draw(st.integers(0, 6))
    if kind == 0:  # random bytes
        return draw(st.binary(max_size=300))
    if kind == 1:  # a message with a random type and payload
        typ = draw(st.one_of(st.sampled_from(TYPES), st.integers(0, 255)))
        return rp.pack_message(typ, draw(st.binary(max_size=200)))
    if kind == 2:  # truncated: the size field promises more than is sent
        typ = draw(st.sampled_from(TYPES))
        body = draw(st.binary(max_size=50))
        size = draw(st.integers(len(body) + 4, 0xFFFF))
        return struct.pack(">HB", size, typ) + body
    if kind == 3:  # size field below the header size
        return struct.pack(">HB", draw(st.integers(0, 2)), draw(st.sampled_from(TYPES)))
    if kind == 4:  # oversized output setup: many (bogus) names
        names = draw(st.lists(st.sampled_from(NAMES), max_size=2000))
        freq = draw(st.floats(allow_nan=True, allow_infinity=True))
        payload = struct.pack(">d", freq) + ",".join(names).encode()
        return rp.pack_message(rp.CONTROL_PACKAGE_SETUP_OUTPUTS, payload[:0xFFFF - 3])
    if kind == 5:  # well-formed handshake pieces, in any order
        return draw(st.sampled_from([rp.encode_request_protocol(2), rp.encode_request_protocol(9),
                                     rp.encode_get_version(), rp.encode_start(),
                                     rp.encode_pause(),
                                     rp.encode_output_setup(["timestamp"], 500.0),
                                     rp.encode_input_setup(["input_int_register_30"])]))
    return rp.pack_message(rp.DATA_PACKAGE, bytes([draw(st.integers(0, 255))])
                           + draw(st.binary(max_size=60)))


@SET
@given(st.lists(rtde_chunk(), min_size=1, max_size=12), st.sampled_from(["fin", "rst", "read"]))
def test_rtde_random_messages(served, chunks, how):
    mock, r = served
    s = socket.create_connection((HOST, 30004), timeout=2.0)
    try:
        for c in chunks:
            try:
                s.sendall(c)
            except OSError:
                break  # the server dropped us (protocol error): fine
    finally:
        _finish(s, how)
    _advancing(mock, r)


@SET
@given(st.lists(st.sampled_from(NAMES[3:5] + ["input_bit_register_70"]), min_size=1,
                max_size=3, unique=True),
       st.lists(st.tuples(st.integers(0, 255), st.binary(max_size=40)), min_size=1,
                max_size=10),
       st.sampled_from(["fin", "rst", "read"]))
def test_rtde_wrong_recipe_ids_and_sizes(served, names, packages, how):
    """A real input setup, then data packages with random recipe ids and lengths."""
    mock, r = served
    c = RawRtdeClient(HOST)
    try:
        assert c.protocol()
        rid, types = c.setup_inputs(names)
        for recipe, body in packages:
            try:
                c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([recipe]) + body))
            except OSError:
                break
    finally:
        _finish(c.sock, how)
    _advancing(mock, r)


@SET
def _send_chunks(port: int, chunks: list[bytes], how: str) -> None:
    """Send ``chunks`` to ``port`` on the mock, then leave as ``how`` (fin, rst, read)."""
    s = socket.create_connection((HOST, port), timeout=2.0)
    try:
        for c in chunks:
            try:
                s.sendall(c)
            except OSError:
                break
    finally:
        _finish(s, how)


@given(st.lists(st.one_of(st.binary(max_size=200), st.text(max_size=60).map(str.encode),
                          st.sampled_from([b"\n", b"\r\n", b"x" * 5000, b"\xff" * 10])),
                min_size=1, max_size=8),
       st.sampled_from(["fin", "rst", "read"]))
def test_dashboard_random_lines(served, chunks, how):
    mock, r = served
    _send_chunks(29999, chunks, how)
    _advancing(mock, r)


@SET
@given(st.lists(st.one_of(
    st.binary(max_size=300),
    st.sampled_from([b"def rtde_control():\n", b"  while True:\n", b"end\n", b"sec x():\n",
                     b"\x00" * 100, b"y" * 70000])),
    min_size=1, max_size=6),
    st.sampled_from(["fin", "rst", "read"]))
def test_script_port_random_bytes(served, chunks, how):
    mock, r = served
    _send_chunks(30003, chunks, how)
    _advancing(mock, r)


def test_still_serving_new_clients_after_the_fuzzing(served):
    mock, r = served
    _advancing(mock, r)
    r2 = rtde_receive.RTDEReceiveInterface(HOST)
    try:
        assert wait_until(lambda: r2.getTimestamp() > 0, 1.0)
    finally:
        r2.disconnect()
    with socket.create_connection((HOST, 29999), timeout=2.0) as d:
        f = d.makefile("rb")
        assert f.readline().startswith(b"Connected")
        d.sendall(b"robotmode\n")
        assert f.readline().startswith(b"Robotmode")
    with RawRtdeClient(HOST) as c:
        c.handshake(["timestamp"], 125.0)
        assert c.read_data()[0] > 0
    assert mock.malformed > 0

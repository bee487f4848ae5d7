"""Malformed and hostile input never kills the mock controller nor stalls its streams."""

from __future__ import annotations

import random
import socket
import struct
import threading
import time
from pathlib import Path

import pytest
import rtde_receive

from semiactive import config
from semiactive.mock.ur import rtde_protocol as rp
from semiactive.mock.ur.process import MockProcess, private_loopback
from semiactive.mock.ur.rawclient import RawRtdeClient, wait_until

pytestmark = pytest.mark.wire


ROOT = Path(__file__).resolve().parents[1]
HOST = private_loopback()


def connect(port: int = 30004) -> socket.socket:
    return socket.create_connection((HOST, port), timeout=2.0)


def send_and_vanish(data: bytes, port: int = 30004) -> None:
    with connect(port) as s:
        s.sendall(data)


class GapMeter(threading.Thread):
    """A raw RTDE client that records the controller timestamp of every data package."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.client = RawRtdeClient(HOST)
        self.client.handshake(["timestamp"], 125.0)
        self.peer = "{}:{}".format(*self.client.sock.getsockname())
        self.stop = threading.Event()
        self.stamps: list[float] = []
        self.error: Exception | None = None

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                self.stamps.append(self.client.read_data()[0])
        except Exception as e:  # noqa: BLE001 - reported by the test
            self.error = e


def test_malformed_input_never_kills_the_server():
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    with MockProcess(cfg, host=HOST, sensor="none") as mock:
        r = rtde_receive.RTDEReceiveInterface(HOST)
        meter = GapMeter()
        meter.start()
        t_start = time.monotonic()
        try:
            def fresh() -> bool:
                return r.isConnected() and mock.clock() - r.getTimestamp() < 0.1

            # truncated headers and bodies, then the client vanishes
            send_and_vanish(b"\x00")
            send_and_vanish(b"\x00\x10")
            send_and_vanish(struct.pack(">HB", 100, ord("O")) + b"x" * 10)
            # size fields below the header size: the server drops that connection only
            for size in (0, 1, 2):
                with connect() as s:
                    s.sendall(struct.pack(">HB", size, ord("v")) + b"\x00" * 8)
                    s.settimeout(1.0)
                    assert s.recv(100) == b""
            # unknown types, unknown recipe ids, wrong sizes; the connection stays usable
            with RawRtdeClient(HOST) as c:
                assert c.protocol(2)
                for t in (0, 1, 0x4D, 0x7F, 0xFF):
                    c.send_raw(rp.pack_message(t, b"garbage"))
                rid, types = c.setup_inputs(["input_int_register_30", "input_double_register_30"])
                c.send_raw(rp.pack_message(rp.DATA_PACKAGE, b""))
                c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([rid]) + b"\x01\x02"))
                c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([rid + 5]) + b"\x00" * 12))
                c.send_raw(rp.pack_message(rp.DATA_PACKAGE, bytes([rid]) + b"\x00" * 40))
                c.send_raw(rp.pack_message(rp.CONTROL_PACKAGE_SETUP_INPUTS, b",,,\xff\xfe,"))
                assert c.controller_version()[0] == 3
                big = rp.pack_message(rp.CONTROL_PACKAGE_SETUP_OUTPUTS,
                                      struct.pack(">d", 125.0) + b"x," * 32000)
                p = c.reply(big, rp.CONTROL_PACKAGE_SETUP_OUTPUTS)
                assert p == b"\x00"  # over the guide's 2048 bytes of names: refused
                assert "2048" in c.texts[-1][1]
                _, types = c.setup_outputs(["timestamp"], float("nan"))
                assert c.protocol()
            assert wait_until(fresh, 0.5)
            # clients vanishing mid-handshake, or never reading a fast stream
            send_and_vanish(rp.encode_request_protocol())
            send_and_vanish(rp.encode_request_protocol() + rp.encode_get_version() +
                            rp.encode_output_setup(["timestamp", "actual_q"], 125.0) +
                            rp.encode_start())
            lazy = connect()
            lazy.sendall(rp.encode_output_setup(
                ["timestamp", "actual_q", "actual_TCP_pose", "target_q", "actual_current"],
                125.0) + rp.encode_start())
            # dashboard: binary, an endless line, many lines, vanish mid-line
            with connect(29999) as d:
                d.sendall(bytes(range(256)) * 40)
                d.sendall(b"\n" + b"popup x\n" * 200 + b"\x00\xff\r\n")
                d.settimeout(2.0)
                got = b""
                while got.count(b"\n") < 203:
                    chunk = d.recv(65536)
                    assert chunk
                    got += chunk
            send_and_vanish(b"get serial num", 29999)
            # script port: garbage, a program that never ends, a huge line
            send_and_vanish(bytes(random.Random(1).randrange(256) for _ in range(5000)), 30003)
            send_and_vanish(b"def rtde_control():\n  while True:\n", 30003)
            send_and_vanish(b"x" * 200_000, 30003)
            # random RTDE messages
            rng = random.Random(7)
            for _ in range(5):
                with connect() as s:
                    for _ in range(40):
                        typ = rng.choice([0x56, 0x76, 0x4F, 0x49, 0x53, 0x50, 0x55,
                                          rng.randrange(256)])
                        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(60)))
                        s.sendall(rp.pack_message(typ, payload))
            lazy.close()
            # the real client kept getting fresh data all along, and still does
            assert wait_until(fresh, 0.5)
            r2 = rtde_receive.RTDEReceiveInterface(HOST)
            assert r2.getTimestamp() > 0
            r2.disconnect()
            assert mock.malformed > 10
            assert mock.status()["program_running"] is False
            # the raw stream never stalled (~2 s, at least)
            while time.monotonic() - t_start < 2.0:
                time.sleep(0.05)
        finally:
            meter.stop.set()
            meter.join(timeout=2.0)
            meter.client.close()
            r.disconnect()
        assert meter.error is None
        # every controller cycle reached the meter (125 Hz, f = 125: one package per cycle):
        # the hostile clients made the mock skip or drop none of them. A cycle can only be
        # missing where the mock's own tick ran late (the machine stalled), never otherwise.
        ticks = [round(t / mock.period) for t in meter.stamps]
        gaps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
        assert len(ticks) > 100 and min(gaps) == 1
        assert sum(g - 1 for g in gaps) == 0 or mock.status()["late_ticks"] > 0
        gone = mock.wait_event("disconnect", timeout=2.0, peer=meter.peer)
        assert gone is not None and gone["dropped"] == 0
        assert not mock.events_named("error") and not mock.events_named("crash")
        disconnects = mock.events_named("disconnect")
        assert any("protocol error" in e["reason"] for e in disconnects)

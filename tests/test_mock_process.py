"""The one child-process launcher of the mock controller: ``MockProcess`` and
``free_loopback`` (what ``demo``, the tools and the ur_rtde tests use)."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from semiactive import config
from semiactive.mock.ur.process import CONTROLLER_PORTS, MockProcess, free_loopback

pytestmark = pytest.mark.wire


ROOT = Path(__file__).resolve().parents[1]


def test_free_loopback_hands_out_an_address_with_every_controller_port_free():
    host = free_loopback()
    a, b, c, d = (int(x) for x in host.split("."))
    assert (a, b, c) == (127, 0, 0) and 180 <= d <= 250
    for port in CONTROLLER_PORTS:
        with socket.socket() as s:
            s.bind((host, port))  # would raise if taken


def test_mock_process_serves_reports_and_stops(tmp_path):
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    events = tmp_path / "events.jsonl"
    with MockProcess(cfg, events_path=events, sensor="none") as mock:
        assert mock.banner.startswith(f"mock UR10 cb3 3.15.7.106331 at 125 Hz on {mock.host}")
        assert "rtde 30004" in mock.banner and "dashboard 29999" in mock.banner
        assert mock.serving and mock.pid is not None
        with socket.create_connection((mock.host, 29999), timeout=2.0) as s:
            f = s.makefile("rb")
            f.readline()
            s.sendall(b"robotmode\n")
            assert f.readline() == b"Robotmode: RUNNING\n"
            f.close()
        start = mock.events()[0]
        assert start["event"] == "start" and start["host"] == mock.host
        assert mock.wait_event("dashboard", cmd="robotmode") is not None
        assert mock.status()["robot_mode"] == 7
    with pytest.raises(RuntimeError):
        mock.status()
    names = [json.loads(line)["event"] for line in events.read_text().splitlines()]
    assert names[0] == "start" and names[-1] == "stop" and "dashboard" in names


def test_a_bad_fault_spec_is_refused_before_any_process_starts():
    cfg = config.load(ROOT / "config" / "balloon.yaml")
    with pytest.raises(ValueError, match="unknown fault 'meteor'"):
        MockProcess(cfg, faults=["meteor@1"])


@pytest.mark.parametrize("host", ["", "0.0.0.0", "::", "8.8.8.8", "192.168.1.10"])
def test_the_mock_serves_on_loopback_only_unless_asked(host, capsys):
    from semiactive.cli import main

    assert main(["mock", "config/balloon.yaml", "--host", host]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-remote" in err[0]


def test_a_loopback_address_is_accepted():
    from semiactive.mock.ur.serve import bind_refusal

    assert bind_refusal("127.0.0.1") is None and bind_refusal("127.4.5.6") is None
    assert bind_refusal("::1") is None
    assert bind_refusal("0.0.0.0", allow_remote=True) is None

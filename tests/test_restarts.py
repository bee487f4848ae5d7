"""Restarts: the mock controller restarted mid-trial, and trials back to back in one process.

* The mock (``MockProcess``, a child process) is stopped during the hold and a new one started on
  the same address: the trial (in its own process, as ``semiactive run`` would be) stops with
  ``robot_disconnected``, exits cleanly, and the next trial against the new mock completes.
* Two trials through the Python API ``run_trial`` in this process leave no thread
  (``threading.enumerate()``) and no file descriptor (``/proc/self/fd``) behind.

Each mock gets a random address in 127.64-127.x (``private_loopback``): no other test, and
no other run of this file on the machine, takes it while the mock is down between stop and
restart (a fixed address did: a concurrent run's runner reconnected to this mock and took
its sensor stream).
"""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rtde_control  # noqa: F401 - a required dependency: fail, never skip
from host_margins import MARGINS  # noqa: E402
from known_gaps import LIBRARY_CRASH  # noqa: E402

from semiactive import config  # noqa: E402
from semiactive.mock.ur.process import MockProcess, private_loopback  # noqa: E402
from semiactive.trial.recorder import read_csv  # noqa: E402
from semiactive.worlds.ur_trial import run_trial  # noqa: E402

pytestmark = pytest.mark.wire

ROOT = Path(__file__).resolve().parents[1]
BALLOON = ROOT / "config" / "balloon.yaml"
# no prompt, no progress, no echo, whichever of these keywords run_trial has
QUIET = {k: v for k, v in {"confirm": False, "progress": False, "echo": False}.items()
         if k in inspect.signature(run_trial).parameters}

_CHILD = """
import json, sys
from semiactive import config
from semiactive.worlds.ur_trial import run_trial

a = json.loads(sys.argv[1])
cfg = config.from_dict(a["config"], "balloon")
code, summary = run_trial(cfg, a["host"], a["out"], **a["kw"])
sys.exit(code)
"""


def _spawn(cfg, host, out) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    arg = json.dumps({"config": cfg.to_dict(), "host": host, "out": str(out), "kw": QUIET})
    return subprocess.Popen([sys.executable, "-c", _CHILD, arg], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _summary(out) -> dict:
    return json.loads((Path(out) / "summary.json").read_text())


def _early(proc, out) -> str:
    """Why the trial ended before the test could act (for the failure message)."""
    _, err = proc.communicate()
    p = Path(out) / "summary.json"
    return f"exit {proc.returncode}: {p.read_text() if p.exists() else ''} {err}"


def _in_contact(out) -> bool:
    p = Path(out) / "trial.csv"
    if not p.exists():
        return False
    try:
        return bool((read_csv(p)["phase"] == 2).any())
    except Exception:  # noqa: BLE001 - a row being written
        return False


def test_mock_restarted_mid_trial(tmp_path):
    host = private_loopback()
    cfg = config.load(BALLOON, MARGINS + ["trial.duration=8"])
    mock = MockProcess(cfg, host=host, sensor="udp")
    mock.start()
    try:
        out = tmp_path / "cut"
        proc = _spawn(cfg, host, out)
        deadline = time.monotonic() + 20.0
        while not _in_contact(tmp_path / "cut") and time.monotonic() < deadline:
            assert proc.poll() is None, _early(proc, out)
            time.sleep(0.05)
        assert _in_contact(tmp_path / "cut")
        time.sleep(0.3)
        t_cut = time.monotonic()
        mock.stop()
        mock = MockProcess(cfg, host=host, sensor="udp")  # same address, fresh controller
        mock.start()
        _, err = proc.communicate(timeout=30)
        t_exit = time.monotonic()
        crashed = proc.returncode in LIBRARY_CRASH
        if proc.returncode == -signal.SIGKILL:
            # ur_rtde hung in its reconnect loop (GIL held) past the runner watchdog's 5 s:
            # the watchdog process stopped the program, killed the runner and said why
            s = _summary(tmp_path / "cut")
            assert s["stop_reason"] == "internal_error" and "stopped advancing" in s["error"], s
        elif crashed:
            # ur_rtde's reconnect thread killed the runner (known gap; also seen unloaded,
            # after the runner had written its own summary): the summary is the runner's or
            # its watchdog process's, and the rows are on disk (each written at once)
            deadline = time.monotonic() + 6.0
            while not (tmp_path / "cut" / "summary.json").exists() \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
            s = _summary(tmp_path / "cut")
            assert s["stop_reason"] in ("robot_disconnected", "internal_error"), s
        else:
            assert proc.returncode == 1, err
            assert "Traceback" not in err, err
            s = _summary(tmp_path / "cut")
            assert s["stop_reason"] == "robot_disconnected", s
            assert s["retracted"] is False  # never moved again after a lost robot
        assert t_exit - t_cut < 15.0
        # the new controller was never commanded by the dying run
        assert not mock.events_named("speedL")
        # the next run against the restarted mock succeeds
        cfg2 = config.load(BALLOON, MARGINS + ["trial.duration=1.0"])
        proc2 = _spawn(cfg2, host, tmp_path / "next")
        _, err2 = proc2.communicate(timeout=60)
        assert proc2.returncode == 0, (err2, _summary(tmp_path / "next"), crashed)
        assert _summary(tmp_path / "next")["stop_reason"] == "completed"
        if crashed:
            pytest.xfail(f"ur_rtde crashed (signal {-proc.returncode}) reconnecting after the "
                         "cut; everything else held")
    finally:
        for p in [v for k, v in locals().items() if k in ("proc", "proc2")]:
            if p.poll() is None:
                p.kill()
                p.communicate()
        mock.stop()


def _fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


def _threads() -> set[str]:
    return {f"{t.name}:{t.ident}" for t in threading.enumerate()}


def test_back_to_back_trials_leave_nothing_behind(tmp_path):
    host = private_loopback()
    cfg = config.load(BALLOON, MARGINS + ["trial.duration=0.5"])
    with MockProcess(cfg, host=host, sensor="udp") as mock:
        fds0, th0 = _fds(), _threads()
        tasks0 = len(os.listdir("/proc/self/task"))
        for k in range(2):
            code, summary = run_trial(cfg, mock.host, tmp_path / f"t{k}", **QUIET)
            assert code == 0, summary
            assert summary["stop_reason"] == "completed"
        time.sleep(0.2)  # let joined threads finish unwinding
        leaked_fds = {fd: os.readlink(f"/proc/self/fd/{fd}") for fd in _fds() - fds0
                      if os.path.exists(f"/proc/self/fd/{fd}")}
        leaked_threads = _threads() - th0
        tasks1 = len(os.listdir("/proc/self/task"))
    assert not leaked_threads, leaked_threads
    assert not leaked_fds, leaked_fds
    assert tasks1 <= tasks0, (tasks0, tasks1)  # no native (ur_rtde) thread either


def test_sigint_mid_trial_stops_and_leaves_the_robot_still(tmp_path):
    """Operator interrupt during the hold: speedStop within 60 ms of the signal, exit 1 with
    ``interrupted``, a clean exit, and the robot at rest afterwards. (The retract that follows
    is not asserted: see the report, a blocking speedStop can outlast the 50 ms watchdog.)"""
    import signal

    host = private_loopback()
    cfg = config.load(BALLOON, MARGINS + ["trial.duration=8"])
    with MockProcess(cfg, host=host, sensor="udp") as mock:
        out = tmp_path
        proc = _spawn(cfg, host, out)
        deadline = time.monotonic() + 20.0
        while not _in_contact(tmp_path) and time.monotonic() < deadline:
            assert proc.poll() is None, _early(proc, out)
            time.sleep(0.05)
        time.sleep(0.3)
        t_sig = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        stops = [e["t"] - t_sig for e in mock.events_named("speedStop") if e["t"] >= t_sig]
        time.sleep(0.3)
        speed = float(abs(mock.tcp_speed()).max())
    assert proc.returncode == 1, err
    assert "Traceback" not in err, err
    s = _summary(tmp_path)
    assert s["stop_reason"] == "interrupted"
    assert stops and stops[0] <= 0.060, stops
    assert speed < 1e-6


def test_restart_program_after_the_watchdog_ended_it_rearms_and_accepts_commands():
    """The watchdog ends the control program (no command for one period); restart_program
    re-uploads it, waits until it runs (ur_rtde refuses commands to a program it does not
    see running: a setWatchdog sent at once after the upload failed) and re-arms the
    watchdog; a program still running is replaced the same way."""
    from semiactive.worlds.ur import URBackend

    host = private_loopback()
    cfg = config.load(BALLOON)
    with MockProcess(cfg, host=host, sensor="none") as mock:
        robot = URBackend(host, cfg.trial.rate_hz, cfg.robot)
        try:
            robot.connect()
            assert robot.arm_watchdog()
            def restarted(k) -> None:
                t = time.monotonic()
                assert robot.restart_program(), k
                armed = mock.wait_event("setWatchdog", timeout=2.0, after=t,
                                        min_frequency=cfg.robot.watchdog_hz)
                assert armed is not None, k  # re-armed on the new program
                # the next command is accepted, unless this host stalled past the watchdog
                # period since (the program then ended again, as it should): no test may
                # assume the machine never stalls for 50 ms
                assert robot.speed_l(0.0) or mock.wait_event(
                    "watchdog", timeout=1.0, after=armed["t"]) is not None, k

            for k in range(2):
                t = time.monotonic()
                assert mock.wait_event("watchdog", timeout=5.0, after=t) is not None
                deadline = time.monotonic() + 2.0
                while robot.read().program_running and time.monotonic() < deadline:
                    time.sleep(0.01)
                restarted(k)
            robot.kick()
            if robot.read().program_running:
                restarted("running")  # replaces a running program
        finally:
            robot.close()


class _LostControl:
    """An RTDEControlInterface whose controller vanished: what ur_rtde 1.6.5 does then."""

    def isConnected(self) -> bool:  # noqa: N802 - ur_rtde's name
        return False

    def speedL(self, *a) -> bool:  # noqa: N802
        raise RuntimeError("Timeout connecting to UR dashboard server.")


def test_speed_l_to_a_vanished_controller_returns_false():
    from semiactive.worlds.ur import URBackend

    b = URBackend("127.0.1.224", 100.0, config.load(BALLOON).robot)
    b.rtde_c = _LostControl()
    assert b.speed_l(0.01) is False

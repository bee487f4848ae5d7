"""A host that stalls is not a faulty sensor.

The runner process is stopped on purpose (SIGSTOP, 50 ms, SIGCONT) while it holds the balloon:
the sensor's packets queue in the kernel with their arrival stamps, so staleness (judged from
those stamps) sees a live sensor, the late cycle counts as an overrun, and the trial completes.
The RTDE watchdog is set to its 10 Hz floor (100 ms) so that the robot side tolerates the stall
it is meant to tolerate; at the default 20 Hz a 50 ms stall plus a cycle is the robot stopping,
as it should.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rtde_control  # noqa: F401 - a required dependency: fail, never skip

from semiactive import config  # noqa: E402
from semiactive.mock.ur.process import MockProcess, free_loopback  # noqa: E402
from semiactive.trial.recorder import read_csv  # noqa: E402

pytestmark = pytest.mark.wire


ROOT = Path(__file__).resolve().parents[1]
SETS = ["trial.duration=3.0", "robot.watchdog_hz=10", "trial.retract=false"]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _wait_for_contact(csv: Path, timeout: float, proc) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if csv.exists():
            try:
                cols = read_csv(csv)
            except ValueError:
                cols = None
            if cols is not None and (cols["phase"] == 2).sum() > 50:  # half a second in
                return True
        time.sleep(0.05)
    return False


def test_a_50_ms_stall_of_the_runner_mid_contact_is_an_overrun_not_a_sensor_fault(tmp_path):
    cfg = config.load(ROOT / "config" / "balloon.yaml", SETS)
    out = tmp_path / "trial"
    with MockProcess(cfg, host=free_loopback()) as mock:
        argv = [sys.executable, "-m", "semiactive.cli", "run", str(ROOT / "config/balloon.yaml"),
                "--robot", mock.host, "--yes", "--no-plot", "--out", str(out)]
        for s in SETS:
            argv += ["--set", s]
        p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=_env())
        try:
            if not _wait_for_contact(out / "trial.csv", 60.0, p):
                p.kill()
                pytest.fail(f"the trial never held contact: {p.communicate()[1][-2000:]}")
            os.kill(p.pid, signal.SIGSTOP)
            time.sleep(0.05)
            os.kill(p.pid, signal.SIGCONT)
            stdout, stderr = p.communicate(timeout=60.0)
        finally:
            if p.poll() is None:
                p.kill()
                p.communicate()
    summary = json.loads((out / "summary.json").read_text())
    assert p.returncode == 0, stderr
    assert summary["stop_reason"] == "completed", summary
    assert summary["loop"]["period_ms_max"] >= 50.0   # the stall happened, inside the loop
    assert summary["loop"]["overruns"] >= 1

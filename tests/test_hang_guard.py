"""The runner's watchdog process: a trial whose loop stops advancing still ends, with a stop
row and a summary, and the runner process does not hang on."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from semiactive.trial.recorder import COLUMNS, read_csv

pytestmark = pytest.mark.wire

ROOT = Path(__file__).resolve().parents[1]

HUNG_RUNNER = """
import sys, time
from pathlib import Path

import pytest
from semiactive.trial.hang_guard import HangGuard
out = Path(sys.argv[1])
g = HangGuard(out, time.monotonic(), None, 29999, deadline=float(sys.argv[2]))
for _ in range(20):
    g.beat()
    time.sleep(0.01)
print("hanging", flush=True)
time.sleep(60)   # a blocking call that never returns
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _trial_csv(out: Path, rows: int, torn: bool) -> None:
    lines = [",".join(COLUMNS)] + [",".join(["0.5"] * len(COLUMNS))] * rows
    text = "\n".join(lines) + "\n" + ("0.6,1,2" if torn else "")
    (out / "trial.csv").write_text(text)


def test_a_hung_runner_is_ended_with_a_stop_row_and_a_summary(tmp_path):
    _trial_csv(tmp_path, 3, torn=True)
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", HUNG_RUNNER, str(tmp_path), "0.5"],
                       capture_output=True, text=True, timeout=30, env=_env())
    elapsed = time.monotonic() - t0
    assert p.returncode == -9, p.stderr        # killed: a hung process runs no handler
    assert elapsed < 20.0                      # not the 60 s the call would have blocked
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "internal_error"
    assert summary["ended_by"] == "runner watchdog" and summary["loop_silent_s"] >= 0.5
    assert summary["samples"] == 3
    cols = read_csv(tmp_path / "trial.csv")
    assert cols["timestamp"].size == 4          # the torn line is gone, a stop row added
    assert cols["phase"][-1] == 5.0
    raw = (tmp_path / "trial.csv").read_text()
    assert raw.endswith("\n") and "0.6,1,2" not in raw


DONE_RUNNER = """
import sys, time
from pathlib import Path

import pytest
from semiactive.trial.hang_guard import HangGuard
g = HangGuard(Path(sys.argv[1]), time.monotonic(), None, 29999, deadline=0.3)
for _ in range(5):
    g.beat()
    time.sleep(0.01)
g.done()
time.sleep(1.0)   # slow work after the trial (a figure): not a hang
"""


def test_a_runner_that_finished_is_left_alone(tmp_path):
    _trial_csv(tmp_path, 2, torn=False)
    p = subprocess.run([sys.executable, "-c", DONE_RUNNER, str(tmp_path)],
                       capture_output=True, text=True, timeout=30, env=_env())
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "summary.json").exists()
    assert read_csv(tmp_path / "trial.csv")["timestamp"].size == 2


KILLED_RUNNER = """
import os, signal, sys, time
from pathlib import Path

import pytest
from semiactive.trial.hang_guard import HangGuard

g = HangGuard(Path(sys.argv[1]), time.monotonic(), None, 29999, deadline=30.0)
g.beat()
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_runner_killed_from_outside_still_gets_a_summary(tmp_path):
    _trial_csv(tmp_path, 2, torn=False)
    p = subprocess.run([sys.executable, "-c", KILLED_RUNNER, str(tmp_path)],
                       capture_output=True, text=True, timeout=30, env=_env())
    assert p.returncode == -9
    deadline = time.monotonic() + 10.0
    while not (tmp_path / "summary.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "internal_error" and "killed" in summary["error"]

"""The mock's lying sensor over the wire: the UDP device frozen or drifting at first contact
(``environment.sensor_fault``), the runner through the real ur_rtde client, a named stop, the
arm at rest, whole rows and a summary in the folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rtde_receive
from test_runner_e2e import _cfg, _summary, _trial

from semiactive.mock.ur.process import MockProcess
from semiactive.trial.recorder import read_csv

pytestmark = pytest.mark.wire


@pytest.mark.parametrize("fault,named,host", [
    ("frozen@contact", "frozen", "127.0.0.171"),
    ("drift=-1.5@contact", "crept", "127.0.0.172"),
], ids=["frozen", "drift"])
def test_a_lying_sensor_on_the_mock_is_stopped_by_name_below_120_percent(tmp_path, fault, named,
                                                                         host):
    cfg = _cfg(["trial.duration=3.0", f"environment.sensor_fault={fault}"])
    with MockProcess(cfg, host=host, sensor="udp") as mock:
        code, err, _ = _trial(cfg, host, tmp_path)
        r = rtde_receive.RTDEReceiveInterface(host)
        try:
            speed = r.getActualTCPSpeed()
        finally:
            r.disconnect()
        moves = mock.events_named("speedL")
        stops = mock.events_named("speedStop")
    assert code == 1, err
    s = _summary(tmp_path)
    assert s["stop_reason"] == "sensor_invalid" and named in s["error"]
    assert max(abs(v) for v in speed[:3]) < 1e-6                   # the arm at rest
    assert stops and not [e for e in moves if e["t"] > stops[0]["t"] + 0.05]
    cols = read_csv(tmp_path / "trial.csv")
    assert cols["phase"][-1] == 5                                  # the stop row is there
    # the truth: the mock's surface starts robot.start_distance along the axis
    x = cols["s"] - cfg.robot.start_distance
    e = cfg.environment
    xdot = np.gradient(cols["s"], cols["timestamp"])
    f_true = np.where(x > 0.0, np.maximum(e.stiffness * x + e.damping * xdot, 0.0), 0.0)
    assert f_true.max() <= 1.2 * cfg.controller.force_setpoint
    assert json.loads((tmp_path / "trial.json").read_text())["config"]["environment"][
        "sensor_fault"] == fault

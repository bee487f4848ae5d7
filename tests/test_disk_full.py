"""A disk that fills up mid-trial: the robot is stopped, the stop row and the summary still
reach the folder, in the space the trial set aside at its start (the one trial loop over the
simulated world, the recorder the runner uses)."""

from __future__ import annotations

import errno
import os

import numpy as np

from semiactive.config import load
from semiactive.estimation.build import build_estimator
from semiactive.trial import files
from semiactive.trial.loop import run_loop
from semiactive.trial.recorder import CsvRecorder, read_csv
from semiactive.worlds.sim import SimWorld, sim_force_delay

BALLOON = "config/balloon.yaml"


class FillingDisk:
    """An unbuffered file on a disk that is full once ``budget`` bytes are in it, as long as
    the trial's reserve file still holds its space."""

    def __init__(self, path, reserve, budget):
        self._f = open(path, "wb", buffering=0)  # noqa: SIM115 - closed by the recorder
        self.reserve, self.budget = reserve, budget

    def write(self, b):
        if self.reserve.exists() and self._f.tell() + len(b) > self.budget:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self._f.write(b)

    def __getattr__(self, name):
        return getattr(self._f, name)


def test_a_disk_that_fills_mid_trial_stops_the_robot_and_keeps_the_stop_row(tmp_path):
    cfg = load(BALLOON)
    world = SimWorld(cfg, np.random.default_rng(1))
    reserve = files.reserve_space(tmp_path)
    path = tmp_path / "trial.csv"
    rec = CsvRecorder(path, flush_interval=0.0, reserve=reserve,
                      opener=lambda p: FillingDisk(p, reserve, 200_000))
    out = run_loop(cfg, world, world, world, rec, build_estimator(cfg), sim_force_delay(cfg))
    assert out.stop_reason == "internal_error" and "disk full" in out.error
    assert out.speedstop_t is not None                       # the robot was stopped
    assert not reserve.exists() and rec.error is None        # the reserve took the rest
    cols = read_csv(path)
    assert cols["phase"][-1] == 5                            # the stop is in the record
    assert np.all(np.diff(cols["timestamp"]) >= 0)
    assert cols["timestamp"].size == rec.rows_on_disk
    assert files.write_summary(tmp_path / "summary.json", {"stop_reason": out.stop_reason}) \
        is None

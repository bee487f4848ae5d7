"""The batch simulator is the one-trial simulator, many at once: every case gives the figures
of ``semiactive.worlds.sim.simulate`` to rounding, on the same worlds (the configured force
noise plus position noise), with a known stiffness, with the stiffness learnt online (the
windowed estimator on arrays; RLS one object per case), with the retract, bouncing cases
included. A regression guard: the batch runs the same cycle, estimator and metrics code."""

import math

import numpy as np
import pytest

from semiactive.analysis.batch import STOP_NAMES, simulate_batch
from semiactive.analysis.tune import _with_gains, sample_gains
from semiactive.config import load
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate

NOISY = ["environment.position_noise=1e-5", "trial.duration=3", "trial.retract=false"]
#: (name, config, overrides, gain sets, run the retract): the balloon, the balloon three times
#: stiffer (where the paper's gains bounce), the plate; known, learnt (windowed, RLS) k_e
CASES = (
    ("balloon known", "config/balloon_fixed.yaml", ["learning.method=known"], 12, False),
    ("balloon x3 known", "config/balloon_fixed.yaml",
     ["learning.method=known", "environment.stiffness=1500"], 12, False),
    ("plate known", "config/aluminum_plate_fixed.yaml", ["learning.method=known"], 8, False),
    ("balloon learnt", "config/balloon_fixed.yaml", [], 12, False),
    ("balloon x3 learnt", "config/balloon_fixed.yaml", ["environment.stiffness=1500"], 12, False),
    ("plate learnt", "config/aluminum_plate_fixed.yaml", [], 8, False),
    ("balloon rls", "config/balloon_fixed.yaml", ["learning.method=rls"], 6, False),
    ("balloon learnt, retract", "config/balloon_fixed.yaml", ["trial.retract=true"], 6, True),
    ("plate learnt, retract", "config/aluminum_plate_fixed.yaml", ["trial.retract=true"], 4, True),
    ("balloon scheduled", "config/balloon.yaml", [], 6, False),
    ("balloon scheduled x6", "config/balloon.yaml", ["environment.stiffness=3000"], 4, False),
    ("plate scheduled x8", "config/aluminum_plate.yaml", ["environment.stiffness=32000"], 4,
     False),
)
MIN_COMPARED = 80          # cases (gain set x config) that must have been compared
TOL_OVERSHOOT_PP = 1e-6    # overshoot [percentage points]
TOL_SETTLING_S = 1e-9      # settling time [s] (the cycle times are the same floats)
TOL_FINAL_N = 1e-6         # mean force of the last 0.5 s [N]
TOL_PEAK_N = 1e-6          # peak force [N]
TOL_K_REL = 1e-9           # final stiffness estimate, relative


def _compare(name, cfg, g, retract):
    r = simulate_batch(cfg, g[:, 0], g[:, 1], g[:, 2], cfg.environment.stiffness,
                       hold_only=not retract)
    seen = {"compared": 0, "bouncing": 0, "learnt": 0, "retracted": 0}
    for i, (lam, bf, bv) in enumerate(g):
        res = simulate(_with_gains(cfg, lam, bf, bv))
        cols = res.columns()
        m = trial_metrics(cols, cfg.controller.force_setpoint)
        case = f"{name}: lambda={lam:g} bf={bf:g} bv_max={bv:g}"
        assert STOP_NAMES[int(r["stop"][i])] == (res.stop_reason or "completed"), case
        seen["compared"] += 1
        if m["peak_force_N"] is None:       # stopped before contact
            assert not np.isfinite(r["peak_force_N"][i]), case
            continue
        assert r["contact_time_s"][i] == pytest.approx(m["contact_time_s"], abs=1e-12), case
        assert r["peak_force_N"][i] == pytest.approx(m["peak_force_N"], abs=TOL_PEAK_N), case
        assert r["overshoot_pct"][i] == pytest.approx(m["overshoot_pct"],
                                                      abs=TOL_OVERSHOOT_PP), case
        assert int(r["contact_losses"][i]) == m["contact_losses"], case
        if res.stop_reason == "completed":
            want_st = math.inf if m["settling_time_s"] is None else m["settling_time_s"]
            assert r["settling_time_s"][i] == pytest.approx(want_st, abs=TOL_SETTLING_S), case
            assert r["final_force_N"][i] == pytest.approx(m["final_force_N"],
                                                          abs=TOL_FINAL_N), case
        assert r["k_hat"][i] == pytest.approx(cols["k_hat"][-1], rel=TOL_K_REL), case
        assert r["end_s"][i] == pytest.approx(cols["timestamp"][-1], abs=1e-9), case
        if retract and res.stop_reason == "completed":   # back to the start, as the trial
            assert (cols["phase"] == 3).any(), case
            seen["retracted"] += 1
        seen["bouncing"] += m["contact_losses"] > 0
        seen["learnt"] += cfg.learning.method != "known" \
            and abs(cols["k_hat"][-1] - cfg.learning.z0[0]) > 1.0
    return seen


def test_batch_matches_simulate_on_every_case():
    totals = {"compared": 0, "bouncing": 0, "learnt": 0, "retracted": 0}
    for name, path, extra, sets, retract in CASES:
        cfg = load(path, NOISY + extra)
        g = sample_gains(cfg, sets, np.random.default_rng(11))
        for key, v in _compare(name, cfg, g, retract).items():
            totals[key] += v
    assert totals["compared"] >= MIN_COMPARED
    assert totals["bouncing"] >= 3   # the comparison covered the contact switch
    assert totals["learnt"] >= 40    # and the online estimate, not only its prior
    assert totals["retracted"] >= 5  # and the retract


def test_batch_takes_one_transport_delay_per_case():
    plate = "config/aluminum_plate_fixed.yaml"
    world = NOISY + ["learning.method=known"]
    cfg = load(plate, world)
    c = cfg.controller
    delays = np.array([0.0005, 0.004, 0.008, 0.012])
    r = simulate_batch(cfg, c.lam, c.bf, c.bv_max, cfg.environment.stiffness, delays)
    for i, d in enumerate(delays):
        res = simulate(load(plate, world + [f"robot.transport_delay={d}"]))
        m = trial_metrics(res.columns(), c.force_setpoint)
        assert r["overshoot_pct"][i] == pytest.approx(m["overshoot_pct"], abs=TOL_OVERSHOOT_PP)
        assert int(r["contact_losses"][i]) == m["contact_losses"]
    assert len(set(np.round(r["overshoot_pct"], 6))) == len(delays)  # the delay mattered


def test_batch_refuses_what_it_does_not_model():
    with pytest.raises(ValueError, match="speedl"):
        simulate_batch(load("config/paper_sim.yaml"), 0.0, 100.0, 0.0, 1e4)
    with pytest.raises(ValueError, match="slide"):
        simulate_batch(load("config/plate_slide.yaml"), 0.0, 100.0, 0.0, 1e4)


def test_batch_late_window_figures_match_the_trace_rule():
    """late_losses / late_outside / ripple_N are what check.trace_failure reads from a trace."""
    import semiactive.analysis.check as ch

    cfg = load("config/balloon_fixed.yaml", NOISY + ["learning.method=known",
                                               "environment.stiffness=1500"])
    g = sample_gains(cfg, 10, np.random.default_rng(3))
    r = simulate_batch(cfg, g[:, 0], g[:, 1], g[:, 2], cfg.environment.stiffness)
    kinds = set()
    for i, (lam, bf, bv) in enumerate(g):
        res = simulate(_with_gains(cfg, lam, bf, bv))
        want = ch.trace_failure(res.columns(), res.stop_reason, cfg.trial.duration,
                                cfg.controller.force_setpoint)
        stop = STOP_NAMES[int(r["stop"][i])] if r["completed"][i] or r["stop"][i] \
            else "incomplete"
        got = ch.run_failure(stop, int(r["late_losses"][i]), bool(r["late_outside"][i]),
                             float(r["ripple_N"][i]), cfg.controller.force_setpoint)
        assert got == want, (lam, bf, bv)
        kinds.add(got)
    assert len(kinds) >= 2   # stable and failing cases both compared

"""The scheduled law (``controller.law: scheduled``, core/schedule.py): the schedule is the
sampled loop's fastest non-oscillating design, it moves without a bump, an approach speed
the declared range cannot take is refused, and the shipped configs hold their targets over
their whole declared 16x range."""

import math

import numpy as np
import pytest

from semiactive.analysis.batch import simulate_batch
from semiactive.analysis.check import approach_check
from semiactive.cli import main
from semiactive.config import load
from semiactive.core.loop_model import admittance_matrix, spectral_radius
from semiactive.core.schedule import (
    RATE,
    DampingSchedule,
    design_delay_cycles,
    max_approach_speed,
    schedule_damping,
    schedule_kp2,
)
from semiactive.worlds.sim import simulate

SHIPPED = ("config/balloon.yaml", "config/aluminum_plate.yaml")
MAX_OVERSHOOT_PCT = 5.0    # the targets over the declared range
MAX_SETTLING_S = 0.3
MAX_OVERSHOOT_DELAYED_PCT = 8.0
EXTRA_DELAY_S = 0.004


@pytest.mark.parametrize("path", SHIPPED)
def test_the_shipped_config_holds_its_targets_over_the_declared_range(path):
    """12 log-spaced surfaces over trial.stiffness_range x 2 seeds, the config's noise,
    learning on: every trial completes, overshoots <= 5 %, settles within 0.3 s of first
    contact and never loses contact; with 4 ms more command delay (6 surfaces) still no stop
    and no contact loss, overshoot <= 8 %."""
    cfg = load(path)
    c = cfg.controller
    lo, hi = cfg.trial.stiffness_range
    for seed in (1, 2):
        r = simulate_batch(cfg, c.lam, c.bf, c.bv_max, np.geomspace(lo, hi, 12), seed=seed,
                           penetration_limit=False)
        assert r["completed"].all() and not r["stop"].any()
        assert r["overshoot_pct"].max() <= MAX_OVERSHOOT_PCT
        assert r["settling_time_s"].max() <= MAX_SETTLING_S
        assert r["contact_losses"].max() == 0
    r = simulate_batch(cfg, c.lam, c.bf, c.bv_max, np.geomspace(lo, hi, 6),
                       cfg.robot.transport_delay + EXTRA_DELAY_S, penetration_limit=False)
    assert r["completed"].all() and not r["stop"].any()
    assert r["contact_losses"].max() == 0
    assert r["overshoot_pct"].max() <= MAX_OVERSHOOT_DELAYED_PCT


def test_the_paper_law_tuned_at_one_stiffness_does_not():
    """The same sweep fails for the balloon's former fixed gains (tuned at 500 N/m): the
    test above can fail."""
    cfg = load("config/balloon_fixed.yaml", ["trial.stiffness_range=[250, 4000]"])
    c = cfg.controller
    r = simulate_batch(cfg, c.lam, c.bf, c.bv_max, np.geomspace(250.0, 4000.0, 6),
                       penetration_limit=False)
    assert r["overshoot_pct"].max() > 2 * MAX_OVERSHOOT_PCT or r["contact_losses"].max() > 0


def test_the_schedule_is_the_loops_smallest_spectral_radius():
    """At each surface of the range (knots and between them) the tabulated damping is within
    4 % of the one that minimises the spectral radius of the sampled loop it was designed on
    (a dense scan), and its radius within 0.06 of that minimum (the radius has a sharp V
    there: the dominant poles meet on the real axis); below the stiff end the loop stiffness
    (1 + kp2) k is held at the stiff end's."""
    cfg = load("config/aluminum_plate.yaml")
    c = cfg.controller
    sch = DampingSchedule.from_config(cfg, *cfg.trial.stiffness_range)
    delay, T = design_delay_cycles(cfg), 1.0 / cfg.trial.rate_hz
    for k in np.geomspace(sch.k_lo, 2.0 * sch.k_hi, 9):
        kp2 = schedule_kp2.scalar(k, c.kp2, sch.k_ref)
        if k <= sch.k_ref:
            assert (1.0 + kp2) * k == pytest.approx((1.0 + c.kp2) * sch.k_ref)
        b = schedule_damping.scalar(k, sch)

        def radius(bb, k=k, kp2=kp2):
            return spectral_radius(admittance_matrix(c.mass, kp2, bb, k, 0.0, T, delay,
                                                     "command", c.integrator))

        scan = np.geomspace(b / 3.0, 3.0 * b, 601)
        radii = np.array([radius(bb) for bb in scan])
        best = scan[int(np.argmin(radii))]
        assert abs(b / best - 1.0) < 0.04, (k, b, best)
        assert radius(b) < radii.min() + 0.06
        assert radii.min() < 0.7        # and that minimum is a fast loop


def test_the_schedule_moves_without_a_bump():
    """A balloon trial at 1000 N/m: the stiff end's damping until the estimate is usable,
    then the schedule's; the loop stiffness (1 + kp2) k and the damping change by at most
    RATE per cycle, and the commanded speed never jumps by more than the speedL acceleration
    allows in two cycles."""
    cfg = load("config/balloon.yaml", ["environment.stiffness=1000", "trial.duration=1",
                                       "trial.retract=false"])
    cols = simulate(cfg).columns()
    hold = cols["phase"] == 2
    kp2, b, v = cols["kp2_law"][hold], cols["b_law"][hold], cols["v_cmd"][hold]
    sch = DampingSchedule.from_config(cfg, *cfg.trial.stiffness_range)
    assert b[0] == pytest.approx(sch.b_safe) and kp2[0] == cfg.controller.kp2
    assert kp2[-1] > 2.0 * cfg.controller.kp2      # the schedule raised the gain
    for series in (1.0 + kp2, b):
        ratio = series[1:] / series[:-1]
        assert ratio.max() <= RATE * (1 + 1e-12) and ratio.min() >= 1 / RATE / (1 + 1e-12)
    assert np.abs(np.diff(v)).max() <= 2 * cfg.robot.acceleration / cfg.trial.rate_hz


def test_an_approach_speed_the_range_does_not_allow_is_refused(capsys):
    """The bound is printed by check and enforced: above it simulate says so in one line
    (exit 2) and nothing runs; at it the config is accepted."""
    cfg = load("config/aluminum_plate.yaml")
    sch = DampingSchedule.from_config(cfg, *cfg.trial.stiffness_range)
    margin = cfg.safety.check_delay_ticks * cfg.robot_period()
    v_max = max_approach_speed(cfg, sch, cfg.trial.max_overshoot_pct, margin)
    assert cfg.trial.approach_speed < v_max < 0.1
    assert approach_check(cfg) is None
    fast = load("config/aluminum_plate.yaml", [f"trial.approach_speed={1.2 * v_max:.4f}"])
    why = approach_check(fast)
    assert why is not None and "trial.approach_speed" in why and "\n" not in why
    code = main(["simulate", "config/aluminum_plate.yaml", "--no-plot", "--set",
                 f"trial.approach_speed={1.2 * v_max:.4f}", "--out", "/nonexistent/x"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "trial.approach_speed" in err[0]
    # a stiffer declared end lowers the bound
    stiffer = load("config/aluminum_plate.yaml", ["trial.stiffness_range=[2500, 80000]"])
    sch2 = DampingSchedule.from_config(stiffer, 2500.0, 80000.0)
    assert max_approach_speed(stiffer, sch2, 5.0, margin) < v_max


def test_a_scheduled_law_needs_a_declared_range():
    from semiactive.config import ConfigError

    with pytest.raises(ConfigError, match="trial.stiffness_range"):
        load("config/balloon_fixed.yaml", ["controller.law=scheduled"])
    with pytest.raises(ConfigError, match="trial.stiffness_range"):
        load("config/balloon.yaml", ["trial.stiffness_range=[4000, 250]"])
    assert math.isfinite(load("config/balloon.yaml").trial.stiffness_range[1])


def test_tune_searches_the_schedules_constants_over_the_range():
    """For the scheduled law `tune` searches the virtual mass, the force gain and the
    estimate's usability over the declared range: the shipped plate's own constants are
    feasible; a target no candidate can meet names its binding constraint."""
    from semiactive.analysis.tune_schedule import tune_schedule

    cfg = load("config/aluminum_plate.yaml")
    c = cfg.controller
    r = tune_schedule(cfg, 5.0, masses=(c.mass,), kp2s=(c.kp2,),
                      rels=(cfg.learning.schedule_rel,), seeds=(1,))
    assert r.best is not None and r.best.settling_s <= MAX_SETTLING_S
    assert r.best.overshoot_pct <= 5.0 and r.best.losses == 0
    none = tune_schedule(cfg, 0.1, masses=(c.mass,), kp2s=(c.kp2,), rels=(0.45,), seeds=(1,))
    assert none.best is None and none.binding.startswith("overshoot (1 of 1")

"""Benchmark: a shipped config over its declared stiffness range (prints figures).

    python tools/range_sweep.py [--points 12] [--seeds 3]

For ``config/balloon.yaml`` and ``config/aluminum_plate.yaml`` (``controller.law:
scheduled``): ``--points`` log-spaced surfaces over ``trial.stiffness_range`` x ``--seeds``
simulation seeds (the config's own sensor noise, learning on), in the batch simulator (the
one cycle on arrays; ``tests/test_batch_parity.py`` holds it to ``simulate``), nominally and
with 4 ms of extra command delay. Per surface: the worst overshoot [%] and settling time from
first contact [s] over the seeds, contact losses and stops. Beside it: the best single fixed
damping (the paper's law with lambda = 0 and ``controller.bf`` swept over a log grid) over the
same cases, chosen for the smallest worst settling time among those that never stop, never
lose contact and stay within the overshoot target, with its worst case; and the scheduled law
with the config's lambda replaced by the semi-active term of the paper-law config
(``*_fixed.yaml``), to measure what semi-active damping adds on top of the schedule.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from semiactive.analysis.batch import STOP_NAMES, simulate_batch
from semiactive.config import load

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ("balloon", "aluminum_plate")
EXTRA_DELAY = 0.004   # [s]
OVERSHOOT = 5.0       # [%] the target


def run(cfg, lam, bf, bv_max, ks, seeds, extra_delay=0.0):
    """Figures (seeds, cases) of the batch over the surfaces ``ks``."""
    out = {k: [] for k in ("overshoot_pct", "settling_time_s", "contact_losses", "stop",
                           "completed")}
    for s in seeds:
        r = simulate_batch(cfg, lam, bf, bv_max, ks, cfg.robot.transport_delay + extra_delay,
                           seed=s, penetration_limit=False)
        for k in out:
            out[k].append(r[k])
    return {k: np.array(v) for k, v in out.items()}


def worst(r, axis=0):
    return (r["overshoot_pct"].max(axis), r["settling_time_s"].max(axis),
            r["contact_losses"].max(axis), (~r["completed"]).sum(axis))


def stops(r) -> str:
    names = sorted({STOP_NAMES[int(c)] for c in r["stop"].ravel() if c})
    return ", ".join(names) if names else "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    seeds = range(1, args.seeds + 1)
    for name in CONFIGS:
        cfg = load(ROOT / f"config/{name}.yaml")
        c = cfg.controller
        lo, hi = cfg.trial.stiffness_range
        ks = np.geomspace(lo, hi, args.points)
        nominal = run(cfg, c.lam, c.bf, c.bv_max, ks, seeds)
        delayed = run(cfg, c.lam, c.bf, c.bv_max, ks, seeds, EXTRA_DELAY)
        print(f"{name}: scheduled law over {lo:g}..{hi:g} N/m ({hi / lo:g}x), F_d "
              f"{c.force_setpoint:g} N, {args.points} surfaces x {args.seeds} seeds, "
              f"approach {cfg.trial.approach_speed:g} m/s")
        print("  k [N/m]    overshoot %  settle s  losses | +4 ms: overshoot %  losses")
        ov, st, cl, nc = worst(nominal)
        ov4, _, cl4, nc4 = worst(delayed)
        for i, k in enumerate(ks):
            print(f"  {k:8.0f}   {ov[i]:8.2f}    {st[i]:6.3f}   {cl[i]:4d}   |      "
                  f"{ov4[i]:8.2f}   {cl4[i]:4d}")
        print(f"  worst: overshoot {ov.max():.2f} %, settling {st.max():.3f} s, contact losses "
              f"{cl.max()}, incomplete {nc.sum()}, stops {stops(nominal)}; with +4 ms: "
              f"overshoot {ov4.max():.2f} %, losses {cl4.max()}, stops {stops(delayed)}")
        # the best single fixed damping over the same cases
        fixed = load(ROOT / f"config/{name}_fixed.yaml",
                     [f"trial.stiffness_range=[{lo},{hi}]", "controller.lambda=0"])
        grid = np.geomspace(10.0, 1e5, 41)
        bf = np.repeat(grid, ks.size)
        kk = np.tile(ks, grid.size)
        r = run(fixed, 0.0, bf, fixed.controller.bv_max, kk, seeds)
        ovf, stf, clf, ncf = (a.reshape(grid.size, ks.size) for a in worst(r))
        ok = (ncf == 0) & (clf == 0) & (ovf <= OVERSHOOT)
        ok_all = ok.all(axis=1)
        score = np.where(ok_all, stf.max(axis=1), np.inf)
        if np.isfinite(score).any():
            j = int(np.argmin(score))
            why = "within the overshoot target, no stop, no contact loss at every surface"
        else:   # none holds everywhere: the one with the fewest bad surfaces, then settling
            j = int(np.lexsort((stf.max(axis=1), -ok.sum(axis=1)))[0])
            why = f"none holds at every surface; this one fails at {int((~ok[j]).sum())}"
        print(f"  best single fixed damping (paper's law, lambda = 0): b_f = {grid[j]:.4g} "
              f"N s/m ({why}): worst overshoot {ovf[j].max():.2f} %, worst settling "
              f"{stf[j].max():.3f} s (at {ks[int(np.argmax(stf[j]))]:.0f} N/m), contact losses "
              f"{clf[j].max()}, incomplete {ncf[j].sum()}")
        sa = load(ROOT / f"config/{name}_fixed.yaml").controller
        semi = run(cfg, sa.lam, c.bf, sa.bv_max, ks, seeds)
        so, ss, sc, sn = worst(semi)
        print(f"  scheduled + semi-active term (lambda {sa.lam:g}, bv_max {sa.bv_max:g}): worst "
              f"overshoot {so.max():.2f} %, worst settling {ss.max():.3f} s (at "
              f"{ks[int(np.argmax(ss))]:.0f} N/m), contact losses {sc.max()}")


if __name__ == "__main__":
    main()

"""Benchmark of the tuner's vectorised simulator against the one-trial sim.simulate.

The 6 s balloon trial at 100 Hz (config/balloon.yaml, speedl plant): gain sets simulated per
second by :func:`semiactive.analysis.batch.simulate_batch` (10,000 random sets in one batch, and the
full tune chunking) and by
:func:`semiactive.worlds.sim.simulate` (one trial each, retract off so both
simulate the same span: approach + 6 s hold). Goal: 10,000 sets in < 30 s, >= 50x per set.
Also the time ``semiactive check``'s verdict takes
(:func:`semiactive.analysis.check.nonlinear_verdict`, linear analysis + 30 nonlinear runs) on
the balloon and the plate. Goal: under about 2 s.

``--parity N``: the batch simulator against ``sim.simulate`` on N random gain sets per config
as ``tune`` uses them (the configured estimator and noise in both): the spread of the
differences in overshoot, settling time and final force (tests/test_batch_parity.py holds
them to rounding on its cases).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from semiactive.analysis.batch import simulate_batch
from semiactive.analysis.check import nonlinear_verdict
from semiactive.analysis.tune import _with_gains, sample_gains
from semiactive.config import load
from semiactive.worlds.sim import simulate

ROOT = Path(__file__).resolve().parents[1]


def parity(n: int) -> None:
    """Batch vs sim.simulate with the configured estimator and noise (see the docstring)."""
    from semiactive.trial.metrics import trial_metrics

    for name in ("balloon", "aluminum_plate"):
        cfg = load(ROOT / f"config/{name}.yaml", ["trial.retract=false"])
        g = sample_gains(cfg, n, np.random.default_rng(5))
        r = simulate_batch(cfg, g[:, 0], g[:, 1], g[:, 2], cfg.environment.stiffness)
        d_ov, d_st, d_ff, same = [], [], [], 0
        for i, (lam, bf, bv) in enumerate(g):
            res = simulate(_with_gains(cfg, lam, bf, bv))
            m = trial_metrics(res.columns(), cfg.controller.force_setpoint)
            if res.stop_reason != "completed" or not r["completed"][i]:
                same += (res.stop_reason == "completed") == bool(r["completed"][i])
                continue
            same += 1
            d_ov.append(abs(r["overshoot_pct"][i] - m["overshoot_pct"]))
            st = m["settling_time_s"] if m["settling_time_s"] is not None else np.inf
            if np.isfinite(st) and np.isfinite(r["settling_time_s"][i]):
                d_st.append(abs(r["settling_time_s"][i] - st))
            d_ff.append(abs(r["final_force_N"][i] - m["final_force_N"]))

        def q(x):
            return (f"median {np.median(x):.3g}, 95 % {np.percentile(x, 95):.3g}"
                    if x else "-")

        print(f"  parity with the configured estimator and noise, {name}: {n} sets, "
              f"completion agrees on {same}; |d overshoot| [pp] {q(d_ov)}; "
              f"|d settling| [s] {q(d_st)}; |d final force| [N] {q(d_ff)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=10_000)
    ap.add_argument("--single", type=int, default=30, help="sim.simulate runs to time")
    ap.add_argument("--parity", type=int, default=0, help="gain sets per config to compare")
    args = ap.parse_args()
    cfg = load(ROOT / "config/balloon.yaml")
    gains = sample_gains(cfg, args.sets, np.random.default_rng(0))
    t0 = time.perf_counter()
    r = simulate_batch(cfg, gains[:, 0], gains[:, 1], gains[:, 2], cfg.environment.stiffness)
    vec = time.perf_counter() - t0
    done = int(r["completed"].sum())
    t0 = time.perf_counter()
    for lo in range(0, args.sets, 2048):
        g = gains[lo:lo + 2048]
        simulate_batch(cfg, g[:, 0], g[:, 1], g[:, 2], cfg.environment.stiffness)
    vec_chunked = time.perf_counter() - t0
    single = []
    no_retract = load(ROOT / "config/balloon.yaml", ["trial.retract=false"])
    for i in range(args.single):
        c2 = _with_gains(no_retract, *gains[i])
        t0 = time.perf_counter()
        simulate(c2)
        single.append(time.perf_counter() - t0)
    per_single = float(np.median(single))
    per_vec = vec / args.sets
    print(f"balloon 6 s trial at {cfg.trial.rate_hz:g} Hz, speedl plant, "
          f"{args.sets} gain sets ({done} ran the full hold)")
    print(f"  vectorised, one batch : {vec:7.2f} s  {args.sets / vec:9.0f} sets/s  "
          f"{per_vec * 1e3:7.3f} ms/set  [goal: {args.sets} sets < 30 s: "
          f"{'met' if vec < 30 else 'MISSED'}]")
    print(f"  vectorised, 2048/chunk: {vec_chunked:7.2f} s  {args.sets / vec_chunked:9.0f} sets/s")
    print(f"  sim.simulate (median of {args.single}, no retract): {per_single * 1e3:7.2f} ms/set "
          f"{1.0 / per_single:7.1f} sets/s")
    ratio = per_single / per_vec
    print(f"  speed-up per set: {ratio:7.0f}x  [goal >= 50x: {'met' if ratio >= 50 else 'MISSED'}]")
    if args.parity:
        parity(args.parity)
    for name in ("balloon", "aluminum_plate"):
        c = load(ROOT / f"config/{name}.yaml")
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            v = nonlinear_verdict(c)
            times.append(time.perf_counter() - t0)
        t = float(np.median(times))
        print(f"  check verdict, {name}: {t:5.2f} s (median of 3, {len(v.runs)} nonlinear runs) "
              f"[goal < 2 s: {'met' if t < 2.0 else 'MISSED'}]")


if __name__ == "__main__":
    main()

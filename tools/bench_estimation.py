"""Monte Carlo benchmark of the impedance estimators; writes docs/estimation-benchmark.md.

A self-contained 1-DOF impact simulation (M xdd = F_c - F_e, Kelvin-Voigt wall, a
critically damped force controller, RK4 at 10 us) is sampled at 100 Hz and 1 kHz with a
random sampling phase per run; force noise 0.05 and 0.5 N; regressors exact or realistic
(position noise 1e-5 m, velocity by a time-aligned central difference). For each estimator:
time after contact until k (b) stays within 1 % and 5 % (median over runs), CPU time per
update (p50, p99), beside the Cramer-Rao time (first sample at which 1.96 sqrt(CRLB) <=
1 % of the true value, from the realised exact regressors).

Usage: PYTHONPATH=src python tools/bench_estimation.py [--runs 30] [--seed 1] [--seeds 5]
       [--out PATH] [--date YYYY-MM-DD]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from provenance import git_state  # tools/provenance.py

from semiactive.config import load
from semiactive.core.pipeline import PHASE_CONTACT
from semiactive.estimation.estimators import (
    BatchLeastSquares,
    LbfgsEstimator,
    PaperLbfgsEstimator,
    RlsEstimator,
)
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate as simulate_trial

H = 1e-5  # integration step [s]
PRE = 0.05  # simulated approach before contact [s]
T_END = 2.0  # simulated time after contact [s]
KP = 1.0  # force-controller proportional gain (closed-loop stiffness (1 + KP) k)
SIGMA_X = 1e-5  # position noise of the realistic regressors [m]
NEVER = math.inf


@dataclass(frozen=True)
class Wall:
    name: str
    mass: float  # M [kg]
    k: float  # [N/m]
    b: float  # [N s/m]
    v0: float  # impact speed [m/s]
    f_d: float  # force set point [N]
    z0: tuple[float, float]  # estimator initial [k, b]


WALLS = (
    Wall("paper_sim", 1.0, 1e4, 20.0, 2.0, 10.0, (1000.0, 0.0)),
    Wall("balloon", 1.0, 500.0, 5.0, 0.03, 5.0, (50.0, 0.0)),
)


@dataclass
class Trajectory:
    x: list[float]
    v: list[float]
    b_c: float


def simulate(w: Wall) -> Trajectory:
    """Fine RK4 integration from PRE s before contact (at t = 0, x = 0) to T_END."""
    b_c = 2.0 * math.sqrt(w.mass * (1.0 + KP) * w.k) - (1.0 + KP) * w.b  # critical damping

    def acc(t: float, x: float, v: float) -> float:
        fe = max(0.0, w.k * x + w.b * v) if x > 0.0 else 0.0
        fc = w.f_d + KP * (w.f_d - fe) - b_c * v if t >= 0.0 else 0.0
        return (fc - fe) / w.mass

    n_pre = round(PRE / H)
    n = n_pre + round(T_END / H) + 2
    xs, vs = [0.0] * n, [0.0] * n
    x, v = -w.v0 * n_pre * H, w.v0
    for j in range(n):
        xs[j], vs[j] = x, v
        t = (j - n_pre) * H
        a1 = acc(t, x, v)
        a2 = acc(t + 0.5 * H, x + 0.5 * H * v, v + 0.5 * H * a1)
        a3 = acc(t + 0.5 * H, x + 0.5 * H * (v + 0.5 * H * a1), v + 0.5 * H * a2)
        a4 = acc(t + H, x + H * (v + 0.5 * H * a2), v + H * a3)
        x += H * (v + H * (a1 + a2 + a3) / 6.0)
        v += H * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
        if t < 0.0 <= t + H:  # land exactly on x = 0 at t = 0 (grid point)
            x = 0.0
    return Trajectory(xs, vs, b_c)


def sample(traj: Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x (cubic Hermite) and xdot (linear) at the given times [s after contact]."""
    u = (times + PRE) / H
    j = np.floor(u).astype(int)
    s = u - j
    x = np.asarray(traj.x)
    v = np.asarray(traj.v)
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    xt = h00 * x[j] + h10 * H * v[j] + h01 * x[j + 1] + h11 * H * v[j + 1]
    vt = (1 - s) * v[j] + s * v[j + 1]
    return xt, vt


def stay_time(values: np.ndarray, truth: float, tol: float, t: np.ndarray) -> float:
    """First time from which |values - truth| <= tol * truth for the rest of the run."""
    ok = np.abs(values - truth) <= tol * abs(truth)
    if not ok[-1]:
        return NEVER
    bad = np.nonzero(~ok)[0]
    return float(t[0] if bad.size == 0 else t[bad[-1] + 1])


def crlb_time(
    x: np.ndarray, v: np.ndarray, sigma: float, truth: float, which: int, t: np.ndarray
) -> float:
    """First time at which 1.96 sqrt(CRLB) <= 1 % of truth (exact regressors)."""
    sxx, sxv, svv = np.cumsum(x * x), np.cumsum(x * v), np.cumsum(v * v)
    det = sxx * svv - sxv * sxv
    num = svv if which == 0 else sxx
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.where(det > 1e-30 * sxx * svv, sigma**2 * num / det, np.inf)
    ok = 1.96 * np.sqrt(var) <= 0.01 * truth
    idx = np.nonzero(ok)[0]
    return float(t[idx[0]]) if idx.size else NEVER


def estimators(w: Wall, gate_xdot: float):
    return {
        "lbfgs w=0": lambda: LbfgsEstimator(w.z0, 0.1, 0.5, 1e-3, gate_xdot=gate_xdot),
        "lbfgs w=1 (scaled)": lambda: LbfgsEstimator(
            w.z0, 0.1, 0.5, 1e-3, window=1, gate_xdot=gate_xdot
        ),
        "paper Alg. 1": lambda: PaperLbfgsEstimator(w.z0, 0.1, 0.5, 1e-3),
        "paper Alg. 1, B carried": lambda: PaperLbfgsEstimator(
            w.z0, 0.1, 0.5, 1e-3, carry_memory=True
        ),
        "rls 0.995": lambda: RlsEstimator(w.z0, 0.995, gate_xdot=gate_xdot),
        "batch LS": BatchLeastSquares,
    }


def fmt_time(values: list[float]) -> str:
    arr = np.asarray(values)
    med = float(np.median(arr))
    reached = int(np.isfinite(arr).sum())
    cell = "never" if not math.isfinite(med) else f"{1e3 * med:.0f} ms"
    if reached < arr.size:
        cell += f" ({reached}/{arr.size})"
    return cell


def run(runs: int, seed: int) -> tuple[list[dict], dict[str, list[float]]]:
    rng = np.random.default_rng(seed)
    rows: list[dict] = []
    cpu_all: dict[str, list[float]] = {}
    for w in WALLS:
        traj = simulate(w)
        for fs in (100.0, 1000.0):
            ts = 1.0 / fs
            phases = rng.uniform(0.0, 1.0, runs)
            for sigma in (0.05, 0.5):
                for realistic in (False, True):
                    sigma_v = SIGMA_X * fs / math.sqrt(2.0)
                    gate = max(2e-3, 3.0 * sigma_v) if realistic else 2e-3
                    makers = estimators(w, gate)
                    res = {
                        name: {"k1": [], "k5": [], "b1": [], "b5": [], "cpu": []}
                        for name in [*makers, "CRLB"]
                    }
                    for r in range(runs):
                        n = int((T_END - ts) / ts - phases[r])
                        t_all = (np.arange(-1, n + 1) + phases[r]) * ts  # incl. one before
                        x_all, v_all = sample(traj, t_all)
                        t, x, v = t_all[1:-1], x_all[1:-1], v_all[1:-1]
                        force = np.maximum(w.k * x + w.b * v, 0.0)
                        f_meas = force + rng.normal(0.0, sigma, force.size)
                        if realistic:
                            xm = x_all + rng.normal(0.0, SIGMA_X, x_all.size)
                            x_reg = xm[1:-1]
                            v_reg = (xm[2:] - xm[:-2]) / (2.0 * ts)
                        else:
                            x_reg, v_reg = x, v
                        samples = list(
                            zip(x_reg.tolist(), v_reg.tolist(), f_meas.tolist(), strict=True)
                        )
                        c = res["CRLB"]
                        c["k1"].append(crlb_time(x, v, sigma, w.k, 0, t))
                        c["b1"].append(crlb_time(x, v, sigma, w.b, 1, t))
                        for name, make in makers.items():
                            est = make()
                            ks = np.empty(len(samples))
                            bs = np.empty(len(samples))
                            cpu = res[name]["cpu"]
                            clock = time.perf_counter_ns
                            for i, (xi, vi, fi) in enumerate(samples):
                                t0 = clock()
                                e = est.update(xi, vi, fi)
                                cpu.append(clock() - t0)
                                ks[i], bs[i] = e.k, e.b
                            d = res[name]
                            d["k1"].append(stay_time(ks, w.k, 0.01, t))
                            d["k5"].append(stay_time(ks, w.k, 0.05, t))
                            d["b1"].append(stay_time(bs, w.b, 0.01, t))
                            d["b5"].append(stay_time(bs, w.b, 0.05, t))
                    for name, d in res.items():
                        row = {
                            "wall": w.name,
                            "fs": fs,
                            "sigma": sigma,
                            "regressors": "realistic" if realistic else "exact",
                            "estimator": name,
                            **{m: d[m] for m in ("k1", "k5", "b1", "b5")},
                        }
                        if d["cpu"]:
                            cpu_us = np.asarray(d["cpu"]) / 1e3
                            row["p50"] = float(np.percentile(cpu_us, 50))
                            row["p99"] = float(np.percentile(cpu_us, 99))
                            cpu_all.setdefault(name, []).extend(cpu_us.tolist())
                        rows.append(row)
    return rows, cpu_all


def table(rows: list[dict]) -> list[str]:
    head = (
        "| wall | rate | sigma_F | regressors | estimator | k 1 % | k 5 % | b 1 % | b 5 % "
        "| p50 us | p99 us |"
    )
    out = [head, "|" + "---|" * 11]
    for r in rows:
        cells = [r["wall"], f"{r['fs']:.0f} Hz", f"{r['sigma']} N", r["regressors"], r["estimator"]]
        for m in ("k1", "k5", "b1", "b5"):
            cells.append(fmt_time(r[m]) if r[m] else "")
        cells += [f"{r['p50']:.1f}" if "p50" in r else "", f"{r['p99']:.1f}" if "p99" in r else ""]
        out.append("| " + " | ".join(cells) + " |")
    return out


def goals(rows: list[dict], cpu_all: dict[str, list[float]]) -> list[str]:
    out = []
    by = {(r["wall"], r["fs"], r["sigma"], r["regressors"], r["estimator"]): r for r in rows}
    ok_all = True
    for (wall, fs, sigma, reg, name), r in by.items():
        if name != "lbfgs w=0" or reg != "exact":
            continue
        c = by[(wall, fs, sigma, reg, "CRLB")]
        t_l = float(np.median(r["k1"]))
        t_c = float(np.median(c["k1"]))
        if not math.isfinite(t_c):
            verdict = "n/a (CRLB time beyond the run)" + ("" if math.isfinite(t_l) else "")
        else:
            passed = t_l <= 1.5 * t_c
            ok_all &= passed
            verdict = f"{'PASS' if passed else 'FAIL'} (ratio {t_l / t_c:.2f})"
        out.append(
            f"- {wall}, {fs:.0f} Hz, sigma_F {sigma} N: lbfgs w=0 k 1 % at "
            f"{fmt_time(r['k1'])} vs CRLB {fmt_time(c['k1'])}: {verdict}"
        )
    cpu = np.asarray(cpu_all["lbfgs w=0"])
    p50, p99 = np.percentile(cpu, 50), np.percentile(cpu, 99)
    cpu_ok = p50 <= 30.0 and p99 <= 100.0
    out.append(
        f"- lbfgs w=0 update CPU over all {cpu.size} updates: p50 {p50:.1f} us, "
        f"p99 {p99:.1f} us (goal <= 30 / 100 us): {'PASS' if cpu_ok else 'FAIL'}"
    )
    out.insert(
        0,
        f"Overall: k-time goal {'PASS' if ok_all else 'FAIL'}, "
        f"CPU goal {'PASS' if cpu_ok else 'FAIL'}.",
    )
    for name, vals in cpu_all.items():
        a = np.asarray(vals)
        out.append(
            f"- {name}: all updates p50 {np.percentile(a, 50):.1f} us, "
            f"p99 {np.percentile(a, 99):.1f} us"
        )
    return out


EARLY = 0.3  # [s] after first contact: the window of the b_v column
CLOSED_LOOP = (("balloon", "config/balloon.yaml"), ("plate", "config/aluminum_plate.yaml"),
               ("paper_sim", "config/paper_sim.yaml"))
#: variant paper is a one-sample cost without the surface offset: the config rules ask for
#: ``learning.offset: false`` with it; "windowed, no offset" is the windowed cost on the same
#: model (k, b only), "windowed (default)" the shipped one (k, b and the offset c).
VARIANTS = (
    ("windowed (default)", ["learning.variant=windowed"]),
    ("windowed, no offset", ["learning.variant=windowed", "learning.offset=false"]),
    ("paper", ["learning.variant=paper", "learning.offset=false"]),
    ("paper, epsilon 1e-3", ["learning.variant=paper", "learning.offset=false",
                             "learning.epsilon=0.001"]),
    ("rls", ["learning.method=rls"]),
    ("known k (reference)", ["learning.method=known"]),
)


def closed_loop(seeds: int) -> list[dict]:
    """Both variants through ``semiactive.worlds.sim.simulate`` on the shipped configs."""
    rows = []
    for wall, path in CLOSED_LOOP:
        base_epsilon = load(path).learning.epsilon
        for label, overrides in VARIANTS:
            cfg = load(path, overrides)
            if "learning.epsilon=0.001" in overrides and base_epsilon == 1e-3:
                continue  # the config's own epsilon: the row above
            fd = cfg.controller.force_setpoint
            r: dict = {"wall": wall, "variant": label, "epsilon": cfg.learning.epsilon,
                       "t5": [], "kerr": [], "b": [], "os": [], "settle": [], "losses": 0,
                       "bv_early": [], "bv_peak": [], "final_f": [], "fd": fd,
                       "stops": []}
            for seed in range(seeds):
                res = simulate_trial(cfg, seed=seed)
                cols = res.columns()
                m = trial_metrics(cols, fd)
                hold = cols["phase"] == PHASE_CONTACT
                t = cols["timestamp"][hold]
                k = cols["k_hat"][hold]
                k_true = res.truth["stiffness"]
                r["t5"].append(stay_time(k, k_true, 0.05, t - t[0]))
                r["kerr"].append(abs(k[-1] - k_true) / k_true * 100.0)
                r["b"].append(float(cols["b_hat"][hold][-1]))
                early = (t - t[0]) < EARLY
                r["bv_early"].append(float(np.mean(cols["b_v"][hold][early])))
                r["bv_peak"].append(float(np.max(cols["b_v"][hold])))
                r["os"].append(m["overshoot_pct"])
                r["final_f"].append(m["final_force_N"])
                st = m["settling_time_s"]
                r["settle"].append(NEVER if st is None else st)
                r["losses"] += m["contact_losses"]
                r["stops"].append(res.stop_reason)
            r["truth"] = (k_true, cfg.environment.damping)
            rows.append(r)
    return rows


def closed_loop_table(rows: list[dict]) -> list[str]:
    out = ["| wall | variant | epsilon | k within 5 % from | final k error | final b_hat "
           f"| mean b_v, first {EARLY:g} s (largest) | overshoot | settling | final F "
           "| contact losses |",
           "|" + "---|" * 11]
    for r in rows:
        os_ = np.asarray(r["os"])
        settle = np.asarray(r["settle"])
        reached = int(np.isfinite(settle).sum())
        med_settle = float(np.median(settle))
        settle_cell = "never" if not math.isfinite(med_settle) else f"{med_settle:.2f} s"
        if reached < settle.size:
            settle_cell += f" ({reached}/{settle.size})"
        b_cell = "not estimated" if r["variant"].startswith("known") else \
            f"{np.median(r['b']):.3g} N s/m"
        out.append(
            f"| {r['wall']} | {r['variant']} | {r['epsilon']:g} | {fmt_time(r['t5'])} "
            f"| {np.median(r['kerr']):.2g} % | {b_cell} "
            f"| {np.median(r['bv_early']):.0f} N s/m ({np.max(r['bv_peak']):.0f}) "
            f"| {np.median(os_):.1f} % ({os_.min():.1f}-{os_.max():.1f}) | {settle_cell} "
            f"| {np.median(r['final_f']):.3g} N (F_d {r['fd']:g}) | {r['losses']} |")
    return out


def provenance(argv: list[str], date: str) -> list[str]:
    """How the doc was made: command, date and the commit of the code and configs run."""
    commit, dirty = git_state()
    state = " with uncommitted changes to src/, config/ or tools/" if dirty else ""
    cmd = " ".join(["PYTHONPATH=src python tools/bench_estimation.py", *argv])
    return [f"Generated by `tools/bench_estimation.py` (do not edit by hand; rerun it) on "
            f"{date}, at commit {commit}{state}:", "", f"    {cmd}", ""]


def write_doc(path: Path, rows, cpu_all, runs, seed, elapsed, loop_rows=(), seeds=0,
              header: list[str] = ()) -> str:
    lines = [
        "# Estimation benchmark",
        "",
        *header,
        f"{runs} Monte Carlo runs per scenario, seed {seed}, {elapsed:.0f} s, "
        f"Python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.1f} at the end (CPU times rise with other load).",
        "",
        "## Set-up",
        "- Plant: M xdd = F_c - F_e, Kelvin-Voigt wall F_e = max(0, k x + b xdot) for x > 0,",
        f"  RK4 at {H * 1e6:.0f} us; approach at v0 with F_c = 0, contact at t = 0; in contact",
        f"  F_c = F_d + {KP:g} (F_d - F_e) - b_c xdot with b_c giving a critically damped loop.",
        "- paper_sim: M = 1 kg, k = 1e4 N/m, b = 20 N s/m, v0 = 2 m/s, F_d = 10 N, z0 = [1000, 0].",
        "- balloon: M = 1 kg, k = 500 N/m, b = 5 N s/m, v0 = 0.03 m/s, F_d = 5 N, z0 = [50, 0].",
        f"- {T_END:g} s after contact; sampling phase uniform per run; force noise sigma_F.",
        "- exact regressors: true x, xdot at the force sample time. realistic: x + N(0, "
        f"{SIGMA_X:g} m), xdot = (x[i+1] - x[i-1]) / (2 Ts) paired with F[i] (time-aligned, one",
        "  sample late); gate_xdot = max(2e-3, 3 sigma_v) with sigma_v = 0.71 sigma_x f_s.",
        "- Estimators: `LbfgsEstimator(z0, 0.1, 0.5, 1e-3)` (the paper's delta1, delta2 and",
        "  simulation epsilon; scaled gradient) with window 0 (all contact samples) and",
        "  window 1 (a single-sample cost in scaled variables); `PaperLbfgsEstimator(z0, 0.1,",
        "  0.5, 1e-3)` (Algorithm 1 as written: one-sample cost, raw z, B0 = I per sample,",
        "  weak Wolfe, raw-gradient epsilon), also with B carried from sample to sample;",
        "  `RlsEstimator(z0, 0.995)`; `BatchLeastSquares()`.",
        "- k 1 % etc.: median over runs of the time after contact from which the estimate stays",
        "  within 1 % (5 %) of the truth until the end; `never` if the median run never does;",
        "  (n/N) counts the runs that did. CRLB row: first sample with 1.96 sqrt(CRLB) <= 1 % of",
        "  the true value, from the realised exact regressors and sigma_F (what an efficient",
        "  unbiased estimator reaches with 95 % probability). CPU: time.perf_counter_ns around",
        "  each `update`, p50 / p99 over all updates of the scenario.",
        "",
        "## Goals",
        *goals(rows, cpu_all),
        "",
        "## Results",
        *table(rows),
        "",
        "## Reading the table",
        "- The CRLB row is a 95 % criterion, the estimator cells are medians: an efficient",
        "  estimator's median can come before the CRLB time (goal ratios below 1).",
        "- A time close to the end of the run (e.g. > 1.9 s) means the estimate wanders in and",
        "  out of the band until the end: in effect, not converged.",
        "- lbfgs w=0 and batch LS agree almost everywhere: the warm-started L-BFGS on the",
        "  all-samples cost tracks the least-squares solution; RLS differs by its prior and",
        "  forgetting.",
        "- The information about b comes from the impact transient only; once xdot ~ 0 it",
        "  stops growing, so at 0.5 N (and on the slow balloon at any noise) b is not",
        "  identifiable to 1 % by any estimator: compare with the CRLB row.",
        "- paper Alg. 1 (and window=1) minimise one residual per sample: the minimiser is a",
        "  line; each sample moves z onto its own line. In raw units the step is dominated by",
        "  the larger regressor (xdot during the impact), so b soaks up the transient and k",
        "  converges only once xdot ~ 0, to (F - b xdot) / x of the last samples.",
        "- window=1 minimises one residual per sample: its minimiser is a line, b is not",
        "  identified and k follows (F - b xdot) / x of each sample, i.e. the noise of one",
        "  sample.",
        "- realistic regressors add errors-in-variables bias: the central difference spans",
        "  2 Ts, which is long against the paper_sim transient at 100 Hz.",
        "",
        *closed_loop_doc(loop_rows, seeds),
    ]
    text = "\n".join(lines)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def closed_loop_doc(rows, seeds: int) -> list[str]:
    if not rows:
        return []
    truth = ", ".join(f"{r['wall']} k = {r['truth'][0]:g} N/m, b = {r['truth'][1]:g} N s/m"
                      for r in rows if r["variant"] == VARIANTS[0][0])
    return [
        "## Closed loop: `learning.variant` windowed against paper",
        f"`semiactive.worlds.sim.simulate` of `config/balloon.yaml`, "
        f"`config/aluminum_plate.yaml` (speedL plant, sensor noise, loop delays as shipped) "
        f"and `config/paper_sim.yaml` (the paper's simulation of section 5.1, whose Fig. 6 "
        f"reports k and b converging to 1e4 N/m and 20 N s/m at 1.03 s), "
        f"{seeds} seeds each (0..{seeds - 1}); truth {truth}. epsilon is the config's (the "
        "paper's: 0.1 balloon, 1 plate, 1e-3 paper_sim) unless stated; for windowed it bounds "
        "the scaled gradient [N], for paper the raw gradient. `k within 5 % from`: median "
        "time after first contact from which k_hat stays within 5 % of the truth (n/N: runs "
        "that did). Final errors, overshoot and settling (+/-5 % band, "
        "`semiactive.trial.metrics.trial_metrics`): median over seeds, overshoot with its "
        "range; final F: mean over the last 0.5 s of the hold; contact losses summed. "
        "`windowed (default)` is the shipped estimator, which fits k, b and a surface offset "
        "c (`learning.offset: true`); `paper` and `windowed, no offset` fit k and b only "
        "(variant paper requires `learning.offset: false`); `rls` is `learning.method: rls` "
        "with the config's other learning settings. `known k` feeds the true k into x_fd "
        "(reference).",
        "",
        *closed_loop_table(rows),
        "",
        "Reading it (the figures quoted are this run's, taken from the rows above):",
        *closed_loop_reading(rows),
        "",
    ]


def _row(rows, wall: str, variant: str) -> dict:
    return next(r for r in rows if r["wall"] == wall and r["variant"] == variant)


def _med(r: dict, key: str) -> float:
    return float(np.median(np.asarray(r[key], dtype=float)))


def _settle(r: dict) -> str:
    st = np.asarray(r["settle"])
    med = float(np.median(st))
    return "never" if not math.isfinite(med) else f"{med:.2f} s"


def _reached(r: dict) -> str:
    t5 = np.asarray(r["t5"])
    return f"{int(np.isfinite(t5).sum())}/{t5.size}"


def closed_loop_reading(rows) -> list[str]:
    """The reading of the closed-loop table, with its figures taken from the rows."""
    out: list[str] = []
    walls = {r["wall"] for r in rows}
    if "balloon" in walls:
        bw, bp = _row(rows, "balloon", "windowed (default)"), _row(rows, "balloon", "paper")
        bk = _row(rows, "balloon", "known k (reference)")
        out.append(
            "- paper with the paper's epsilon stops learning as soon as the raw gradient "
            "2 |phi| |r| falls below epsilon: at x = 2 cm with xdot ~ 0 and epsilon 0.1 that "
            "is any residual below 0.1 / (2 x 0.02) = 2.5 N, so k stops short of the truth "
            f"(balloon: final k error {_med(bp, 'kerr'):.2g} %, within 5 % at the end in "
            f"{_reached(bp)} runs) and b_hat keeps whatever the impact put into it "
            f"({_med(bp, 'b'):.3g} N s/m against b = {bp['truth'][1]:g}): a one-sample cost "
            "cannot separate k from b, so b_hat is not an estimate of b in any paper row.")
        bv_lo = min(_med(r, "bv_early") for r in rows if r["wall"] == "balloon")
        os_all = [_med(r, "os") for r in rows if r["wall"] == "balloon"]
        st_all = [_med(r, "settle") for r in rows if r["wall"] == "balloon"]
        out.append(
            "- The force response depends on the estimate only through x_fd, and b_v = "
            "lambda |x - x_fd| only through the distance to x_fd. With the shipped balloon "
            "gains (lambda 9e5, bv_max 300) b_v is at or near bv_max through the transient "
            f"whatever x_fd is (mean over the first {EARLY:g} s at least {bv_lo:.0f} N s/m in "
            "every row), so the variants' force responses hardly differ: overshoot "
            f"{min(os_all):.1f} to {max(os_all):.1f} %, settling {min(st_all):.2f} to "
            f"{max(st_all):.2f} s (known k: {_med(bk, 'os'):.1f} %, {_settle(bk)}; windowed: "
            f"{_med(bw, 'os'):.1f} %, {_settle(bw)}; paper: {_med(bp, 'os'):.1f} %, "
            f"{_settle(bp)}). The paper variant's worse k_hat does not cost force response "
            "here.")
    if "plate" in walls:
        pw, pn = _row(rows, "plate", "windowed (default)"), _row(rows, "plate",
                                                                  "windowed, no offset")
        pp, pe = _row(rows, "plate", "paper"), _row(rows, "plate", "paper, epsilon 1e-3")
        pr, pk = _row(rows, "plate", "rls"), _row(rows, "plate", "known k (reference)")
        out.append(
            "- On the plate (lambda 7e5, bv_max unbounded) the prior matters: until an "
            "estimate is used, x_fd = F_d / z0[0] = 50 / 50 = 1 m, b_v = lambda |x - x_fd| "
            f"is ~{_med(pw, 'bv_early'):.0f} N s/m and the tool creeps. The windowed variant "
            "uses the prior until its estimate is trusted: with the offset fit (default) "
            f"that takes {fmt_time(pw['t5'])} (k within 5 % from), without it "
            f"{fmt_time(pn['t5'])}, RLS {fmt_time(pr['t5'])}; settling "
            f"follows: {_settle(pw)}, {_settle(pn)} and {_settle(pr)} against "
            f"{_settle(pk)} with the true k. So the shipped plate's settling time is the "
            "estimator's trust delay more than the gains'.")
        out.append(
            "- The paper variant with the plate's epsilon 1 never leaves the prior "
            f"(final k error {_med(pp, 'kerr'):.2g} %, b_hat {_med(pp, 'b'):.3g} N s/m): at "
            "first contact x is a fraction of a millimetre and the creeping tool gives "
            "xdot ~ 0, so the raw gradient 2 |phi| |r| is below 1 from the first sample and "
            "Algorithm 1 stops at once. x_fd stays at 1 m, b_v at its creep value, and "
            f"the force is {_med(pp, 'final_f'):.3g} N of {pp['fd']:g} N at the end of the "
            f"hold (overshoot {_med(pp, 'os'):.1f} %, settling {_settle(pp)}). With "
            f"epsilon 1e-3 it learns (final k error {_med(pe, 'kerr'):.2g} %, b_hat "
            f"{_med(pe, 'b'):.3g} N s/m) and settles in {_settle(pe)}, but k_hat wanders in "
            "and out of the 5 % band until late in the hold (k within 5 % from "
            f"{fmt_time(pe['t5'])}).")
    if "paper_sim" in walls:
        sw, sn = _row(rows, "paper_sim", "windowed (default)"), _row(rows, "paper_sim",
                                                                     "windowed, no offset")
        sp = _row(rows, "paper_sim", "paper")
        out.append(
            "- paper_sim is the paper's own test of Algorithm 1 (z0 = [1000, 0], epsilon "
            "1e-3; Fig. 6: k and b exact by 1.03 s). The literal algorithm ends "
            f"{_med(sp, 'kerr'):.2g} % off in k with b_hat {_med(sp, 'b'):.3g} N s/m: its "
            "epsilon on the raw gradient at x ~ 1 mm accepts residuals up to ~0.5 N, and b is "
            "not identifiable from one-sample costs. The windowed variant without offset "
            f"recovers both (k error {_med(sn, 'kerr'):.2g} %, b_hat {_med(sn, 'b'):.3g} "
            "N s/m); with the offset fit (default) the median is "
            f"{_med(sw, 'kerr'):.2g} % but k ends within 5 % in {_reached(sw)} runs (worst "
            f"final k error {max(sw['kerr']):.2g} %: k and the surface offset c are fitted "
            "together from a 1 s hold at one depth). The "
            "force response is the same in every paper_sim row: the ~312 % overshoot is the "
            "b_e v impact peak, which no controller here influences "
            "(docs/paper-reproduction.md).")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=5, help="closed-loop seeds per config/variant")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parent.parent / "docs" / "estimation-benchmark.md",
    )
    ap.add_argument("--date", default=time.strftime("%Y-%m-%d", time.gmtime()),
                    help="date written into the doc (default: today, UTC)")
    args = ap.parse_args(argv)
    header = provenance(sys.argv[1:] if argv is None else list(argv), args.date)
    t0 = time.perf_counter()
    loop_rows = closed_loop(args.seeds)
    print("\n".join(closed_loop_table(loop_rows)))
    rows, cpu_all = run(args.runs, args.seed)
    elapsed = time.perf_counter() - t0
    print("\n".join(table(rows)))
    print()
    print("\n".join(goals(rows, cpu_all)))
    write_doc(args.out, rows, cpu_all, args.runs, args.seed, elapsed, loop_rows, args.seeds,
              header)
    print(f"\nwrote {args.out} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

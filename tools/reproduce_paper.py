"""Reproduce the paper's section 5 in simulation; figures and docs/paper-reproduction.md.

    python tools/reproduce_paper.py [--out DIR]

Section 5.1 on the force-driven mass (b_f = 1, b_f = 900, semi-active with L-BFGS learning)
and both UR10 experiments on the speedL plant, with the paper's gains. Prints and writes a
markdown table of our metrics beside what the paper states, the table that chose the
default ``controller.integrator`` (:func:`integrator_table`: both UR10 experiments, each
controller with each integrator, nominal and with more delay or another stiffness, over
several seeds) and a bv_max sweep of the paper's plate gains (:func:`bv_sweep`).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import textwrap
import time
from pathlib import Path

from provenance import git_state  # tools/provenance.py

from semiactive.config import load
from semiactive.reporting.plots import plot_trial
from semiactive.trial.console import Progress
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    ("Fig. 4", "paper_sim", ["controller.lambda=0", "controller.bf=1"],
     "bounces (contact lost at ~1.03 s), large peak force, slight oscillation"),
    ("Fig. 5", "paper_sim", ["controller.lambda=0", "controller.bf=900"],
     "no bounce, peak ~40 N, converges in ~1.2 s"),
    ("Fig. 8", "paper_sim", [], "peak <= 40 N, fast convergence; k -> 1e4, b -> 20 by 1.03 s"),
    ("Fig. 10a", "balloon_fixed", ["controller.lambda=0", "controller.bf=50"],
     "not converged within the observation time"),
    ("Fig. 10b", "balloon_fixed", ["controller.lambda=0", "controller.bf=500"], "converges"),
    ("Fig. 10c", "balloon_fixed", ["controller.lambda=2e4", "controller.bf=50",
                                   "controller.bv_max=.inf"],
     "converges earlier than b_f = 500"),
    ("shipped", "balloon", [], "(our scheduled law over 250..4000 N/m, not the paper's)"),
    ("Fig. 13a", "aluminum_plate_fixed", ["controller.lambda=0", "controller.bf=1800",
                                          "controller.bv_max=.inf"],
     "same overshoot as semi-active"),
    ("Fig. 13b", "aluminum_plate_fixed", ["controller.lambda=5e5", "controller.bf=400",
                                          "controller.bv_max=1500"],
     "same overshoot, faster convergence"),
    ("shipped", "aluminum_plate", [],
     "(our scheduled law over 2500..40000 N/m, not the paper's)"),
]


#: integrator table: experiment -> (config, small b_f, large b_f, the paper's semi-active
#: lambda, b_f, bv_max)
EXPERIMENTS = {"balloon": ("balloon_fixed", 50.0, 500.0, (2e4, 50.0, ".inf")),
               "plate": ("aluminum_plate_fixed", 400.0, 1800.0, (5e5, 400.0, 1500.0))}
INTEGRATORS = ("explicit", "semi-implicit")
SEEDS = (1, 2, 3, 4)


def variants(cfg) -> list[tuple[str, list[str]]]:
    """Nominal, one and two extra periods of command transport delay, half and double the
    environment stiffness (with ``safety.max_penetration`` at least 3 F_d / k_e, so that a
    softer wall is not a workspace stop)."""
    T = 1.0 / cfg.trial.rate_hz
    d0, k0 = cfg.robot.transport_delay, cfg.environment.stiffness
    pen = cfg.safety.max_penetration
    fd = cfg.controller.force_setpoint
    return [("nominal", []),
            ("delay +1 period", [f"robot.transport_delay={d0 + T}"]),
            ("delay +2 periods", [f"robot.transport_delay={d0 + 2 * T}"]),
            ("k_e x0.5", [f"environment.stiffness={0.5 * k0}",
                          f"safety.max_penetration={max(pen, 3 * fd / (0.5 * k0))}"]),
            ("k_e x2", [f"environment.stiffness={2.0 * k0}"])]


def integrator_cell(name: str, over: list[str]) -> str:
    """Median overshoot [%] / median settling [s] over SEEDS of the runs that settled, and
    how many did not (not settled in the hold, or stopped by the supervisor)."""
    os_, ts_, unsettled, stops = [], [], 0, {}
    for seed in SEEDS:
        cfg = load(ROOT / f"config/{name}.yaml", over)
        res = simulate(cfg, seed=seed)
        m = trial_metrics(res.columns(), cfg.controller.force_setpoint)
        if res.stop_reason != "completed":
            stops[res.stop_reason] = stops.get(res.stop_reason, 0) + 1
        elif m["settling_time_s"] is None:
            unsettled += 1
        else:
            os_.append(m["overshoot_pct"])
            ts_.append(m["settling_time_s"])
    notes = ([f"{unsettled} not settled"] if unsettled else []) + \
        [f"{n} stopped: {r}" for r, n in sorted(stops.items())]
    if not os_:
        return f"none of {len(SEEDS)} settled ({', '.join(notes)})"
    tail = f" ({', '.join(notes)})" if notes else ""
    return f"{statistics.median(os_):.3g} / {statistics.median(ts_):.2f}{tail}"


def integrator_table(progress=None) -> str:
    """Markdown: per experiment, variant and controller, each integrator's cell."""
    rows = ["| experiment | variant | controller | " + " | ".join(INTEGRATORS) + " |",
            "|---|---|---|" + "---|" * len(INTEGRATORS)]
    done = 0
    for exp, (name, small, large, (lam, bf, bv)) in EXPERIMENTS.items():
        base = load(ROOT / f"config/{name}.yaml")
        controllers = [(f"b_f = {small:g}", ["controller.lambda=0", f"controller.bf={small}"]),
                       (f"b_f = {large:g}", ["controller.lambda=0", f"controller.bf={large}"]),
                       (f"paper's semi-active (b_f = {bf:g}, lambda = {lam:g}, bv_max = {bv})",
                        [f"controller.lambda={lam}", f"controller.bf={bf}",
                         f"controller.bv_max={bv}"]),
                       (f"shipped semi-active (b_f = {base.controller.bf:g}, lambda = "
                        f"{base.controller.lam:g}, bv_max = {base.controller.bv_max:g})", [])]
        for vname, vover in variants(base):
            for cname, cover in controllers:
                cells = []
                for integ in INTEGRATORS:
                    if progress is not None:
                        progress.update(done, f"{exp} {vname} {cname[:12]} {integ}", force=True)
                    cells.append(integrator_cell(name, vover + cover
                                                 + [f"controller.integrator={integ}"]))
                    done += 1
                rows.append(f"| {exp} | {vname} | {cname} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


#: bv_max sweep: the paper's plate semi-active gains (lambda, b_f) with the semi-implicit step
BV_SWEEP = (1000.0, 1500.0, 2500.0, 4000.0, 8000.0, float("inf"))
BV_SWEEP_GAINS = (5e5, 400.0)


def _bv(v: float) -> str:
    return ".inf" if v == float("inf") else f"{v:g}"


def bv_runs(over: list[str]) -> tuple[list[float], list[float], int]:
    """Overshoot and settling of the runs of SEEDS that settled, and how many did."""
    os_, ts_ = [], []
    for seed in SEEDS:
        cfg = load(ROOT / "config/aluminum_plate_fixed.yaml", over)
        res = simulate(cfg, seed=seed)
        m = trial_metrics(res.columns(), cfg.controller.force_setpoint)
        if res.stop_reason == "completed" and m["settling_time_s"] is not None:
            os_.append(m["overshoot_pct"])
            ts_.append(m["settling_time_s"])
    return os_, ts_, len(os_)


def bv_sweep(progress=None) -> list[dict]:
    """Plate, the paper's semi-active lambda and b_f, semi-implicit step: each bv_max in
    BV_SWEEP, nominal and with one more period of command transport delay, over SEEDS."""
    base = load(ROOT / "config/aluminum_plate_fixed.yaml")
    delay = base.robot.transport_delay + 1.0 / base.trial.rate_hz
    lam, bf = BV_SWEEP_GAINS
    out = []
    for i, bv in enumerate(BV_SWEEP):
        if progress is not None:
            progress.update(i, f"bv_max {_bv(bv)}", force=True)
        over = [f"controller.lambda={lam}", f"controller.bf={bf}",
                f"controller.bv_max={_bv(bv)}", "controller.integrator=semi-implicit"]
        os_, ts_, n = bv_runs(over)
        _, _, n_delay = bv_runs(over + [f"robot.transport_delay={delay}"])
        out.append({"bv_max": bv, "os": os_, "ts": ts_, "settled": n,
                    "settled_delay": n_delay})
    return out


def bv_sweep_table(rows: list[dict]) -> str:
    lines = ["| bv_max [N s/m] | median overshoot [%] | median settling [s] | settled "
             "(nominal) | settled (delay +1 period) |", "|---|---|---|---|---|"]
    for r in rows:
        med_os = f"{statistics.median(r['os']):.3g}" if r["os"] else "-"
        med_ts = f"{statistics.median(r['ts']):.2f}" if r["ts"] else "-"
        lines.append(f"| {_bv(r['bv_max']).lstrip('.')} | {med_os} | {med_ts} "
                     f"| {r['settled']} of {len(SEEDS)} | {r['settled_delay']} of {len(SEEDS)} |")
    return "\n".join(lines)


def bv_sweep_summary(rows: list[dict]) -> str:
    """One sentence of the sweep's figures, for the notes."""
    cells = []
    for r in rows:
        os_ = f"{statistics.median(r['os']):.2g} %" if r["os"] else "-"
        ts_ = f"{statistics.median(r['ts']):.2f} s" if r["ts"] else "-"
        cells.append(f"{_bv(r['bv_max']).lstrip('.')}: {os_} / {ts_}")
    delay = ", ".join(str(r["settled_delay"]) for r in rows[:-1])
    text = (f"median overshoot / settling over seeds 1-{len(SEEDS)} of "
            + ", ".join(cells) + f", and with one more period of delay {delay} and "
            f"{rows[-1]['settled_delay']} of the {len(SEEDS)} runs settled")
    return textwrap.fill(text, width=92, initial_indent="  ", subsequent_indent="  ")


def fmt(v):
    return "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--date", default=time.strftime("%Y-%m-%d", time.gmtime()),
                    help="date written into the doc (default: today, UTC)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = ["| figure | config | overrides | paper says | peak F [N] | overshoot [%] | "
            "settling [s] | contact losses | final F [N] | k_hat [N/m] |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    n_integ = sum(len(variants(load(ROOT / f"config/{n}.yaml"))) * 4 * len(INTEGRATORS)
                  for n, *_ in EXPERIMENTS.values())
    progress = Progress(len(CASES) + n_integ + len(BV_SWEEP), label="reproduce")
    done = 0
    try:
        for fig, name, over, paper in CASES:
            progress.update(done, f"{fig} {name}", force=True)
            cfg = load(ROOT / f"config/{name}.yaml", over)
            res = simulate(cfg)
            cols = res.columns()
            m = trial_metrics(cols, cfg.controller.force_setpoint)
            png = out / f"{fig.replace('. ', '').replace(' ', '_').lower()}_{name}.png"
            plot_trial(cols, cfg.controller.force_setpoint, png, title=f"{fig}: {name} {over}")
            rows.append(f"| {fig} | {name} | {' '.join(over) or '(as shipped)'} | {paper} | "
                        f"{fmt(m['peak_force_N'])} | {fmt(m['overshoot_pct'])} | "
                        f"{fmt(m['settling_time_s'])} | {m['contact_losses']} | "
                        f"{fmt(m['final_force_N'])} | {fmt(m['k_e_estimate'])} |")
            done += 1
        integ = integrator_table(_Offset(progress, done))
        sweep = bv_sweep(_Offset(progress, done + n_integ))
        progress.close()
    except KeyboardInterrupt:
        progress.close(f"interrupted after {done} of {len(CASES)}")
        print("\n".join(rows))
        print("interrupted: docs/paper-reproduction.md left unchanged", file=sys.stderr)
        sys.exit(130)
    table = "\n".join(rows)
    print(table)
    doc = ROOT / "docs" / "paper-reproduction.md"
    print(integ)
    sweep_md = bv_sweep_table(sweep)
    print(sweep_md)
    doc.write_text(HEADER.replace("{provenance}", provenance(args.date)) + table + "\n"
                   + INTEGRATOR_HEADER + integ + "\n"
                   + SWEEP_HEADER + sweep_md + "\n"
                   + NOTES.replace("{bv_sweep}", bv_sweep_summary(sweep)))
    print(f"wrote {doc}")


def provenance(date: str) -> str:
    """'DATE, commit C' (with a note if src/, config/ or tools/ differ from it)."""
    commit, dirty = git_state(ROOT)
    return f"{date}, commit {commit}" + (" with uncommitted changes" if dirty else "")


class _Offset:
    """Progress for a later stage: adds the work already done."""

    def __init__(self, progress, offset: int) -> None:
        self.progress, self.offset = progress, offset

    def update(self, done, note="", force=False):
        self.progress.update(self.offset + done, note, force)


HEADER = """# Reproducing Wang et al. 2020, section 5, in simulation

Generated by `PYTHONPATH=src python tools/reproduce_paper.py` (figures in `docs/figures/`),
{provenance}. Metrics as in `summary.json`: peak and overshoot over the contact phase,
settling = last exit from the +/-5 % band after first contact.

"""

INTEGRATOR_HEADER = """
## The admittance integrator (`controller.integrator`)

Each cell: median overshoot [%] / median settling [s] over seeds 1-4 (sensor and robot-tick
phase, noise), `simulate` on the speedL plant, L-BFGS learning as configured. `explicit` caps
b_v at M/T - b_f (`control.bv_limit`, reported by `semiactive check`); `semi-implicit` uses
`bv_max` as configured. Delay: extra periods of command transport (`robot.transport_delay`);
k_e: the environment's stiffness (the controller still starts from `learning.z0`; the
penetration limit is widened to 3 F_d / k_e where it would otherwise end the trial). "not
settled": outside the +/-5 % band at the end of the hold.

"""

SWEEP_HEADER = """
## bv_max on the plate (the paper's semi-active gains)

`config/aluminum_plate.yaml` with the paper's lambda = 5e5 and b_f = 400, the semi-implicit
step and each bv_max; seeds 1-4. Medians over the runs that settled (+/-5 % band) and did
not stop; the last column repeats the runs with one more period of command transport delay
and counts how many settled.

"""

NOTES = """
## Where we differ, and why

* **Section 5.1 does not bounce here.** With the stated parameters (M = 1, k_e = 1e4,
  b_e = 20, kp2 = 100, contact at 2 m/s) the force loop is extremely stiff: at impact the
  environment's damping alone gives b_e v = 40 N, F_c = F_d + kp2 (F_d - F) swings to
  -3000 N and the mass stops within a millisecond, without leaving the surface. The peak of
  ~41 N in every 5.1 case is that b_e v term, identical for all three controllers, and is not
  an overshoot the controller can influence. What does make it bounce is sampling: at a 1 kHz
  controller the b_f = 1 loop lost contact 24 times in our run, and at 1 kHz b_f = 900 is
  unstable outright (T (b_f + kp2 b_e) / M = 2.9 > 2). We run 5.1 at 10 kHz to stay close to
  the paper's (continuous-time) figures; `semiactive check config/paper_sim.yaml --set
  trial.rate_hz=1000 --set sensor.rate_hz=1000 --set controller.bf=900 --set
  controller.lambda=0` shows the instability.
* **The paper does not give lambda for 5.1**; we use 3000 N s/m^2.
* **Eq. (12) at b_f = 1, M = 1** is `1 + b_f - 2M = 0`, not > 0 as the paper states.
* **UR10 experiments.** The paper gives no environment truth: we assume a balloon of 500 N/m
  and an effective plate stiffness of 4e3 N/m (series compliance of sensor and arm; stiffer
  walls make the published plate gains unstable at 100 Hz, see `config/aluminum_plate.yaml`).
* **Fig. 13 (plate) differs.** The paper shows the same overshoot for semi-active damping
  (b_f = 400, lambda = 5e5) as for b_f = 1800, with faster convergence. With the explicit
  admittance step, whose b_v must stay below M/T - b_f = 600 N s/m to remain monotone, the
  configured bv_max = 1500 never acts: semi-active damping overshoots 49.9 % against 4.4 %
  (median of seeds 1-4, one run stopped), and settles only at
  the end of the hold. Before the simulator's delay chain was reworked (state published at the
  tick, commands latched at the next one) the same comparison read 30.5 % against 1.1 %.
  The semi-implicit step (now the default) lets b_v act as configured: 4.9 % at 0.09 s against
  4.8 % at 0.09 s for b_f = 1800 with the same step (seed 1), 8.4 % at 0.19 s against 13 % at
  0.15 s (median of seeds 1-4). So with the semi-implicit step semi-active damping overshoots
  about as much as b_f = 1800 (0.1 point more at seed 1, less in the median);
  it settles no later at seed 1 but later in the median, and against
  b_f = 1800 with the explicit step (4.4 % / 0.14 s median) it overshoots more. The remaining
  overshoot comes from the damping vanishing near x_fd (b_v = lambda |x - x_fd| -> 0, leaving
  b_f = 400, a lightly damped set point with the ~1.3-period loop delay). The bv_max sweep
  above (regenerated with this doc) gives
{bv_sweep}. No bv_max is best on every measure: unbounded overshoots
  least but settles slowest (b_v = lambda |x - x_fd| then holds the tool back until it is
  close to x_fd); 1500 settles fastest in the median but overshoots more than any larger
  bound, and with one more period of delay settles in fewer runs than 2500 (which is within
  0.02 s of it nominally). We keep the published 1500, which settles
  with b_f = 1800 at seed 1 (Fig. 13a/13b rows).
* **The shipped plate gains wait for the estimate.** Their ~1.1-1.3 s settling (shipped
  rows above) is mostly the time until the windowed estimate is trusted: until then x_fd =
  F_d / z0[0] = 1 m and b_v = lambda |x - x_fd| ~ 7e5 N s/m holds the tool to a creep. With
  the true k the same gains settle in about 0.25 s, without the offset fit in about 0.33 s
  (closed-loop table of `docs/estimation-benchmark.md`, seeds 0-4).
* **Fig. 10a (balloon, b_f = 50).** The paper: not converged within the observation time.
  Before the delay-chain rework ours settled at 1.11 s (seed 1, 48.8 % overshoot); now it does
  not settle within the 6 s hold (60.1 % overshoot, seed 1), which agrees with the paper, and
  over seeds 1-4 only one run settles, at the end of the hold (explicit step) or none
  (semi-implicit). On the balloon the paper's semi-active gains cut the overshoot of the same
  b_f = 50: 1.4 % against 60.1 % at seed 1, 16.3 % in the median of seeds 1-4 with the
  semi-implicit step (the seeds spread widely); but b_f = 500 settles far earlier (0.18 s
  against 2.02 s at seed 1) with almost no overshoot: we do not reproduce "semi-active
  converges earlier than b_f = 500"
  (Fig. 10c).
* **Which integrator.** The table above chose `semi-implicit` as the default, for the method
  under study (semi-active damping): on the plate it cuts the overshoot from 49.9 % to 8.4 %
  and the settling from 5.98 s to 0.19 s, and with one or two more periods of delay one run
  of four still settles where the explicit step settles none; on the balloon it is better
  (16.3 % / 2.40 s against 32.8 % / 3.53 s), and with one more period of delay two runs of
  four settle with either step. At half the plate stiffness the explicit step settles
  faster (0.17 s against 0.25 s, both below 1 %). The explicit step is more robust for a
  large fixed b_f: b_f = 1800 on the plate overshoots 4.4 % against 13 %, with one more period
  of delay 16.5 % against 31 %, at twice the stiffness 40.9 % against 61.4 %; there
  T b/M = 1.8, and forward Euler's sign-alternating velocity update is effectively much less
  damping than the configured 1800 N s/m, which the delayed loop tolerates better. Keep
  `explicit` for such gains; `semiactive check` models either exactly.
* **Where the claim holds in our model** (`docs/claim-map.md`, figure
  `docs/figures/claim_map.png`; medians over seeds 1-3 at every point):
  Fig. 13's "same overshoot, no slower than the large b_f" holds for the plate gains from
  about 3e2 to 1.8e3 N/m with the explicit step (14 of 23 comparable points: its cap makes
  the semi-active run less damped than b_f = 1800, hence faster) and almost nowhere with the
  semi-implicit step (2 of 23), whose semi-active run is at least as damped as b_f = 1800
  until the set point and so settles later; it never holds for the balloon gains, whose
  b_f = 500 is faster and overshoots less wherever it settles. Fig. 10's weaker "at least
  halves the small b_f's overshoot" holds for the balloon gains up to about 3.2e2 N/m (5.6e2
  N/m without extra delay, semi-implicit step) and for the plate gains from about 1e3 to
  3.2e3 N/m, with either step. Only the large b_f settles
  above about 1e3 N/m (balloon gains, up to 1.8e3) or 3.2e3 N/m (plate gains, up to
  5.6e3); beyond, no controller of either family settles at 100 Hz with our ~1.3-period loop
  delay.
* **Theorem 1, item 2 fails in force mode.** Integrating the hybrid system (9) in continuous
  time (`tests/test_theorem1.py`), V_p (eq. 10) is positive definite and non-increasing in
  free motion, as eq. (13) says, and V_f (eq. 11) is positive definite under eq. (12); but
  V_f is not non-increasing in contact inside the paper's own region (eqs. 12, 14): its
  derivative has a ``q v`` term (dominated by ``kp2 k_e^2``) that eq. (14) drops (eq. (14) is
  what is left for kp2 = 0, k_e = 1, b_e = 0, lambda = 0); V_f rises in 36 of the 45 runs of
  the test's sweep, the section 5.1 gains of Fig. 5 included. Items 3-4 (eqs. 43-49) start
  from "V_p and V_f are nonincreasing" and inherit the gap. The conditions also say nothing
  about sampling: at 1 and 1.1 kHz gains that meet them keep losing contact, which the
  sampled-loop model (spectral radius 1.015 and 1.012) sees.
* **Verdict on the paper's claim** (semi-active damping lets the robot hit an unknown surface
  at full speed without force overshoot or bouncing). On our UR10 model at 100 Hz: the
  semi-active term does cut the impact overshoot of the *same* small b_f (balloon: 6-8 %
  against 48-57 %, `tests/test_sim.py`; Fig. 10's weaker claim holds over part of the
  claim map), but it does not beat a plain larger fixed damping (Fig. 13's claim holds at 2
  of 23 plate points with the semi-implicit step, none on the balloon), because at the set
  point its damping vanishes and the delayed loop needs damping there. And no fixed gain set,
  semi-active or not, covers an unknown surface: tuned at one stiffness it rings or bounces a
  few times stiffer. What does cover it is learning the stiffness and scheduling the force
  gain and damping on it (`docs/scheduled-law.md`): one config per environment over a 16x
  range, within 2.7 % overshoot and 0.30 s, where the best single fixed damping takes 2.8 s at
  the soft end; on top of the schedule the semi-active term trims the overshoot (2.7 -> 1.7 %,
  2.0 -> 1.2 %) and settles no faster. The paper's learning is what carries the method; the
  semi-active damping is a detail.
* **speedL acceleration.** With 1.5 m/s^2 the robot cannot follow the published gains' contact
  transient and the balloon set point turns into a +/-4 N limit cycle; the configs use 4 m/s^2.
"""

if __name__ == "__main__":
    main()

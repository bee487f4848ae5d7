"""``semiactive check`` backed by the nonlinear model (pure: a config in, a verdict out).

Two criteria, both must pass for STABLE:

1. the linear spectral radius (:func:`semiactive.analysis.stability.analyse`): the sampled
   loop linearised at the set point and at impact;
2. the nonlinear model: the batch simulator (:mod:`semiactive.analysis.batch`: the speedL
   acceleration limit, the speed clamp (saturation), the contact switch with its hysteresis,
   the sensor, the robot tick) runs the configured gains over the stiffness margin
   (``environment.stiffness`` / m to x m, m = ``safety.check_stiffness_margin``, 5 points
   geometrically spaced), the command delay range (``robot.transport_delay`` + 0, d/2 and d
   robot ticks, d = ``safety.check_delay_ticks``, default half a tick: the margin for what the
   model does not know of the command delay; ``semiactive calibrate`` measures it on a robot)
   and ``PHASE_SEEDS`` robot-tick/sensor phases.
   A run fails (:func:`run_failure`) when the supervisor stops it or it does not finish the
   hold, when it still loses contact in the last ``LATE_WINDOW`` s of the hold (a bounce
   cycle), when its force is outside the +/-5 % band at any time in that window (it does not
   settle), or when its force swings more than the band's width there (a limit cycle).
   ``safety.max_penetration`` is lifted in these runs: at half the stiffness the set point
   lies twice as deep, which is a question of the workspace, not of stability.

The verdict names the criterion that decided (the first that failed, with the case) and every
other failure. The same failure rule judges a recorded trace (:func:`trace_failure`), so
``check`` and ``simulate`` are compared on one definition (tools/check_agreement.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from semiactive.analysis.batch import STOP_NAMES, simulate_batch
from semiactive.analysis.schedule_check import analyse_schedule
from semiactive.analysis.slide_check import slide_report
from semiactive.analysis.stability import Analysis, analyse
from semiactive.config import Config, updated
from semiactive.core.schedule import DampingSchedule, max_approach_speed
from semiactive.trial.metrics import BAND, hold_metrics

PHASE_SEEDS = 2   # the configured seed and the next ones


def margin_grid(cfg: Config) -> tuple[list[float], list[float]]:
    """(stiffness factors, extra robot ticks of command delay) of the nonlinear runs."""
    m, d = cfg.safety.check_stiffness_margin, cfg.safety.check_delay_ticks
    factors = sorted({1.0, *np.geomspace(1.0 / m, m, 5).tolist()}) if m > 1.0 else [1.0]
    ticks = sorted({0.0, 0.5 * d, d})
    return factors, ticks


def run_failure(stop_reason: str, late_losses: int, late_outside: bool, ripple_N: float,
                force_setpoint: float) -> str | None:
    """Why one run counts as unstable, or None: ``stop: REASON`` (the supervisor stopped it
    or the hold did not finish), ``bounce`` (contact losses in the last ``LATE_WINDOW`` s of
    the hold), ``does not settle`` (outside the +/-5 % band in that window) or ``limit cycle``
    (force peak to peak [N] there above the band's width, 2 x 5 % of F_d)."""
    if stop_reason != "completed":
        return f"stop: {stop_reason}"
    if late_losses > 0:
        return "bounce"
    if late_outside:
        return "does not settle"
    if ripple_N > 2.0 * BAND * force_setpoint:
        return "limit cycle"
    return None


def trace_failure(cols: dict[str, np.ndarray], stop_reason: str | None, duration: float,
                  force_setpoint: float) -> str | None:
    """:func:`run_failure` of a recorded trace (``trial.csv`` columns; ``duration``: the
    configured hold [s]), from its :func:`~semiactive.trial.metrics.hold_metrics`. A hold
    shorter than ``duration`` is ``stop: ...``."""
    reason = stop_reason or "completed"
    t = cols["timestamp"]
    h = hold_metrics(t, cols["F"], cols["phase"], cols["in_contact"], force_setpoint,
                     float(t[0]) if t.size else 0.0)
    if not h["has_hold"]:
        return run_failure("no contact" if reason == "completed" else reason, 0, True,
                           math.inf, force_setpoint)
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if h["hold_s"] < duration - 2.5 * step:
        reason = reason if reason != "completed" else "incomplete"
    return run_failure(reason, int(h["late_losses"]), bool(h["late_outside"]),
                       float(h["ripple_N"]), force_setpoint)


@dataclass(frozen=True)
class Run:
    """One nonlinear run: wall stiffness [N/m], transport delay [s], seed, and its figures."""

    stiffness: float
    factor: float
    transport_delay: float
    extra_ticks: float
    seed: int
    overshoot_pct: float
    settling_time_s: float
    late_losses: int
    ripple_N: float
    failure: str | None
    unit: str = "N/m"     # environment.stiffness units (N/m^n for Hunt-Crossley)

    def case(self) -> str:
        return (f"k_e = {self.stiffness:.4g} {self.unit} (x{self.factor:.2g}), transport delay "
                f"{self.transport_delay * 1e3:.3g} ms (+{self.extra_ticks:g} tick), "
                f"seed {self.seed}")


@dataclass
class Verdict:
    """What ``check`` concluded. ``decided_by``: the criterion that decided (``linear
    spectral radius``, ``nonlinear model: FAILURE at CASE`` or ``all criteria passed``)."""

    stable: bool
    decided_by: str
    linear: Analysis
    linear_stable: bool
    runs: list[Run] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0


#: [s] the shortest hold the nonlinear runs simulate (a shorter configured trial is
#: lengthened for the verdict: "does not settle within a 1 s hold" is not instability)
CHECK_HOLD_S = 3.0


#: surfaces of the declared stiffness range the nonlinear runs cover (log-spaced)
RANGE_POINTS = 12


def nonlinear_runs(cfg: Config, seeds: int = PHASE_SEEDS) -> list[Run]:
    """The configured gains in the batch simulator over stiffness x delay x phase
    (:func:`margin_grid`; with ``trial.stiffness_range`` its :data:`RANGE_POINTS` log-spaced
    surfaces instead of the margin around ``environment.stiffness``)."""
    factors, extra_ticks = margin_grid(cfg)
    if cfg.trial.duration < CHECK_HOLD_S:
        # stability is judged on a hold long enough to settle, whatever the trial's own hold
        cfg = updated(cfg, {"trial.duration": CHECK_HOLD_S})
    c = cfg.controller
    k0, tick, d0 = cfg.environment.stiffness, cfg.robot_period(), cfg.robot.transport_delay
    if cfg.trial.stiffness_range is not None:
        lo, hi = cfg.trial.stiffness_range
        factors = list(np.geomspace(lo, hi, RANGE_POINTS) / k0)
    kf, xf = np.meshgrid(np.asarray(factors, float), np.asarray(extra_ticks, float))
    kf, xf = kf.ravel(), xf.ravel()
    env = cfg.environment
    unit = "N/m" if env.model == "kelvin-voigt" else f"N/m^{env.exponent:g}"
    runs: list[Run] = []
    for j in range(seeds):
        seed = cfg.simulation.seed + j
        r = simulate_batch(cfg, c.lam, c.bf, c.bv_max, k0 * kf, d0 + xf * tick,
                           seed=seed, penetration_limit=False)
        for i in range(kf.size):
            stop = STOP_NAMES[int(r["stop"][i])] if r["completed"][i] or r["stop"][i] \
                else "incomplete"
            fail = run_failure(stop, int(r["late_losses"][i]), bool(r["late_outside"][i]),
                               float(r["ripple_N"][i]), c.force_setpoint)
            runs.append(Run(float(k0 * kf[i]), float(kf[i]), float(d0 + xf[i] * tick),
                            float(xf[i]), seed, float(r["overshoot_pct"][i]),
                            float(r["settling_time_s"][i]), int(r["late_losses"][i]),
                            float(r["ripple_N"][i]), fail, unit))
    return runs


def nonlinear_verdict(cfg: Config) -> Verdict:
    """The verdict of ``semiactive check`` (and the ``run`` preflight) for ``cfg``: linear
    spectral radius and the nonlinear runs of the module docstring."""
    t0 = time.perf_counter()
    scheduled = cfg.controller.law == "scheduled"
    lin = analyse_schedule(cfg) if scheduled else analyse(cfg)
    failures: list[str] = []
    notes: list[str] = []
    if not lin.stable:
        failures.append(f"linear spectral radius: set point {lin.radius_setpoint:.4f}, "
                        f"impact {lin.radius_impact:.4f} (>= 1 is unstable)")
    if scheduled and lin.approach_speed > lin.v_max_margin:
        failures.append(approach_refusal(cfg, lin.v_max_margin))
    runs: list[Run] = []
    if cfg.simulation.plant == "speedl":
        runs = nonlinear_runs(cfg)
        bad = [r for r in runs if r.failure]
        kinds: dict[str, list[Run]] = {}
        for r in bad:
            kinds.setdefault(r.failure, []).append(r)
        for kind, rs in kinds.items():
            failures.append(f"nonlinear model: {kind} at {rs[0].case()}"
                            + (f" and {len(rs) - 1} more of {len(runs)} runs" if len(rs) > 1
                               else ""))
        if cfg.slide.path != "none":
            slide_notes, slide_failures = slide_report(cfg)
            notes += slide_notes
            failures += slide_failures
    else:
        notes.append("nonlinear model not run: the batch simulator models the speedl plant "
                     "only; the verdict is the linear one")
    decided = failures[0] if failures else "all criteria passed"
    if not failures and not runs:
        decided = "linear spectral radius (the only criterion for this plant)"
    if failures and failures[0].startswith("linear"):
        decided = "linear spectral radius"
    elif failures:
        decided = failures[0]
    return Verdict(not failures, decided, lin, lin.stable, runs, failures, notes,
                   time.perf_counter() - t0)


def approach_refusal(cfg: Config, v_max: float) -> str:
    """The one line that refuses an approach speed above what the declared range allows."""
    hi = cfg.trial.stiffness_range[1]
    return (f"trial.approach_speed: {cfg.trial.approach_speed:g} m/s exceeds {v_max:.3g} m/s, "
            f"the fastest at which the stiffest declared surface ({hi:g} N/m) is met within "
            f"{cfg.trial.max_overshoot_pct:g} % of F_d with the loop delay and its margin "
            "(core/schedule.py)")


def approach_check(cfg: Config) -> str | None:
    """:func:`approach_refusal` when a scheduled law's approach speed is too fast, else
    None (``simulate``, ``run`` and ``demo`` refuse such a config before anything moves)."""
    if cfg.controller.law != "scheduled":
        return None
    sch = DampingSchedule.from_config(cfg, *cfg.trial.stiffness_range)
    v_max = max_approach_speed(cfg, sch, cfg.trial.max_overshoot_pct,
                               cfg.safety.check_delay_ticks * cfg.robot_period())
    return approach_refusal(cfg, v_max) if cfg.trial.approach_speed > v_max else None


def format_verdict(v: Verdict, cfg: Config) -> str:
    """The nonlinear part of ``semiactive check``'s report and the final verdict line."""
    lines = []
    if v.runs:
        ks = sorted({r.factor for r in v.runs})
        ds = sorted({r.extra_ticks for r in v.runs})
        worst = max(v.runs, key=lambda r: (r.overshoot_pct if math.isfinite(r.overshoot_pct)
                                           else math.inf))
        lines.append(f"nonlinear model (batch simulator, speedL acceleration "
                     f"{cfg.robot.acceleration:g} m/s^2, speed clamp {cfg.safety.max_speed:g} "
                     f"m/s, contact switch): {len(v.runs)} runs over k_e x "
                     + ", ".join(f"{k:.2g}" for k in ks) + " and transport delay + "
                     + ", ".join(f"{d:g}" for d in ds) + " robot tick(s), "
                     f"{len({r.seed for r in v.runs})} phase seed(s); "
                     f"{sum(r.failure is None for r in v.runs)} pass")
        lines.append(f"  worst overshoot {worst.overshoot_pct:.3g} % at {worst.case()}")
    lines += [f"  {n}" for n in v.notes]
    for f in v.failures:
        lines.append(f"  FAIL {f}")
    lines.append(f"verdict: {'STABLE' if v.stable else 'UNSTABLE'} (decided by: {v.decided_by}; "
                 f"{v.elapsed_s:.2f} s)")
    return "\n".join(lines)


def refusal(cfg: Config) -> str | None:
    """The run preflight's one-line refusal when :func:`nonlinear_verdict` calls the gains
    unstable (None when stable or ``safety.allow_unstable_gains``)."""
    if cfg.safety.allow_unstable_gains:
        return None
    v = nonlinear_verdict(cfg)
    if v.stable:
        return None
    return (f"controller gains are unstable ({v.decided_by}; see `semiactive check`); set "
            "safety.allow_unstable_gains=true to run anyway")

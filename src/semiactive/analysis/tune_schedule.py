"""``semiactive tune`` for ``controller.law: scheduled``: the constants the schedule leaves to
the operator, searched over the declared stiffness range (pure: a config in, a result out).

The schedule designs the force gain and the damping from the learnt stiffness
(:mod:`semiactive.core.schedule`); what it takes as given is the virtual mass
``controller.mass`` (the soft end's travel and the free motion), the configured force gain
``controller.kp2`` (the stiff end's and the gain before the estimate is usable) and
``learning.schedule_rel`` (how good the estimate must be before it sets the gains). Each
candidate runs in the batch simulator (the one cycle on arrays) at :data:`POINTS` log-spaced
surfaces of ``trial.stiffness_range`` x the seeds, and at half as many (both ends included)
with the delay margin ``check`` covers (``safety.check_delay_ticks`` robot ticks); it is
feasible when every trial completes, none loses contact, the overshoot stays within the
target (and within :data:`DELAYED_FACTOR` times it with the extra delay), and the approach
speed is within what its stiff end allows. The best feasible candidate settles soonest in its
worst case. When none is feasible, :func:`binding` names the constraint that excludes the
most candidates on its own, with the best value any candidate reached against its limit.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semiactive.analysis.batch import simulate_batch
from semiactive.config import Config, updated
from semiactive.core.schedule import DampingSchedule, max_approach_speed

#: surfaces of the declared range each candidate is simulated at
POINTS = 12
#: the overshoot allowed with the extra delay, as a multiple of the target
DELAYED_FACTOR = 1.6
#: the default search grid
MASSES = (5.0, 7.0, 10.0, 14.0)
KP2S = (5.0, 10.0, 20.0)
RELS = (0.3, 0.45, 0.6)


@dataclass
class Candidate:
    """One set of constants and its worst case over the range: overshoot [%], settling [s]
    (inf: not settled), contact losses, incomplete trials; with the extra delay: overshoot,
    losses, incomplete; the approach speed the stiff end allows [m/s]."""

    mass: float
    kp2: float
    schedule_rel: float
    overshoot_pct: float = np.inf
    settling_s: float = np.inf
    losses: int = 0
    incomplete: int = 0
    delayed_overshoot_pct: float = np.inf
    delayed_losses: int = 0
    delayed_incomplete: int = 0
    v_max: float = 0.0
    failed: list[str] = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return not self.failed

    def overrides(self) -> dict:
        return {"controller.mass": self.mass, "controller.kp2": self.kp2,
                "learning.schedule_rel": self.schedule_rel}


@dataclass
class ScheduleTuneResult:
    best: Candidate | None
    candidates: list[Candidate]
    baseline: Candidate
    stiffness: list[float]
    max_overshoot_pct: float
    binding: str | None = None


def evaluate(cfg: Config, mass: float, kp2: float, rel: float, max_overshoot_pct: float,
             seeds=(1, 2)) -> Candidate:
    """One candidate over the declared range (module docstring)."""
    c2 = updated(cfg, {"controller.mass": mass, "controller.kp2": kp2,
                       "learning.schedule_rel": rel, "trial.retract": False})
    c = c2.controller
    lo, hi = c2.trial.stiffness_range
    ks = np.geomspace(lo, hi, POINTS)
    cand = Candidate(mass, kp2, rel)
    ov, st, cl, nc = [], [], [], []
    for s in seeds:
        r = simulate_batch(c2, c.lam, c.bf, c.bv_max, ks, seed=s, penetration_limit=False)
        ov.append(r["overshoot_pct"].max())
        st.append(r["settling_time_s"].max())
        cl.append(int(r["contact_losses"].max()))
        nc.append(int((~r["completed"]).sum()))
    cand.overshoot_pct, cand.settling_s = float(max(ov)), float(max(st))
    cand.losses, cand.incomplete = max(cl), sum(nc)
    margin = c2.safety.check_delay_ticks * c2.robot_period()
    r = simulate_batch(c2, c.lam, c.bf, c.bv_max, np.geomspace(lo, hi, POINTS // 2),
                       c2.robot.transport_delay + margin, seed=seeds[0],
                       penetration_limit=False)
    cand.delayed_overshoot_pct = float(r["overshoot_pct"].max())
    cand.delayed_losses = int(r["contact_losses"].max())
    cand.delayed_incomplete = int((~r["completed"]).sum())
    cand.v_max = max_approach_speed(c2, DampingSchedule.from_config(c2, lo, hi),
                                    c2.trial.max_overshoot_pct, margin)
    checks = [("incomplete trials", cand.incomplete > 0),
              ("contact losses", cand.losses > 0),
              ("overshoot", cand.overshoot_pct > max_overshoot_pct),
              ("does not settle", not np.isfinite(cand.settling_s)),
              ("extra delay: incomplete or contact losses",
               cand.delayed_incomplete > 0 or cand.delayed_losses > 0),
              ("extra delay: overshoot",
               cand.delayed_overshoot_pct > DELAYED_FACTOR * max_overshoot_pct),
              ("approach speed above the bound", c2.trial.approach_speed > cand.v_max)]
    cand.failed = [name for name, bad in checks if bad]
    return cand


def binding(cands: list[Candidate], max_overshoot_pct: float) -> str:
    """The constraint that excludes the most candidates, with the best value reached."""
    names = [n for c in cands for n in c.failed]
    order = list(dict.fromkeys(names))   # first-failed order breaks ties
    worst = max(order, key=names.count)
    best_ov = min(c.overshoot_pct for c in cands)
    return (f"{worst} ({names.count(worst)} of {len(cands)} candidates; best overshoot "
            f"{best_ov:.3g} % against {max_overshoot_pct:g} %)")


def tune_schedule(cfg: Config, max_overshoot_pct: float, masses=MASSES, kp2s=KP2S,
                  rels=RELS, seeds=(1, 2), progress=None) -> ScheduleTuneResult:
    """Search the grid ``masses`` x ``kp2s`` x ``rels`` (module docstring). ``progress``:
    ``callable(done, total)`` or None."""
    if cfg.controller.law != "scheduled":
        raise ValueError("controller.law: tune_schedule needs the scheduled law")
    grid = list(itertools.product(masses, kp2s, rels))
    cands = []
    for i, (m, k, r) in enumerate(grid):
        cands.append(evaluate(cfg, m, k, r, max_overshoot_pct, seeds))
        if progress is not None:
            progress(i + 1, len(grid))
    c = cfg.controller
    base = evaluate(cfg, c.mass, c.kp2, cfg.learning.schedule_rel, max_overshoot_pct, seeds)
    ok = [x for x in cands if x.feasible]
    best = min(ok, key=lambda x: (x.settling_s, x.overshoot_pct)) if ok else None
    lo, hi = cfg.trial.stiffness_range
    return ScheduleTuneResult(best, cands, base, list(np.geomspace(lo, hi, POINTS)),
                              max_overshoot_pct, None if ok else binding(cands,
                                                                        max_overshoot_pct))


def format_schedule_result(r: ScheduleTuneResult) -> str:
    """The printed result."""
    def row(x: Candidate) -> str:
        st = f"{x.settling_s:.3f}" if np.isfinite(x.settling_s) else "inf"
        return (f"  M {x.mass:5g} kp2 {x.kp2:5g} schedule_rel {x.schedule_rel:4g}: worst "
                f"overshoot {x.overshoot_pct:6.2f} %, settling {st} s, losses {x.losses}, "
                f"+delay {x.delayed_overshoot_pct:6.2f} % / {x.delayed_losses} losses, "
                f"approach bound {x.v_max:.3g} m/s"
                + (f"  [fails: {', '.join(x.failed)}]" if x.failed else ""))

    lines = [f"scheduled law over {r.stiffness[0]:g}..{r.stiffness[-1]:g} N/m "
             f"({len(r.stiffness)} surfaces), target overshoot {r.max_overshoot_pct:g} %:",
             "configured:", row(r.baseline), "candidates (by worst settling):"]
    for x in sorted(r.candidates, key=lambda x: (not x.feasible, x.settling_s)):
        lines.append(row(x))
    if r.best is not None:
        lines.append("best: " + row(r.best).strip())
    else:
        lines.append(f"no candidate is feasible; binding constraint: {r.binding}")
    return "\n".join(lines)


def cli_tune_schedule(cfg: Config, config_path: str, max_overshoot: float,
                      rng_range: tuple[float, float] | None, from_dir: str | None,
                      out_dir: str | None) -> int:
    """``semiactive tune`` for the scheduled law (:mod:`semiactive.analysis.tune_schedule`):
    ``--stiffness LO:HI`` replaces the declared range; ``--from`` is the paper law's."""
    from semiactive.trial.files import write_json

    if from_dir is not None:
        raise ValueError("--from: the scheduled law learns the stiffness in every trial; "
                         "declare the range instead (trial.stiffness_range or --stiffness)")
    if rng_range is not None:
        cfg = updated(cfg, {"trial.stiffness_range": list(rng_range)})
    result = tune_schedule(cfg, float(max_overshoot))
    out = Path(out_dir) if out_dir else Path(f"trials/tune-{cfg.name}")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "tune.json", {
        "law": "scheduled", "max_overshoot_pct": result.max_overshoot_pct,
        "stiffness": result.stiffness, "binding_constraint": result.binding,
        "baseline": vars(result.baseline),
        "best": None if result.best is None else vars(result.best),
        "candidates": [vars(c) for c in result.candidates]})
    print(format_schedule_result(result))
    print(out / "tune.json")
    if result.best is None:
        return 1
    sets = [f"{k}={v:g}" for k, v in result.best.overrides().items()]
    (out / "overlay.set").write_text("".join(s + "\n" for s in sets))
    print(f"   apply: semiactive simulate {config_path} " + " ".join(f"--set {s}" for s in sets))
    return 0

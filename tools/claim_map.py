"""Where does the paper's claim hold in our model? A sweep in simulation.

    python tools/claim_map.py [--quick] [--out docs]

The paper's claim (Figs. 10 and 13): semi-active damping (eq. 7/9) keeps the low overshoot of
a large fixed damping b_f and converges as fast as (or faster than) a small one. For each gain
family (the balloon's and the aluminium plate's published gains) we sweep

* the environment stiffness k_e, 100 .. 1e5 N/m on a log grid (Kelvin-Voigt, the family's
  environment damping),
* the loop delay: 0 .. 3 extra control periods of command transport (``robot.transport_delay``)
  on top of the configured sensor and robot delays,
* the controller: small fixed b_f, large fixed b_f (lambda = 0), and the published
  semi-active gains with each admittance integrator (``controller.integrator``),

running ``simulate`` at every point with seeds 1-3 (speedL plant, L-BFGS learning as
configured, a 3 s hold; medians, :func:`run_point`; safety travel and penetration limits
widened to the code ceilings so that a soft wall ends the trial less often: the question is
the force response, not the workspace). Writes
``docs/figures/claim_map.png`` and ``docs/claim-map.md`` (overshoot [%] / settling [s] per
point, and the verdict: the claim holds at a point for an integrator when its semi-active run
settles no later than the large b_f and overshoots at most 1 percentage point more).
Prints progress; about two minutes on one core (``--quick``: a 4-point k_e grid).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

import numpy as np

from semiactive.config import load
from semiactive.trial.console import Progress
from semiactive.trial.metrics import trial_metrics
from semiactive.worlds.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
#: gain family -> (paper-law config, small b_f, large b_f); the scheduled column runs the
#: shipped config of the family (config/balloon.yaml, config/aluminum_plate.yaml)
FAMILIES = {"balloon": ("balloon_fixed", 50.0, 500.0),
            "plate": ("aluminum_plate_fixed", 400.0, 1800.0)}
SCHEDULED = {"balloon": "balloon", "plate": "aluminum_plate"}
#: the paper's published semi-active gains of each family: lambda, b_f, bv_max (the shipped
#: configs carry tuned gains instead; docs/paper-reproduction.md)
PUBLISHED = {"balloon": (2e4, 50.0, math.inf), "plate": (5e5, 400.0, 1500.0)}
CONTROLLERS = ("small b_f", "large b_f", "semi-active explicit", "semi-active semi-implicit",
               "scheduled")
#: the paper's semi-active controllers (the claim's subject)
SEMI_ACTIVE = CONTROLLERS[2:4]
DELAYS = (0, 1, 2, 3)          # extra control periods of transport delay
COMMON = ["trial.duration=3", "safety.max_travel=0.5", "safety.max_penetration=0.25"]
OVERSHOOT_TOLERANCE = 1.0      # percentage points


def overrides(family: str, controller: str, k_e: float, delay_cycles: int, base) -> list[str]:
    """The ``--set`` list of one sweep point; ``base``: the family's config as shipped."""
    _, small, large = FAMILIES[family]
    delay = base.robot.transport_delay + delay_cycles / base.trial.rate_hz
    out = COMMON + [f"environment.stiffness={k_e}", f"robot.transport_delay={delay}"]
    if controller == "scheduled":
        pass   # the shipped scheduled config as it is (its declared range, its gains)
    elif controller == "small b_f":
        out += ["controller.lambda=0", f"controller.bf={small}"]
    elif controller == "large b_f":
        out += ["controller.lambda=0", f"controller.bf={large}"]
    else:
        lam, bf, bv = PUBLISHED[family]
        out += [f"controller.integrator={controller.split()[-1]}", f"controller.lambda={lam}",
                f"controller.bf={bf}", f"controller.bv_max={'.inf' if math.isinf(bv) else bv}"]
    return out


SEEDS = (1, 2, 3)               # sensor and robot-tick phases, noise


def run_point(family: str, controller: str, k_e: float, delay_cycles: int) -> dict:
    """One point over SEEDS: median overshoot [%] and settling [s] of the runs that completed
    and settled (settling None unless most did), the most contact losses, and the stop
    reason (``completed`` unless most runs stopped, else the commonest reason)."""
    name = SCHEDULED[family] if controller == "scheduled" else FAMILIES[family][0]
    base = load(ROOT / f"config/{name}.yaml")
    cfg = load(ROOT / f"config/{name}.yaml",
               overrides(family, controller, k_e, delay_cycles, base))
    runs = []
    for seed in SEEDS:
        res = simulate(cfg, seed=seed)
        m = trial_metrics(res.columns(), cfg.controller.force_setpoint)
        runs.append((res.stop_reason, m))
    done = [m for stop, m in runs if stop == "completed"]
    stops = [stop for stop, _ in runs if stop != "completed"]
    if len(done) * 2 < len(runs):
        stop = max(set(stops), key=stops.count)
        return {"overshoot": None, "settling": None, "losses": 0, "stop": stop}
    settled = [m for m in done if m["settling_time_s"] is not None]
    overshoot = statistics.median(m["overshoot_pct"] for m in done)
    settling = (statistics.median(m["settling_time_s"] for m in settled)
                if len(settled) * 2 > len(runs) else None)
    return {"overshoot": overshoot, "settling": settling, "stop": "completed",
            "losses": max(m["contact_losses"] for m in done)}


def _settled(r: dict) -> bool:
    return r["stop"] == "completed" and r["settling"] is not None


def holds(sa: dict, large: dict) -> bool | None:
    """Fig. 13's claim at one point: semi-active settles no later than the large b_f and
    overshoots at most OVERSHOOT_TOLERANCE points more. None when the large b_f itself does
    not settle (nothing to compare with)."""
    if not _settled(large):
        return None
    if not _settled(sa):
        return False
    return (sa["settling"] <= large["settling"] + 1e-9
            and sa["overshoot"] <= large["overshoot"] + OVERSHOOT_TOLERANCE)


def halves(sa: dict, small: dict) -> bool | None:
    """Fig. 10's weaker claim: semi-active settles and at most halves the overshoot of the
    same small b_f. None when the small b_f neither overshoots nor fails."""
    if _settled(small) and small["overshoot"] <= OVERSHOOT_TOLERANCE:
        return None
    if not _settled(sa):
        return False
    return not _settled(small) or sa["overshoot"] <= 0.5 * small["overshoot"]


def cell(r: dict) -> str:
    if r["stop"] != "completed":
        return f"stop: {r['stop']}"
    os_ = "-" if r["overshoot"] is None else f"{r['overshoot']:.3g}"
    ts = "not settled" if r["settling"] is None else f"{r['settling']:.2f}"
    loss = f", {r['losses']} losses" if r["losses"] else ""
    return f"{os_} / {ts}{loss}"


def sweep(k_grid, progress: Progress) -> dict:
    results = {}
    total = len(FAMILIES) * len(k_grid) * len(DELAYS) * len(CONTROLLERS)
    done = 0
    for fam in FAMILIES:
        for k in k_grid:
            for d in DELAYS:
                for ctl in CONTROLLERS:
                    progress.update(done, f"{fam} k_e={k:.3g} delay+{d} {ctl}", force=True)
                    results[fam, k, d, ctl] = run_point(fam, ctl, k, d)
                    done += 1
    progress.close(f"{total} trials")
    return results


def _yes(h: bool | None) -> str:
    return "n/a" if h is None else ("yes" if h else "no")


def summary(results: dict, k_grid) -> list[str]:
    """Per family and integrator: at how many points each claim holds, of those that can be
    compared."""
    out = []
    for fam in FAMILIES:
        for ctl in CONTROLLERS[2:]:
            a = [holds(results[fam, k, d, ctl], results[fam, k, d, "large b_f"])
                 for k in k_grid for d in DELAYS]
            b = [halves(results[fam, k, d, ctl], results[fam, k, d, "small b_f"])
                 for k in k_grid for d in DELAYS]
            out.append(f"* {fam}, {ctl}: Fig. 13 claim at {sum(x is True for x in a)} of "
                       f"{sum(x is not None for x in a)} comparable points, Fig. 10 claim at "
                       f"{sum(x is True for x in b)} of {sum(x is not None for x in b)}")
    return out


def markdown(results: dict, k_grid) -> str:
    lines = ["# Where the paper's claim holds in our model",
             "",
             "Generated by `python tools/claim_map.py` (figure: `docs/figures/claim_map.png`). "
             "`simulate` at every point with seeds 1-3 (speedL plant at 100 Hz, L-BFGS "
             "learning, 3 s hold); each cell is the median overshoot [%] / median settling [s] "
             "(+/-5 % band; not settled unless most runs settled; a stop when most runs "
             "stopped). Delay: extra "
             "control periods of command transport on top of the configured sensor and robot "
             "delays. The claim holds for an integrator where its semi-active run settles no "
             f"later than the large b_f and overshoots at most {OVERSHOOT_TOLERANCE:g} "
             "point more (Fig. 13: \"same overshoot, faster convergence\"; `n/a` where the "
             "large b_f does not settle either); the weaker Fig. 10 claim holds where it "
             "settles with at most half the overshoot of the small b_f (`n/a` where the small "
             f"b_f overshoots less than {OVERSHOOT_TOLERANCE:g} %). The `scheduled` column is "
             "the shipped config of the family (`controller.law: scheduled` over its declared "
             "range, docs/scheduled-law.md) at the same point; its summary line applies the "
             "Fig. 13 rule to it (against the same large b_f).", ""]
    lines += summary(results, k_grid) + [""]
    for fam, (name, small, large) in FAMILIES.items():
        lo, hi = load(ROOT / f"config/{SCHEDULED[fam]}.yaml").trial.stiffness_range
        lines += [f"## {fam} gains (`config/{name}.yaml`: small b_f = {small:g}, "
                  f"large b_f = {large:g}; scheduled: `config/{SCHEDULED[fam]}.yaml`, declared "
                  f"range {lo:g}..{hi:g} N/m)", "",
                  "| k_e [N/m] | delay | " + " | ".join(CONTROLLERS)
                  + " | Fig. 13 explicit | Fig. 13 semi-implicit | Fig. 10 explicit "
                  "| Fig. 10 semi-implicit |",
                  "|---" * (len(CONTROLLERS) + 6) + "|"]
        for k in k_grid:
            for d in DELAYS:
                row = [results[fam, k, d, c] for c in CONTROLLERS]
                verdicts = [_yes(holds(sa, row[1])) for sa in row[2:4]]
                verdicts += [_yes(halves(sa, row[0])) for sa in row[2:4]]
                lines.append(f"| {k:.3g} | +{d} | " + " | ".join(cell(r) for r in row)
                             + " | " + " | ".join(verdicts) + " |")
        lines.append("")
    return "\n".join(lines)


def figure(results: dict, k_grid, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(FAMILIES), len(CONTROLLERS), figsize=(20, 7), squeeze=False,
                             constrained_layout=True)
    for i, fam in enumerate(FAMILIES):
        for j, ctl in enumerate(CONTROLLERS):
            ax = axes[i, j]
            grid = np.full((len(DELAYS), len(k_grid)), np.nan)
            for a, d in enumerate(DELAYS):
                for b, k in enumerate(k_grid):
                    r = results[fam, k, d, ctl]
                    if r["stop"] == "completed" and r["settling"] is not None:
                        grid[a, b] = max(r["overshoot"], 0.1)
            cmap = plt.get_cmap("viridis").copy()
            cmap.set_bad("0.85")
            im = ax.imshow(np.log10(grid), origin="lower", aspect="auto", vmin=-1, vmax=2.5,
                           cmap=cmap)
            for a, d in enumerate(DELAYS):
                for b, k in enumerate(k_grid):
                    r = results[fam, k, d, ctl]
                    txt = "x" if math.isnan(grid[a, b]) else f"{r['overshoot']:.2g}"
                    mark = ""
                    if ctl in SEMI_ACTIVE or ctl == "scheduled":
                        h = holds(r, results[fam, k, d, "large b_f"])
                        mark = {True: " +", False: " -", None: ""}[h]
                    ax.text(b, a, txt + mark, ha="center", va="center", fontsize=6,
                            color="k" if math.isnan(grid[a, b]) or grid[a, b] >= 20 else "w")
            ax.set_xticks(range(len(k_grid)), [f"{k:.2g}" for k in k_grid], fontsize=6,
                          rotation=60)
            ax.set_yticks(range(len(DELAYS)), [f"+{d}" for d in DELAYS], fontsize=7)
            ax.set_title(f"{fam}: {ctl}", fontsize=9)
            if j == 0:
                ax.set_ylabel("extra delay [periods]")
            if i == len(FAMILIES) - 1:
                ax.set_xlabel("k_e [N/m]")
    fig.colorbar(im, ax=axes, label="log10 overshoot [%] (x: not settled or stopped)")
    fig.suptitle("Overshoot [%] per point (settling in docs/claim-map.md); semi-active: "
                 "+ Fig. 13 claim holds, - fails (vs large b_f)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4-point k_e grid")
    ap.add_argument("--out", default=str(ROOT / "docs"), help="docs folder")
    args = ap.parse_args(argv)
    k_grid = [float(k) for k in (np.logspace(2, 5, 4) if args.quick else np.logspace(2, 5, 13))]
    out = Path(args.out)
    total = len(FAMILIES) * len(k_grid) * len(DELAYS) * len(CONTROLLERS)
    progress = Progress(total, label="claim map")
    try:
        results = sweep(k_grid, progress)
    except KeyboardInterrupt:
        progress.close("interrupted")
        print("interrupted: nothing written", file=sys.stderr)
        return 130
    text = markdown(results, k_grid)
    out.mkdir(parents=True, exist_ok=True)
    (out / "claim-map.md").write_text(text + "\n")
    figure(results, k_grid, out / "figures" / "claim_map.png")
    print(text)
    print(f"wrote {out / 'claim-map.md'} and {out / 'figures' / 'claim_map.png'}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

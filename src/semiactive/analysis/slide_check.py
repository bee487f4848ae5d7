"""What ``semiactive check`` says about the normal loop while the tool slides (pure: a config
in, numbers and text out).

What the analysis assumes. The linear analysis and the batch runs model the normal loop on
a flat, frictionless surface along the approach axis. While sliding, a UR under ``speedL`` is
position-stiff: friction does not move it, it only tilts the measured force. It enters the
normal loop through the normal estimate's error ``e``: the force measured along the estimate
is ``F (cos e + mu sin e)``, a gain of at most ``sqrt(1 + mu^2)`` on the stiffness the loop
sees, and the tangential speed ``v_t`` leaks into the normal by ``v_t sin e``, a ramp
disturbance that proportional force control holds with a force offset of
``(b_f + b_v) v_t sin e / (1 + kp2)``. So the margin check covers sliding when
``sqrt(1 + mu^2) <= safety.check_stiffness_margin``; beyond that the full slide is simulated
at the margin's ends. Either way the configured slide is simulated (the one trial loop:
geometry, friction, normal estimate) at the smallest, the configured and the largest
stiffness of the margin, and a stop or a contact loss while sliding fails the check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from semiactive.config import Config, updated

#: the slide's normal-force target: within this fraction of F_d (issue: 10 %)
FORCE_BAND = 0.10


@dataclass(frozen=True)
class SlideRun:
    """One simulated slide: stiffness factor, stop reason, slide contact losses, largest
    normal-force error [N] and its fraction of F_d, path error max [m]."""

    factor: float
    stop_reason: str | None
    losses: int
    force_max_err: float
    force_frac: float
    path_max_err: float

    @property
    def failure(self) -> str | None:
        if self.stop_reason != "completed":
            return f"stop: {self.stop_reason}"
        if self.losses:
            return f"{self.losses} contact loss(es) while sliding"
        return None


def friction_gain(mu: float) -> float:
    """Largest gain friction can put on the stiffness the normal loop sees: sqrt(1 + mu^2)."""
    return math.sqrt(1.0 + mu * mu)


def leak_offset(cfg: Config, e_deg: float = 2.0) -> float:
    """Steady force offset [N] from the tangential speed leaking into the normal through an
    estimate ``e_deg`` off: ``(b_f + bv_max') v_t sin e / (1 + kp2)``, ``bv_max'`` the
    configured bound (or lambda x 1 mm when unbounded)."""
    c = cfg.controller
    bv = c.bv_max if math.isfinite(c.bv_max) else c.lam * 1e-3
    return (c.bf + bv) * cfg.slide.speed * math.sin(math.radians(e_deg)) / (1.0 + c.kp2)


def slide_runs(cfg: Config) -> list[SlideRun]:
    """The configured slide simulated at the margin's smallest, the configured and the
    largest stiffness (:func:`semiactive.worlds.sim.simulate`)."""
    from semiactive.trial.metrics import slide_metrics
    from semiactive.worlds.sim import simulate

    m = cfg.safety.check_stiffness_margin
    out = []
    fd = cfg.controller.force_setpoint
    for factor in (1.0 / m, 1.0, m):
        run_cfg = updated(cfg, {"environment.stiffness": cfg.environment.stiffness * factor})
        r = simulate(run_cfg)
        sm = slide_metrics(r.columns(), fd)
        err = sm["slide_force_max_err_N"]
        err = math.inf if err is None else err
        out.append(SlideRun(factor, r.stop_reason, int(sm["slide_contact_losses"] or 0),
                            err, err / fd, sm["slide_path_max_err_m"] or math.nan))
    return out


def slide_report(cfg: Config) -> tuple[list[str], list[str]]:
    """(notes, failures) of the slide part of ``semiactive check``."""
    mu = cfg.environment.friction
    g = friction_gain(mu)
    m = cfg.safety.check_stiffness_margin
    notes = [f"slide: the analysis above is the normal loop on a flat frictionless surface; "
             f"friction mu = {mu:g} can scale the stiffness it sees by up to {g:.3g} "
             + ("(inside" if g <= m else "(beyond") + f" the checked margin x{m:g}); a "
             f"2 deg normal error leaks the {cfg.slide.speed * 1e3:g} mm/s slide into a "
             f"{leak_offset(cfg):.2g} N force offset"]
    failures = []
    for r in slide_runs(cfg):
        notes.append(f"  slide at k_e x{r.factor:.2g}: {r.stop_reason}, {r.losses} contact "
                     f"losses, normal force error max {r.force_max_err:.3g} N "
                     f"({100 * r.force_frac:.3g} % of F_d; target {100 * FORCE_BAND:g} %), "
                     f"path error max {r.path_max_err * 1e3:.3g} mm")
        if r.failure:
            failures.append(f"slide: {r.failure} at k_e x{r.factor:.2g}")
    return notes, failures

"""The estimator a configuration names (``learning.method``, ``learning.variant``)."""

from __future__ import annotations

from semiactive.estimation.estimators import (
    FixedEstimator,
    PaperLbfgsEstimator,
    RlsEstimator,
    WindowedEstimator,
)

__all__ = ["build_estimator", "build_schedule_estimator"]


def build_estimator(cfg, truth_stiffness: float | None = None):
    """The estimator named by ``cfg.learning.method`` (and ``learning.variant`` for lbfgs).

    ``known`` uses ``truth_stiffness`` [N/m] (the environment truth; the simulator and the
    mock pass it, a real trial cannot); ``fixed`` uses ``learning.stiffness`` (or ``z0[0]``);
    ``none`` uses ``z0[0]``.
    """
    lc = cfg.learning
    if lc.method == "lbfgs" and lc.variant == "paper":
        return PaperLbfgsEstimator(z0=tuple(lc.z0), delta1=lc.delta1, delta2=lc.delta2,
                                   epsilon=lc.epsilon, memory=lc.memory,
                                   max_iterations=lc.max_iterations)
    if lc.method == "lbfgs":
        return WindowedEstimator(z0=tuple(lc.z0), window=lc.window, offset=lc.offset)
    if lc.method == "rls":
        return RlsEstimator(z0=tuple(lc.z0), forgetting=lc.forgetting, offset=lc.offset)
    if lc.method == "known":
        if truth_stiffness is None:
            raise ValueError("learning.method 'known' needs the environment truth "
                             "(simulation or mock only)")
        return FixedEstimator(truth_stiffness, 0.0)
    if lc.method == "fixed":
        return FixedEstimator(lc.stiffness if lc.stiffness is not None else lc.z0[0], 0.0)
    return FixedEstimator(lc.z0[0], lc.z0[1])


def build_schedule_estimator(cfg, truth_stiffness: float | None = None):
    """The estimate the damping schedule of ``controller.law: scheduled`` uses, or None
    when the law has no schedule: for a learning method the windowed fit of (k, b) without
    a surface offset, fed the same samples (the detected surface is close enough for a
    schedule that tolerates tens of percent, and two parameters are known after a few
    samples where three take hundreds); for a constant method the constant itself."""
    if cfg.controller.law != "scheduled":
        return None
    if cfg.learning.method in ("lbfgs", "rls"):
        return WindowedEstimator(z0=tuple(cfg.learning.z0), window=0, offset=False)
    return build_estimator(cfg, truth_stiffness)

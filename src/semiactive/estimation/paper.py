"""Algorithm 1 of Wang et al. 2020 as the paper writes it (``learning.variant: paper``).

What the paper specifies, and how each item is read here:

* Cost, eq. (17)/(18): the one-sample cost J(z) = (F - k x - b xdot)^2 of the newest contact
  sample, z = [k, b] in raw units (N/m, N s/m), no window, no offset, no rescaling.
* Gradient, eq. (20): grad J = -2 [x, xdot] (F - k x - b xdot).
* Hessian, eq. (21): the paper prints -2 [[x^2, x xdot], [x xdot, xdot^2]]. That is a sign
  slip: J is a square, its Hessian is +2 phi phi^T (positive semidefinite, rank one), as the
  paper's own assumption "J is strongly convex" and the BFGS secant y = H s (eq. 24, with
  y.s > 0) require. Eq. (23) inherits the slip (a Newton step is z - H^-1 grad). Nothing
  here uses (21) or (23): BFGS only needs the gradient (20); the slip is documented, not
  reproduced.
* Iteration, eqs. (28)-(29): z_(k+1) = z_k + gamma_k d_k with d_k = -B_k^-1 grad J(z_k),
  B_0 = I (the text after eq. 26) and B^-1 updated by eq. (29) for each curvature pair
  (s, y) with y.s > 0, at most ``memory`` pairs (limited memory, two-loop recursion with
  H0 = I fixed, not the usual s.y / y.y scaling).
* Step length: the **weak** Wolfe conditions (30) and (31) with delta1, delta2
  (``weak_wolfe_line_search``), initial trial gamma_0 (``step0``).
* Stop, Algorithm 1 line 1: while ||grad J(z)||_2 > epsilon, on the **raw** gradient (N^2/m
  for the k component, N^2 s/m for b); up to ``max_iterations`` iterations per sample.
* Per sample: the paper's index k runs over iterations and samples at once (eq. 20 takes
  the gradient at z_(k+1) with the sample x_(k+1)). Here every new contact sample starts
  Algorithm 1 on that sample's cost from the previous estimate with B0 = I (Algorithm 1 as
  a function of its inputs). ``carry_memory=True`` is the other reading, B_(k+1) following
  B_k across samples: its pairs from earlier samples' costs are stale and make the steps
  drift along the line of minima (in ``simulate`` of config/balloon.yaml b_hat swings
  between -1.9e5 and 8.4e4 N s/m), so it is not the default; both readings are in the
  open-loop table of docs/estimation-benchmark.md.
* Use: the estimate feeds x_fd = F_d / k every sample (section 5, "x_fd is calculated as
  x_fd = F_d / k_e", Figs. 7, 11, 14): ``Estimate.trusted`` is always True. ``safe_x_fd``
  still clamps k to [learning.k_min, learning.k_max] and replaces k <= 0 by the prior.

Consequence worth knowing (measured in docs/estimation-benchmark.md): the minimiser of a
one-sample cost is the line phi . z = F; each sample moves z onto it along a direction
dominated by the larger regressor. In raw units xdot (0.03 to 0.16 m/s on the balloon)
exceeds x (a few mm) during the impact, so the early samples move b and barely k; k
converges once the transient has died out and phi ~ [x, 0], where the line gives k = F / x.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from semiactive.estimation.estimate import Estimate, EstimatorBase, check_z0
from semiactive.estimation.optimiser import LbfgsResult, LineSearchResult, lbfgs_minimize

__all__ = ["PaperLbfgsEstimator", "sample_cost"]

StepHook = Callable[
    [LineSearchResult, tuple[float, ...], float, tuple[float, ...], list[float]], None
]


def sample_cost(
    x: float, xdot: float, force: float
) -> Callable[[tuple[float, ...]], tuple[float, tuple[float, float]]]:
    """The one-sample cost of eq. (17) and its gradient (20), as ``fun(z) -> (J, grad)``.

    x [m], xdot [m/s], force [N]; z = (k [N/m], b [N s/m]); J [N^2].
    """

    def fun(z: tuple[float, ...]) -> tuple[float, tuple[float, float]]:
        r = force - z[0] * x - z[1] * xdot
        return r * r, (-2.0 * x * r, -2.0 * xdot * r)

    return fun


class PaperLbfgsEstimator(EstimatorBase):
    """Algorithm 1, literal (module docstring), one run per valid contact sample.

    Args (units):
        z0: initial [k N/m, b N s/m] (paper: [1000, 0] simulation, [50, 0] balloon).
        delta1, delta2: weak Wolfe constants, 0 < delta1 <= delta2 < 1 (paper 0.1, 0.5).
        epsilon: tolerance on the raw gradient norm ||grad J||_2 (paper 1e-3, 0.1, 1).
        memory: curvature pairs kept (>= 0). max_iterations: per sample.
        step0: initial trial step gamma_0 of each line search.
        max_evaluations: function evaluations per line search.
        on_step: called as ``on_step(result, z_old, J_old, grad_old, d)`` for every accepted
            step (tests check the Wolfe conditions with it).
        carry_memory: keep the curvature pairs from sample to sample (module docstring).
    """

    def __init__(
        self,
        z0: tuple[float, ...] = (1000.0, 0.0),
        delta1: float = 0.1,
        delta2: float = 0.5,
        epsilon: float = 1e-3,
        memory: int = 5,
        max_iterations: int = 20,
        step0: float = 1.0,
        max_evaluations: int = 100,
        on_step: StepHook | None = None,
        carry_memory: bool = False,
    ) -> None:
        if not 0.0 < delta1 <= delta2 < 1.0:
            raise ValueError("need 0 < delta1 <= delta2 < 1")
        if not epsilon > 0.0:
            raise ValueError("epsilon must be > 0")
        if memory < 0 or max_iterations < 0 or max_evaluations < 1:
            raise ValueError("memory, max_iterations must be >= 0, max_evaluations >= 1")
        if not (math.isfinite(step0) and step0 > 0.0):
            raise ValueError("step0 must be finite and > 0")
        self._z0 = check_z0(z0, False)
        self.delta1, self.delta2, self.epsilon = float(delta1), float(delta2), float(epsilon)
        self.memory, self.max_iterations = int(memory), int(max_iterations)
        self.step0, self.max_evaluations = float(step0), int(max_evaluations)
        self.on_step = on_step
        self.carry_memory = carry_memory
        self.reset()

    def reset(self) -> None:
        self._z = tuple(self._z0)
        self._pairs: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
        self._samples = 0
        self.last: LbfgsResult | None = None  # the last run of Algorithm 1 (diagnostic)
        self._est = Estimate(self._z[0], self._z[1], 0.0, 0, True)

    def _add(self, x: float, xdot: float, force: float) -> Estimate:
        """Run Algorithm 1 on this (valid) sample's cost from the current estimate."""
        self._samples += 1
        res = lbfgs_minimize(
            sample_cost(float(x), float(xdot), float(force)),
            self._z,
            self.delta1,
            self.delta2,
            self.epsilon,
            self.memory,
            self.max_iterations,
            self._pairs,
            1.0,
            self.step0,
            on_step=self.on_step,
            weak=True,
            fixed_h0=True,
            max_evaluations=self.max_evaluations,
        )
        self.last = res
        if all(math.isfinite(v) for v in res.x):
            self._z = res.x
            if self.carry_memory:
                self._pairs = res.pairs
        self._est = Estimate(self._z[0], self._z[1], 0.0, self._samples, True)
        return self._est

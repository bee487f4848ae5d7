"""Our default estimator (``learning.variant: windowed``): Algorithm 1 of Wang et al. 2020
on a windowed, rescaled least-squares cost, warm-started every sample (``LbfgsEstimator``).

It departs from the paper's literal algorithm (``semiactive.estimation.paper``) in three
named ways: the cost sums a window of samples instead of one (eq. 17 has rank one and no
unique minimiser), the variables are rescaled by the diagonal of the Hessian (raw k ~ 1e4
against b ~ 1e1 and x ~ 1e-3 against xdot ~ 1e-2 make the raw problem ill-conditioned), and
the estimate reaches x_fd only once trusted (``semiactive.estimation.estimate``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from semiactive.estimation.estimate import (
    NOISE_FLOOR,
    TRUST_REL,
    TRUST_SAMPLES,
    Estimate,
    EstimatorBase,
    check_z0,
    make_estimate,
    ratio_ok,
)
from semiactive.estimation.lsq import MIN_INFO, RunningSums, conditional_info, spd_solve
from semiactive.estimation.optimiser import dot, lbfgs_minimize

__all__ = ["LbfgsEstimator"]


class LbfgsEstimator(EstimatorBase):
    """The paper's Algorithm 1 on a windowed least-squares cost, warm-started every sample.

    Each ``update`` adds the sample to running sums and runs L-BFGS (``lbfgs_minimize``)
    on J(z) = sum_window (F_i - k x_i - b xdot_i [- c])^2, starting from the previous z.
    J and its gradient cost O(1) per evaluation whatever the window (sums of phi phi^T,
    phi F, F^2; a finite window subtracts the sample leaving a ring buffer and re-sums the
    buffer once per wrap against rounding drift).

    Scaling: the optimisation runs in u_j = z_j sqrt(A_jj) (A = sum phi phi^T over the
    window), i.e. preconditioned by the diagonal of the Hessian 2A; the scaled Hessian
    is 2C with C the correlation matrix of the regressors, so its conditioning no longer
    depends on x ~ 1e-3 m versus xdot ~ 1e-2 m/s versus k ~ 1e4. H0 = 0.5 I (the exact
    inverse of the scaled Hessian's diagonal) while the memory is empty.

    epsilon [N] is compared against ||grad_u J||_2, the gradient in these scaled
    variables: component j is 2 sum(phi_j r_i) / sqrt(sum phi_j^2) with residuals r_i, a
    force (|component| <= 2 sqrt(J)). At termination the optimisation error is at most
    epsilon / (2 lambda_min(C)) in scaled units, while the statistical error of the fit is
    ~sigma_F sqrt([C^-1]_jj) in the same units: epsilon << 2 sigma_F makes the
    optimisation error negligible against the noise, whatever the sample count. The
    paper's 1e-3 (simulation) is; its 0.1 (balloon) and 1 (plate) leave an optimisation
    error comparable to or larger than a 0.05 N sensor's statistical error.

    Memory: with ``keep_memory`` the curvature pairs survive between samples; the y of a
    stored step s is re-evaluated on the current cost (y = grad J(z + s) - grad J(z) =
    2 A s, O(1) from the sums), as the overlap pairs of multi-batch L-BFGS (Berahas &
    Takac 2020), so that one iteration usually suffices per sample. Pairs with
    y.s <= 0 are skipped (refreshed pairs also when y.s <= 1e-12 |s| |y|, zero to
    rounding). The line search is strong Wolfe (``wolfe_line_search``) with
    delta1 (sufficient decrease, eq. 30) and delta2 (curvature, eq. 31).

    Excitation gating (window = all samples since reset when ``window=0``): b is
    estimated only while (a) the window's rms velocity sqrt(sum xdot^2 / n) >=
    ``gate_xdot`` and (b) for a finite window of >= 2 samples, the window's conditional
    information about b, 1 / [A^-1]_bb, is >= ``gate_fraction`` times the largest value
    it has had since reset. Otherwise b is frozen at its current value and only k (, c)
    are fitted with b fixed. With ``offset``, k is likewise frozen while the window's
    standard deviation of x is below ``gate_x`` or its conditional information fails (b)
    (steady contact cannot separate k from c). (a) keeps regressor noise from
    attenuating b (set gate_xdot a few times above the velocity noise; a central
    difference of position noise sigma_x at rate f_s has sigma_v = 0.71 sigma_x f_s);
    (b) keeps the estimate from the best-excited window once the transient has left it
    (it is vacuous for window=0, whose information never decreases). A frozen b is
    re-estimated when a new transient brings the information back.

    Args (units):
        z0: initial [k N/m, b N s/m(, c N)].
        delta1, delta2: Wolfe constants, 0 < delta1 <= delta2 < 1 (paper: 0.1, 0.5).
        epsilon: scaled-gradient tolerance [N] (above).
        window: 0 = all samples since reset; N = the last N samples; 1 = a single-sample
            cost in scaled variables (rank one: its minimiser is a line, never trusted; the
            paper's Algorithm 1 as written is ``semiactive.estimation.paper``).
        memory: L-BFGS pairs kept. max_iterations: per sample.
        offset: also estimate c = -k x0. gate_xdot [m/s], gate_x [m], gate_fraction:
            gating above.
        step0: initial step length gamma_0. trust_samples, trust_rel, noise_floor [N]:
            trust rule (module docstring). keep_memory: as above.
    """

    def __init__(
        self,
        z0: Sequence[float] = (1000.0, 0.0),
        delta1: float = 0.1,
        delta2: float = 0.5,
        epsilon: float = 1e-3,
        window: int = 0,
        memory: int = 5,
        max_iterations: int = 20,
        offset: bool = False,
        gate_xdot: float = 2e-3,
        gate_x: float = 5e-5,
        gate_fraction: float = 0.5,
        step0: float = 1.0,
        trust_samples: int = TRUST_SAMPLES,
        trust_rel: float = TRUST_REL,
        noise_floor: float = NOISE_FLOOR,
        keep_memory: bool = True,
    ) -> None:
        if not 0.0 < delta1 <= delta2 < 1.0:
            raise ValueError("need 0 < delta1 <= delta2 < 1")
        if not epsilon > 0.0:
            raise ValueError("epsilon must be > 0")
        if window < 0 or memory < 0 or max_iterations < 0:
            raise ValueError("window, memory, max_iterations must be >= 0")
        self._z0 = check_z0(z0, offset)
        self.delta1, self.delta2, self.epsilon = float(delta1), float(delta2), float(epsilon)
        self.window, self.memory, self.max_iterations = int(window), int(memory), max_iterations
        self.offset = offset
        self.gate_xdot, self.gate_x = float(gate_xdot), float(gate_x)
        self.gate_fraction = float(gate_fraction)
        self.step0 = float(step0)
        self.trust_samples, self.trust_rel = int(trust_samples), float(trust_rel)
        self.noise_floor = float(noise_floor)
        self.keep_memory = keep_memory
        self._sums = RunningSums(offset)
        self.reset()

    def reset(self) -> None:
        self._sums.clear()
        self._ring: list[tuple[float, float, float]] = []
        self._head = 0
        self._z = list(self._z0)
        self._mem: list[list[float]] = []  # raw steps s (length p), oldest first
        self._samples = 0
        self._trusted = False
        self._best_info = [0.0, 0.0]
        self.iterations = 0  # L-BFGS iterations in the last update (diagnostic)
        self.b_free = False  # b estimated in the last update (diagnostic)
        self._est = make_estimate(self._z, self.offset, 0, False)

    def _push(self, x: float, v: float, f: float) -> None:
        sums = self._sums
        w = self.window
        if w == 0:
            sums.add(x, v, f)
            return
        ring = self._ring
        if len(ring) < w:
            ring.append((x, v, f))
            sums.add(x, v, f)
            return
        ox, ov, of = ring[self._head]
        ring[self._head] = (x, v, f)
        self._head += 1
        if self._head == w:
            self._head = 0
            sums.clear()
            for s in ring:
                sums.add(*s)
        else:
            sums.add(ox, ov, of, -1.0)
            sums.add(x, v, f)

    def _informed(self, j: int) -> bool:
        """Finite windows: conditional information of z_j >= gate_fraction * its maximum."""
        if self.window < 2:
            return True
        info = conditional_info(self._sums.matrix(), j)
        best = self._best_info[j]
        if info > best:
            self._best_info[j] = info
        return info >= self.gate_fraction * best

    def _free(self) -> list[int]:
        s = self._sums
        n = s.n
        free = []
        if s.xx > MIN_INFO:
            if not self.offset:
                free.append(0)
            elif n >= 2:
                mean = s.x / n
                if s.xx / n - mean * mean >= self.gate_x * self.gate_x and self._informed(0):
                    free.append(0)
        if s.vv > MIN_INFO and s.vv >= n * self.gate_xdot * self.gate_xdot and self._informed(1):
            free.append(1)
        if self.offset:
            free.append(2)
        return free

    def _add(self, x: float, xdot: float, force: float) -> Estimate:
        self._samples += 1
        self._push(float(x), float(xdot), float(force))
        free = self._free()
        self.b_free = 1 in free
        self.iterations = 0
        if free:
            self._solve(free)
        if not self._trusted and 0 in free:
            self._trusted = self._trust(free)
        self._est = make_estimate(self._z, self.offset, self._samples, self._trusted)
        return self._est

    def _solve(self, free: list[int]) -> None:
        a = self._sums.matrix()
        rv = self._sums.vector()
        z = self._z
        p = len(z)
        nf = len(free)
        dsc = [1.0 / math.sqrt(a[j][j]) for j in free]  # z_j = dsc * u_j
        # half-gradient at the warm start, free rows: A z - r
        q = []
        for i, j in enumerate(free):
            row = a[j]
            acc = -rv[j]
            for m in range(p):
                acc += row[m] * z[m]
            q.append(acc * dsc[i])
        qm = [
            [a[fi][fj] * dsc[i] * dsc[k] for k, fj in enumerate(free)] for i, fi in enumerate(free)
        ]
        g0 = tuple([2.0 * v for v in q])
        eps = self.epsilon
        if dot(g0, g0) < eps * eps:
            return

        # J(z_ref + D u) - J(z_ref) = u.(2q + Q u);  grad_u = 2 (q + Q u)
        if nf == 1:
            q0, c00 = q[0], qm[0][0]

            def fun(u: Sequence[float]) -> tuple[float, tuple[float, ...]]:
                h = c00 * u[0]
                return u[0] * (2.0 * q0 + h), (2.0 * (q0 + h),)
        elif nf == 2:
            q0, q1 = q
            (c00, c01), (_, c11) = qm

            def fun(u: Sequence[float]) -> tuple[float, tuple[float, ...]]:
                u0, u1 = u
                h0 = c00 * u0 + c01 * u1
                h1 = c01 * u0 + c11 * u1
                return (
                    u0 * (2.0 * q0 + h0) + u1 * (2.0 * q1 + h1),
                    (2.0 * (q0 + h0), 2.0 * (q1 + h1)),
                )
        else:

            def fun(u: Sequence[float]) -> tuple[float, tuple[float, ...]]:
                h = [dot(row, u) for row in qm]
                return (
                    sum(u[i] * (2.0 * q[i] + h[i]) for i in range(nf)),
                    tuple([2.0 * (q[i] + h[i]) for i in range(nf)]),
                )

        pairs = []
        if self.keep_memory and nf == 2:
            f0_, f1_ = free
            d0, d1 = dsc
            for s_raw in self._mem:
                u0, u1 = s_raw[f0_] / d0, s_raw[f1_] / d1
                y0 = 2.0 * (c00 * u0 + c01 * u1)
                y1 = 2.0 * (c01 * u0 + c11 * u1)
                ys = u0 * y0 + u1 * y1
                if ys > 1e-12 * math.sqrt((u0 * u0 + u1 * u1) * (y0 * y0 + y1 * y1)):
                    pairs.append(((u0, u1), (y0, y1)))
        elif self.keep_memory:
            for s_raw in self._mem:
                su = tuple([s_raw[j] / dsc[i] for i, j in enumerate(free)])
                y = tuple([2.0 * dot(row, su) for row in qm])
                if dot(su, y) > 1e-12 * math.sqrt(dot(su, su) * dot(y, y)):
                    pairs.append((su, y))
        res = lbfgs_minimize(
            fun,
            (0.0,) * nf,
            self.delta1,
            self.delta2,
            eps,
            self.memory,
            self.max_iterations,
            pairs,
            0.5,
            self.step0,
            0.0,
            g0,
        )
        self.iterations = res.iterations
        znew = list(z)
        for i, j in enumerate(free):
            znew[j] = z[j] + dsc[i] * res.x[i]
        if all(math.isfinite(v) for v in znew):
            self._z = znew
            if self.keep_memory:
                mem = []
                for su, _ in res.pairs:
                    s_raw = [0.0] * p
                    for i, j in enumerate(free):
                        s_raw[j] = su[i] * dsc[i]
                    mem.append(s_raw)
                self._mem = mem
        else:  # pragma: no cover - guarded by sample limits
            self._mem = []

    def _trust(self, free: list[int]) -> bool:
        s = self._sums
        n = s.n
        nf = len(free)
        if n < self.trust_samples or n <= nf:
            return False
        a = s.matrix()
        af = [[a[i][j] for j in free] for i in free]
        sol = spd_solve(af, [0.0] * nf)
        if sol is None:
            return False
        s2 = max(s.cost(self._z) / (n - nf), self.noise_floor**2)
        return ratio_ok(self._z[0], s2 * sol[1][0], self.trust_rel)


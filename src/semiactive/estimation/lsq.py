"""Least-squares building blocks on running sums (n <= 3 parameters, plain floats).

For phi = [x, xdot(, 1)] the normal-equation sums A = sum phi phi^T, r = sum phi F and
sum F^2 give the windowed cost J(z) = sum (F_i - phi_i . z)^2 = F.F - 2 z.r + z.A z in O(1)
whatever the number of samples (``RunningSums``); ``spd_solve`` solves A z = r by a
Jacobi-scaled Cholesky factorisation and returns diag(A^-1) for the trust rule.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from semiactive.numeric.elementwise import SCALAR, Elementwise, elementwise

__all__ = ["MIN_INFO", "PIVOT", "RunningSums", "add_sample", "chol_scaled", "conditional_info",
           "spd_solve"]

MIN_INFO = 1e-24
"""A parameter with sum(phi_j^2) below this carries no information."""
PIVOT = 1e-12
"""Relative Cholesky pivot: smaller means (numerically) rank deficient."""


def chol_scaled(m: list[list[float]]) -> tuple[list[list[float]], list[float]] | None:
    """Jacobi-scaled Cholesky of a symmetric matrix.

    Returns (L, scale) with diag(scale) M diag(scale) = L L^T, or None when M is not
    (numerically) positive definite.
    """
    n = len(m)
    sc = []
    for i in range(n):
        mii = m[i][i]
        if not mii > MIN_INFO:
            return None
        sc.append(1.0 / math.sqrt(mii))
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            v = m[i][j] * sc[i] * sc[j]
            for p in range(j):
                v -= low[i][p] * low[j][p]
            if i == j:
                if not v > PIVOT:
                    return None
                low[i][i] = math.sqrt(v)
            else:
                low[i][j] = v / low[j][j]
    return low, sc


def spd_solve(m: list[list[float]], rhs: list[float]) -> tuple[list[float], list[float]] | None:
    """Solve M z = rhs for SPD M (n <= 3). Returns (z, diag(M^-1)) or None if singular."""
    ch = chol_scaled(m)
    if ch is None:
        return None
    low, sc = ch
    n = len(m)
    w = [0.0] * n
    for i in range(n):
        v = rhs[i] * sc[i]
        for p in range(i):
            v -= low[i][p] * w[p]
        w[i] = v / low[i][i]
    z = [0.0] * n
    for i in reversed(range(n)):
        v = w[i]
        for p in range(i + 1, n):
            v -= low[p][i] * z[p]
        z[i] = v / low[i][i]
    z = [z[i] * sc[i] for i in range(n)]
    # diag of M^-1 = sc_i^2 * sum_k (L^-1)_{k i}^2
    inv = [[0.0] * n for _ in range(n)]
    for j in range(n):
        inv[j][j] = 1.0 / low[j][j]
        for i in range(j + 1, n):
            v = 0.0
            for p in range(j, i):
                v -= low[i][p] * inv[p][j]
            inv[i][j] = v / low[i][i]
    dinv = [sc[i] * sc[i] * sum(inv[k][i] ** 2 for k in range(i, n)) for i in range(n)]
    return z, dinv


@elementwise
def add_sample(s, mask, x, v, f, w: float = 1.0, xp: Elementwise = SCALAR) -> None:
    """Add (``w = 1``) or remove (``w = -1``) the sample (x, v, f) to the running sums ``s``
    where ``mask`` holds. Elementwise: floats, or arrays of one shape (one trial each)."""
    wm = xp.where(mask, w, 0.0)
    x = xp.where(mask, x, 0.0)
    v = xp.where(mask, v, 0.0)
    f = xp.where(mask, f, 0.0)
    s.n = s.n + xp.where(mask, 1 if w > 0 else -1, 0)
    wx, wv = wm * x, wm * v
    s.xx = s.xx + wx * x
    s.xv = s.xv + wx * v
    s.vv = s.vv + wv * v
    s.x = s.x + wx
    s.v = s.v + wv
    s.xf = s.xf + wx * f
    s.vf = s.vf + wv * f
    s.f = s.f + wm * f
    s.ff = s.ff + wm * f * f


class RunningSums:
    """Running sums of phi phi^T, phi F, F^2 with phi = [x, xdot(, 1)]: floats, or (``n``
    given) arrays of n trials' sums."""

    __slots__ = ("offset", "size", "n", "xx", "xv", "vv", "x", "v", "xf", "vf", "f", "ff")

    def __init__(self, offset: bool, n: int | None = None) -> None:
        self.offset = offset
        self.size = n
        self.clear()

    def clear(self) -> None:
        if self.size is None:
            self.n = 0
            self.xx = self.xv = self.vv = self.x = self.v = 0.0
            self.xf = self.vf = self.f = self.ff = 0.0
            return
        self.n = np.zeros(self.size, dtype=np.int64)
        for name in ("xx", "xv", "vv", "x", "v", "xf", "vf", "f", "ff"):
            setattr(self, name, np.zeros(self.size))

    def add(self, x: float, v: float, f: float, w: float = 1.0) -> None:
        """Add (w = 1) or remove (w = -1) one sample (one trial's sums)."""
        add_sample.scalar(self, True, x, v, f, w)

    def matrix(self) -> list[list[float]]:
        if self.offset:
            return [
                [self.xx, self.xv, self.x],
                [self.xv, self.vv, self.v],
                [self.x, self.v, float(self.n)],
            ]
        return [[self.xx, self.xv], [self.xv, self.vv]]

    def vector(self) -> list[float]:
        if self.offset:
            return [self.xf, self.vf, self.f]
        return [self.xf, self.vf]

    def cost(self, z: Sequence[float]) -> float:
        """J(z) = sum (F - phi.z)^2 (>= 0 up to rounding)."""
        a = self.matrix()
        r = self.vector()
        p = len(r)
        j = self.ff
        for i in range(p):
            j -= 2.0 * z[i] * r[i]
            for m in range(p):
                j += z[i] * a[i][m] * z[m]
        return max(j, 0.0)


def conditional_info(a: list[list[float]], j: int) -> float:
    """1 / [A^-1]_jj: information about z_j given the other parameters (0 if none)."""
    p = len(a)
    o = [i for i in range(p) if i != j]
    if p == 2:
        m = a[o[0]][o[0]]
        return a[j][j] - (a[j][o[0]] ** 2 / m if m > MIN_INFO else 0.0)
    (i0, i1) = o
    pp, qq, rr = a[i0][i0], a[i0][i1], a[i1][i1]
    u, w = a[j][i0], a[j][i1]
    det = pp * rr - qq * qq
    if not det > PIVOT * pp * rr:
        return 0.0
    return a[j][j] - (rr * u * u - 2.0 * qq * u * w + pp * w * w) / det


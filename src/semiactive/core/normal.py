"""Surface normal estimation from the measured force direction and the travelled path (pure).

On a frictionless surface the reaction on the tool is ``-F n``: its direction is the normal.
Friction adds a force along the sliding direction, which tilts the measured force by
``atan(mu)`` (17 deg at mu = 0.3). The tool slides *in* the surface, so the path of the
surface point under it is tangent to the surface: removing from the measured force its
component along that path leaves only the normal part, whatever the friction. Frames: base;
forces [N] (the force the surface applies to the tool), positions [m].

* The path direction is the chord from the surface point of an earlier cycle to the current
  one. The surface point is the TCP minus the depth along the normal, the depth being the
  magnitude of the push over the learned stiffness: without that correction the normal
  loop's own motion tilts the chord. The magnitude depends on no estimate; friction makes it
  read ``sqrt(1 + mu^2)`` too deep, a fixed factor on depth *changes* (a depth from the
  force along the estimate, or with friction removed, closes a loop through friction: its
  gain is ``mu depth / L``, and it rang or diverged in simulation at mu >= 0.2). The chord's
  raw direction is used: projecting it off the current estimate would make every estimate a
  fixed point.
* Chord length: :data:`CHORD_GAIN` times the measured friction ratio times the depth, at
  least :data:`CHORD` and at most :data:`CHORD_MAX`; a longer chord averages out the normal
  loop's transients where friction makes the force sensitive to them (measured in
  simulation, 10 deg plate, 20 mm/s: the estimate within 0.5 deg of the normal at mu = 0 to
  0.5; a fixed 2 mm chord let it swing 17 deg at mu = 0.5).
* On a curved surface the chord is a secant: it is parallel to the tangent at its midpoint,
  so the estimate lags by half a chord (0.9 deg for 4 mm on a 130 mm radius).
* The direction is filtered (first order, time constant ``tau``, on the unit sphere) and
  updated only on a loaded contact (normal force above ``min_force``) and, while sliding,
  only once a chord exists.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

#: travel [m] a chord must span before it is used as the tangent direction
CHORD = 4e-3
#: longest chord [m]
CHORD_MAX = 0.02
#: chord length per (friction ratio x depth) (module docstring)
CHORD_GAIN = 2.0
#: positions kept to find the chord
HISTORY = 256


def tilt_deg(a, b) -> float:
    """Angle [deg] between unit vectors ``a`` and ``b``."""
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    return math.degrees(math.acos(c))


class NormalEstimator:
    """axis: the approach axis (unit, base frame), the estimate's start; tau [s]; period:
    the control period [s]; min_force [N]: the normal force below which the direction is not
    trusted.

    ``update(...)`` once per cycle; ``normal`` is the current unit inward normal."""

    def __init__(self, axis, tau: float, period: float, min_force: float) -> None:
        a = np.asarray(axis, dtype=float)
        self.normal = a / np.linalg.norm(a)
        self.alpha = 1.0 - math.exp(-period / tau)
        self.min_force = min_force
        self.chord = CHORD
        self._pos: deque[tuple[np.ndarray, float]] = deque(maxlen=HISTORY)

    def tangent(self, position, depth: float) -> np.ndarray | None:
        """Unit direction of the recent travel of the *surface point* under the tool (the
        newest chord of at least ``self.chord``), or None when the tool has not slid that far.
        ``depth`` [m]: the current penetration; the tool sits ``depth`` below the surface
        along the normal, so the surface point moved by ``dp - d(depth) n``."""
        p = np.asarray(position, dtype=float)
        for q, dq in reversed(self._pos):
            d = (p - q) - (depth - dq) * self.normal
            n = float(np.linalg.norm(d))
            if n >= self.chord:
                return d / n
        return None

    def update(self, force, position, loaded: bool, sliding: bool = False,
               stiffness: float = math.inf) -> np.ndarray:
        """One cycle: ``force`` on the tool (3,) [N] and TCP ``position`` (3,) [m], base frame;
        ``loaded``: in contact with a valid sample; ``sliding``: the tool is moving along
        the path (only then is its travel a tangent: at the impact it moves along the
        approach axis, which is no tangent of a tilted surface); ``stiffness`` [N/m]: the
        contact's (learned) stiffness, which turns a change of normal force into a change of
        depth."""
        p = np.asarray(position, dtype=float)
        if not sliding:
            self._pos.clear()
        push = -np.asarray(force, dtype=float)  # the push the tool feels into the surface
        f_n = float(push @ self.normal)
        loaded = loaded and bool(np.all(np.isfinite(push))) and f_n >= self.min_force
        if not loaded:
            if sliding:
                self._pos.append((p, self._depth(float(np.linalg.norm(push)), stiffness)))
            return self.normal
        g, t = push, None
        if sliding:
            # the depth from the magnitude of the push: it does not depend on any estimate
            # (a depth from the force along the estimate, or with friction removed along
            # the chord, closes a loop through friction that rang in simulation); with
            # friction it reads sqrt(1 + mu^2) too deep, a fixed factor on depth changes
            depth = self._depth(float(np.linalg.norm(push)), stiffness)
            f_t = push - f_n * self.normal
            ratio = float(np.linalg.norm(f_t)) / f_n  # ~ mu while sliding
            self.chord = min(CHORD_MAX, max(CHORD, CHORD_GAIN * ratio * depth))
            t = self.tangent(p, depth)
            if t is not None:
                g = push - (push @ t) * t
            self._pos.append((p, depth))
        n = float(np.linalg.norm(g))
        # sliding without a chord yet, friction already pulls: no update until one is seen
        if n > 0.0 and (t is not None or not sliding):
            mixed = self.normal + self.alpha * (g / n - self.normal)
            self.normal = mixed / np.linalg.norm(mixed)
        return self.normal

    @staticmethod
    def _depth(f_n: float, stiffness: float) -> float:
        """Depth [m] at normal force ``f_n`` [N] and ``stiffness`` [N/m] (0 if unknown)."""
        return f_n / stiffness if stiffness > 0.0 and math.isfinite(f_n) else 0.0

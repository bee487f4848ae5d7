"""The tangential path of a slide trial and its timing (pure: numbers in, numbers out).

Frames. The *task frame* has its z along ``robot.axis`` (the approach axis, the direction
the tool pushes) and its x along ``slide.x_axis`` made perpendicular to z; y = z x x. A path
is a polyline of points in the task frame's x-y plane [m], relative to where the tool first
touched the surface. Along it, the reference moves with a trapezoidal speed profile
(``slide.accel`` up to ``slide.speed``, down to rest at the end; a triangle when the path is
too short to cruise).

Shapes (``slide.path``): ``line`` (``length`` along ``heading_deg``), ``arc`` (a circular arc
of ``arc_radius``, positive turning left, sweeping ``arc_angle_deg``, starting along
``heading_deg``; drawn as chords of at most 1 deg), ``waypoints`` (straight segments through
the given points, starting at the contact point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: largest angle [deg] one chord of an arc path spans
ARC_STEP_DEG = 1.0


def task_frame(axis, x_hint) -> np.ndarray:
    """Rows x, y, z of the task frame in base coordinates (3, 3): z = unit ``axis``, x =
    ``x_hint`` without its z part, normalised, y = z x x."""
    z = np.asarray(axis, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_hint, dtype=float)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    return np.array([x, np.cross(z, x), z])


def path_points(slide) -> np.ndarray:
    """The polyline (n, 2) [m] in the task plane that ``slide`` (a ``SlideConfig``) names,
    starting at the origin (the contact point)."""
    h = math.radians(slide.heading_deg)
    if slide.path == "line":
        return np.array([[0.0, 0.0], [slide.length * math.cos(h), slide.length * math.sin(h)]])
    if slide.path == "arc":
        r = slide.arc_radius
        sweep = math.radians(slide.arc_angle_deg)
        n = max(1, math.ceil(slide.arc_angle_deg / ARC_STEP_DEG))
        phi = np.linspace(0.0, sweep, n + 1) * math.copysign(1.0, r)
        # centre to the left of the heading for r > 0; start on the circle at the origin
        c = abs(r) * np.array([-math.sin(h), math.cos(h)]) * math.copysign(1.0, r)
        start = -c
        rot = np.stack([np.cos(phi), -np.sin(phi), np.sin(phi), np.cos(phi)], axis=1)
        pts = np.stack([rot[:, 0] * start[0] + rot[:, 1] * start[1],
                        rot[:, 2] * start[0] + rot[:, 3] * start[1]], axis=1) + c
        pts[0] = 0.0
        return pts
    if slide.path == "waypoints":
        return np.vstack([[0.0, 0.0], np.asarray(slide.waypoints, dtype=float)])
    raise ValueError(f"slide.path: no path for {slide.path!r}")


def profile(t: float, length: float, speed: float, accel: float) -> tuple[float, float, float]:
    """Arc length [m], its rate [m/s] and acceleration [m/s^2] at ``t`` [s] of a rest-to-rest
    trapezoid over ``length`` [m] (cruise ``speed``, ramps at ``accel``)."""
    if length <= 0.0:
        return 0.0, 0.0, 0.0
    t_a = speed / accel
    if accel * t_a * t_a > length:  # triangle: never reaches the cruise speed
        t_a = math.sqrt(length / accel)
        speed = accel * t_a
    t_c = (length - accel * t_a * t_a) / speed
    total = 2.0 * t_a + t_c
    t = min(max(t, 0.0), total)
    if t < t_a:
        return 0.5 * accel * t * t, accel * t, accel
    if t < t_a + t_c:
        return 0.5 * accel * t_a * t_a + speed * (t - t_a), speed, 0.0
    r = total - t
    if r <= 0.0:
        return length, 0.0, 0.0
    return length - 0.5 * accel * r * r, accel * r, -accel


def profile_duration(length: float, speed: float, accel: float) -> float:
    """How long [s] :func:`profile` takes to cover ``length``."""
    if length <= 0.0:
        return 0.0
    t_a = speed / accel
    if accel * t_a * t_a > length:
        return 2.0 * math.sqrt(length / accel)
    return 2.0 * t_a + (length - accel * t_a * t_a) / speed


@dataclass(frozen=True)
class Path:
    """A polyline path with its timing. points (n, 2) [m], task plane; speed [m/s]; accel
    [m/s^2]."""

    points: np.ndarray
    speed: float
    accel: float

    @cached_property
    def cumulative(self) -> np.ndarray:
        """Arc length [m] at each point (computed once: the reference reads it every cycle)."""
        d = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(d)])

    @cached_property
    def length(self) -> float:
        return float(self.cumulative[-1])

    @cached_property
    def duration(self) -> float:
        return profile_duration(self.length, self.speed, self.accel)

    def point_at(self, arc: float) -> np.ndarray:
        """The point (2,) [m] at arc length ``arc`` [m] (clamped to the path)."""
        cum = self.cumulative
        arc = min(max(arc, 0.0), float(cum[-1]))
        i = int(np.searchsorted(cum, arc, side="right")) - 1
        i = min(max(i, 0), len(cum) - 2)
        seg = cum[i + 1] - cum[i]
        w = (arc - cum[i]) / seg if seg > 0.0 else 0.0
        return self.points[i] + w * (self.points[i + 1] - self.points[i])

    def reference(self, t: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s] and acceleration [m/s^2] (each (2,), task plane) of the
        reference ``t`` [s] after the slide began; the derivatives are central differences
        over ``dt`` [s] (exact on straight segments, the chord's turn at a vertex)."""
        length = self.length

        def at(tt: float) -> np.ndarray:
            return self.point_at(profile(tt, length, self.speed, self.accel)[0])

        p0, pm, pp = at(t), at(t - dt), at(t + dt)
        return p0, (pp - pm) / (2.0 * dt), (pp - 2.0 * p0 + pm) / (dt * dt)


def path_from_config(slide) -> Path:
    """The :class:`Path` of a ``SlideConfig`` (``path`` not ``none``)."""
    return Path(path_points(slide), float(slide.speed), float(slide.accel))

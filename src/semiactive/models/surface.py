"""Surface geometry and friction of the environment, shared by the simulator and the mock.

A surface answers one question for a tool tip at ``p`` (base frame [m]): how deep is it
inside, and along which direction does the surface push it back. ``penetration(p)`` returns
``(x, n)``: ``x`` [m] the depth below the undeformed surface (``x > 0`` inside, negative
outside: the distance to it), ``n`` the unit *inward* normal at the closest surface point
(the direction the tool pushes to go deeper; the reaction acts along ``-n``). The contact
model (:mod:`semiactive.models.environment`) turns ``x`` and its rate ``n . v`` into the
normal force; :class:`Friction` adds the tangential force.

Shapes (``environment.shape``):

* :class:`Plane` -- a flat surface through ``point`` with inward normal ``normal`` (a tilted
  plate when ``normal`` is not the approach axis). Batch-capable: ``p`` may be (3, N).
* :class:`Sphere` -- a ball of ``radius`` about ``center``, touched from outside (a balloon).
* :class:`Cylinder` -- a cylinder of ``radius`` about the line through ``point`` along
  ``direction``, touched from outside.

Simplification: the tool is a point at the TCP; a curved surface deforms as a Kelvin-Voigt or
Hunt-Crossley contact along the local normal (no Hertzian area growth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np


def unit(v) -> np.ndarray:
    """``v / |v|`` as a float array; ValueError for a zero or non-finite vector."""
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"not a direction: {list(a)}")
    return a / n


class Surface(Protocol):
    def penetration(self, p) -> tuple[object, np.ndarray]:
        """Depth [m] (> 0 inside) and unit inward normal at tool position ``p`` [m]."""
        ...


@dataclass(frozen=True)
class Plane:
    """point: on the undeformed surface [m]; normal: unit inward normal (base frame)."""

    point: np.ndarray
    normal: np.ndarray

    def penetration(self, p):
        p = np.asarray(p, dtype=float)
        sp = np.asarray(self.point).reshape((3,) + (1,) * (p.ndim - 1))
        x = np.asarray(self.normal) @ (p - sp)
        return (float(x) if p.ndim == 1 else x), np.asarray(self.normal)


@dataclass(frozen=True)
class Sphere:
    """center [m], radius [m]; the tool touches it from outside."""

    center: np.ndarray
    radius: float

    def penetration(self, p):
        d = np.asarray(self.center) - np.asarray(p, dtype=float)
        r = float(np.linalg.norm(d))
        if r == 0.0:  # at the centre: any direction; keep the last sensible one
            return self.radius, np.array([0.0, 0.0, -1.0])
        return self.radius - r, d / r


@dataclass(frozen=True)
class Cylinder:
    """point: on the axis [m]; direction: unit axis direction; radius [m]; touched from
    outside."""

    point: np.ndarray
    direction: np.ndarray
    radius: float

    def penetration(self, p):
        a = np.asarray(self.direction)
        d = np.asarray(self.point) - np.asarray(p, dtype=float)
        d = d - (d @ a) * a  # toward the axis, perpendicular to it
        r = float(np.linalg.norm(d))
        if r == 0.0:
            return self.radius, np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 \
                else np.cross(a, [0.0, 1.0, 0.0])
        return self.radius - r, d / r


@dataclass(frozen=True)
class Friction:
    """Tangential force of a sliding contact: Coulomb ``mu F_n`` plus viscous
    ``viscous |v_t|`` [N s/m], opposing the tangential velocity ``v_t`` [m/s]. The Coulomb
    part is regularised as ``mu F_n tanh(|v_t| / v_slip)`` (``v_slip`` [m/s]): a speedL robot
    is position-stiff, so stiction changes nothing the robot does; it only sets the force the
    sensor reads at rest, and a smooth model keeps that force well defined."""

    mu: float = 0.0
    viscous: float = 0.0
    v_slip: float = 1e-3

    @property
    def active(self) -> bool:
        return self.mu > 0.0 or self.viscous > 0.0

    def force(self, f_normal: float, v_t: np.ndarray) -> np.ndarray:
        """Friction force on the tool [N] (3,), base frame, for normal force ``f_normal`` [N]
        (>= 0) and tangential velocity ``v_t`` [m/s] (3,)."""
        speed = float(np.linalg.norm(v_t))
        if speed == 0.0 or f_normal <= 0.0:
            return np.zeros(3)
        mag = self.mu * f_normal * math.tanh(speed / self.v_slip) + self.viscous * speed
        return -mag * (np.asarray(v_t) / speed)


def make_surface(env, axis: np.ndarray, surface_point: np.ndarray) -> Surface:
    """The surface named by ``environment.shape``, placed so that the approach along ``axis``
    (unit, base frame) from the start pose first touches it at ``surface_point`` [m].

    plane: through ``surface_point`` with inward normal ``environment.normal`` (default
    ``axis``); sphere: centre ``radius`` beyond ``surface_point`` along ``axis``; cylinder:
    its axis ``environment.cylinder_axis`` (made perpendicular to ``axis``) through the point
    ``radius`` beyond ``surface_point``."""
    axis = unit(axis)
    point = np.asarray(surface_point, dtype=float)
    if env.shape == "plane":
        normal = axis if env.normal is None else unit(env.normal)
        return Plane(point, normal)
    if env.shape == "sphere":
        return Sphere(point + env.radius * axis, float(env.radius))
    if env.shape == "cylinder":
        d = np.asarray(env.cylinder_axis, dtype=float)
        d = unit(d - (d @ axis) * axis)
        return Cylinder(point + env.radius * axis, d, float(env.radius))
    raise ValueError(f"environment.shape: unknown {env.shape!r}")

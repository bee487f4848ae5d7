"""The work cell a configuration describes: one builder for the simulator, the batch
simulator and the mock controller.

The TCP starts ``robot.start_distance`` [m] before the surface along ``robot.axis`` (a unit
vector, normalised when the config is loaded), at :data:`~semiactive.models.robot.START_POSITION`
(base frame [m]); the surface (``environment.shape``, with ``environment.normal`` etc.) is
placed so that the approach along the axis first touches it there; the contact model is
``environment.model`` with ``environment.stiffness`` (or the ``stiffness`` given: an array makes
one robot per element, ticked together) and the friction ``environment.friction`` /
``viscous_friction``.
"""

from __future__ import annotations

import numpy as np

from semiactive.models.environment import make_contact_model
from semiactive.models.robot import START_POSITION, SpeedLRobot, WorkCell, start_pose_above
from semiactive.models.surface import Friction, make_surface

__all__ = ["contact_axis", "surface_point", "work_cell"]


def contact_axis(cfg) -> np.ndarray:
    """``robot.axis`` as an array (3,), base frame (unit: the config normalises it)."""
    return np.asarray(cfg.robot.axis, dtype=float)


def surface_point(cfg) -> np.ndarray:
    """Where the approach along the axis meets the undeformed surface [m], base frame."""
    return np.asarray(START_POSITION, dtype=float) + cfg.robot.start_distance * contact_axis(cfg)


def work_cell(cfg, stiffness=None, orientation=None) -> WorkCell:
    """The configured work cell. ``stiffness``: the wall's (``environment.stiffness`` units;
    default the configured one); an array (N,) gives N robots with (6, N) pose and speed
    (a flat wall only: the batch simulator). ``orientation``: the start pose's rotation vector
    [rad] (default zero; the mock points the tool along the axis)."""
    env = cfg.environment
    axis = contact_axis(cfg)
    point = surface_point(cfg)
    k = env.stiffness if stiffness is None else stiffness
    contact = make_contact_model(env.model, k, env.damping, env.exponent)
    pose = start_pose_above(axis, point, cfg.robot.start_distance, orientation)
    if np.ndim(k):
        n = np.size(k)
        robot = SpeedLRobot(pose=np.repeat(pose[:, None], n, axis=1), speed=np.zeros((6, n)),
                            target=np.zeros((6, n)))
    else:
        robot = SpeedLRobot(pose=pose)
    return WorkCell(robot, contact, axis, point, make_surface(env, axis, point),
                    Friction(env.friction, env.viscous_friction))

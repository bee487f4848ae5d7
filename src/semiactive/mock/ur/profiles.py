"""Who the mock claims to be: controller generations (CB3 3.x, e-Series 5.x) and the cell.

``PROFILES`` keys are the values of ``robot.profile`` in the config. The versions are real
release numbers (CB3 3.15.7, e-Series 5.15.0) so version-gated features follow UR's tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Profile:
    """One controller identity (what the dashboard and RTDE report)."""

    name: str
    version: tuple[int, int, int, int]
    polyscope: str
    serial: str
    model: str = "UR10"

    @property
    def e_series(self) -> bool:
        return self.version[0] >= 5


PROFILES = {
    "cb3": Profile("cb3", (3, 15, 7, 106331), "URSoftware 3.15.7.106331 (Sep 26 2022)",
                   "2017300411"),
    "e-series": Profile("e-series", (5, 15, 0, 112416), "URSoftware 5.15.0.112416 (Sep 13 2023)",
                        "20205500571"),
}

#: a UR10 near its home configuration, pointing down [rad]
UR10_HOME_Q = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)


def tool_orientation(axis: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] that points the tool z axis along ``axis`` (base frame)."""
    z = np.array([0.0, 0.0, 1.0])
    a = axis / np.linalg.norm(axis)
    c = float(z @ a)
    if c < -1.0 + 1e-9:
        return np.array([0.0, math.pi, 0.0])
    v = np.cross(z, a)
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.zeros(3)
    return v / s * math.atan2(s, c)

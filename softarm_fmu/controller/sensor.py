"""Proximity sensor at the tip: the only way the controller learns about obstacles.

The sensor sees obstacles whose surface is closer than its range ``r_l`` to the
tip and reports ``r_o``, the vector from the tip to the closest point of the
closest of them (docs/model.md#navigation), or ``None`` when nothing is in range.

Inside a solid obstacle (a collision) the vector to the closest surface point
points *out* of the obstacle, which would turn the avoidance fields around.
The sensor then reports ``r_o = tip - surface point`` instead: ``r_o`` always
points from the tip *into* the material (minus the outward normal), with
``|r_o|`` the distance to the surface, so its direction is continuous across
the surface and both avoidance fields push the tip back out.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..world.obstacles import Obstacle


class Sensor:
    """Proximity sensor of range ``r_l`` over a fixed set of obstacles.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The environment (hidden from the controller).
    r_l : float
        Sensing range [m], positive.
    """

    def __init__(self, obstacles: Sequence[Obstacle], r_l: float) -> None:
        if not (math.isfinite(r_l) and r_l > 0):
            raise ParameterError(f"sensor range r_l must be a positive number, got {r_l!r}")
        self.r_l = float(r_l)
        self._obstacles = tuple(obstacles)
        # cheap rejection: bounding sphere further than r_l.  Per obstacle its centre, the squared
        # reach (the same product a per-call reach * reach gives) and its closest-point query, so
        # that a call neither multiplies nor looks up attributes for it
        reach = [o.bounding_radius + self.r_l for o in self._obstacles]
        self._probes = tuple(
            (float(o.center[0]), float(o.center[1]), float(o.center[2]), r * r, o.closest_point_xyz)
            for o, r in zip(self._obstacles, reach)
        )

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles this sensor sees (within its range)."""
        return self._obstacles

    def sense_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float] | None:
        """``r_o`` for a tip at ``(x, y, z)`` as a tuple of floats, or ``None``.

        The range test is strict: an obstacle exactly ``r_l`` away is not seen.
        """
        best = self.r_l
        out: tuple[float, float, float] | None = None
        for cx, cy, cz, reach2, closest_point in self._probes:
            dx, dy, dz = cx - x, cy - y, cz - z
            if dx * dx + dy * dy + dz * dz >= reach2:
                continue
            px, py, pz, inside = closest_point(x, y, z)
            rx, ry, rz = px - x, py - y, pz - z
            dist = math.sqrt(rx * rx + ry * ry + rz * rz)
            if inside:
                rx, ry, rz = -rx, -ry, -rz
                dist = -dist
            if dist < best:
                best = dist
                out = (rx, ry, rz)
        return out

    def sense(self, x_tip: ArrayLike) -> NDArray[np.float64] | None:
        """``r_o`` for a tip at ``x_tip`` (shape (3,)), or ``None`` when nothing is in range."""
        p = np.asarray(x_tip, dtype=float)
        r = self.sense_xyz(float(p[0]), float(p[1]), float(p[2]))
        return None if r is None else np.array(r)

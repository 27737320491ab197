"""Go-to-goal navigation of the tip (paper eq. 7-11, docs/model.md#navigation).

The controller shapes a task-space "force" ``F`` that is integrated into the
commanded tip velocity, ``xdot <- xdot + F dt``.  Far from the goal
(``|r_g| >= r_gl``) the geometric controller ``F_gc`` turns the velocity
towards the goal and the speed controller ``F_v`` holds the speed at ``v_d``;
near it the PD stop ``F_pd`` brings the tip to rest at the goal.

All functions take 3-vectors as any indexable (tuple, list, ndarray) and
return plain-float tuples (see :mod:`softarm_fmu.controller.geometry` for why).
"""
from __future__ import annotations

import math
from typing import Sequence

from .geometry import Vec3, cross, log_so3, matmul, matvec, rotation_onto, transpose

#: Commanded speeds below this [m/s] count as ``|xdot| = 0`` (eq. 10's first case).
ZERO_SPEED = 1e-12


def geometric_force(r_g: Sequence[float], xdot: Sequence[float], K_omega: float,
                    r_ref: Sequence[float]) -> Vec3:
    """Geometric direction controller ``F_gc`` (eq. 8-9).

    ``R_v`` and ``R_g`` rotate ``r_ref`` onto ``xdot/|xdot|`` and
    ``r_g/|r_g|`` (:func:`~softarm_fmu.controller.geometry.rotation_onto`);
    ``w_g = -K_omega log(R_g^T R_v)``, ``w_ref = R_g w_g`` and
    ``F_gc = w_ref x xdot``.  It rotates ``xdot`` towards ``r_g`` without
    changing its magnitude (to first order).

    Returns the zero vector when ``xdot`` or ``r_g`` is (numerically) zero:
    there is no direction to turn.
    """
    vx, vy, vz = xdot
    if math.sqrt(vx * vx + vy * vy + vz * vz) < ZERO_SPEED:
        return (0.0, 0.0, 0.0)
    if r_g[0] == 0.0 and r_g[1] == 0.0 and r_g[2] == 0.0:
        return (0.0, 0.0, 0.0)
    R_v = rotation_onto(r_ref, xdot)
    R_g = rotation_onto(r_ref, r_g)
    e0, e1, e2 = log_so3(matmul(transpose(R_g), R_v))
    k = -K_omega  # -K_omega * e_i is (-K_omega) * e_i
    w_ref = matvec(R_g, (k * e0, k * e1, k * e2))  # R_g w_g
    return cross(w_ref, xdot)


def speed_force(r_g: Sequence[float], xdot: Sequence[float], K_v: float, v_d: float) -> Vec3:
    """Speed controller ``F_v = -K_v (|xdot| - v_d) d`` (eq. 10).

    ``d = r_g/|r_g|`` when ``|xdot| < ZERO_SPEED``, else ``xdot/|xdot|``.
    Zero when both ``xdot`` and ``r_g`` vanish.
    """
    vx, vy, vz = xdot
    v = math.sqrt(vx * vx + vy * vy + vz * vz)
    if v < ZERO_SPEED:
        g = math.sqrt(r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2])
        if g == 0.0:
            return (0.0, 0.0, 0.0)
        k = K_v * v_d / g  # -K_v (0 - v_d) / |r_g|
        return (k * r_g[0], k * r_g[1], k * r_g[2])
    k = -K_v * (v - v_d) / v
    return (k * vx, k * vy, k * vz)


def pd_stop_force(r_g: Sequence[float], xdot: Sequence[float], K_P: float, K_D: float) -> Vec3:
    """PD stop ``F_pd = K_P r_g - K_D xdot`` (eq. 11, second case)."""
    return (K_P * r_g[0] - K_D * xdot[0], K_P * r_g[1] - K_D * xdot[1], K_P * r_g[2] - K_D * xdot[2])


def go_to_goal_force(r_g: Sequence[float], xdot: Sequence[float], K_omega: float, K_v: float,
                     v_d: float, r_gl: float, K_P: float, K_D: float,
                     r_ref: Sequence[float]) -> Vec3:
    """``F_tg`` of eq. 11: ``F_gc + F_v`` if ``|r_g| >= r_gl``, else ``F_pd``.

    The gains may be passed by position (the controller does, every step: unpacking a
    keyword dict in each call cost about a fifth of a microsecond).
    """
    g0, g1, g2 = r_g
    if math.sqrt(g0 * g0 + g1 * g1 + g2 * g2) < r_gl:
        return pd_stop_force(r_g, xdot, K_P, K_D)
    a0, a1, a2 = geometric_force(r_g, xdot, K_omega, r_ref)
    b0, b1, b2 = speed_force(r_g, xdot, K_v, v_d)
    return (a0 + b0, a1 + b1, a2 + b2)

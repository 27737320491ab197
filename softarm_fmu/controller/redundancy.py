"""Redundancy resolution with null-space targets (paper eq. 14-18, docs/model.md#navigation).

Six actuators (base x, y, three tendons, pressure) move a 3-D tip:

    qdot = J+ xdot + lambda (I - J+ J) z                                  (14)

**Actuator scaling.**  The columns of ``J`` have units m/m, m/N and m/Pa
(``dx/dp ~ 1.5e-6 m/Pa`` against 1 for the base), so the plain
``J+ = J^T (J J^T)^-1`` of the paper would hardly ever use the pressure.
Each coordinate is therefore scaled by its range, ``S = diag(q_max - q_min)``,
and ``J+ = S (J S)+ = S^2 J^T (J S^2 J^T)^-1``: the minimum-norm solution in
"fractions of the range".  ``J J+ = I`` still holds, ``I - J+ J`` is still a
projector annihilated by ``J`` (oblique in q, orthogonal in q/S), so
``J qdot = xdot`` exactly whatever ``z``.

Evaluated without forming the 6x6 projector:
``qdot = lambda z + S^2 J^T y`` with ``(J S^2 J^T) y = xdot - lambda J z``.
When ``J S^2 J^T`` is close to singular (the tangent at the tip horizontal and
the length the only way up) a damping ``mu^2 = max(0, EPS_M - sigma)`` is
added to its diagonal, ``sigma = det / (tr/2)^2`` being a lower bound of its
smallest eigenvalue; in the scenarios' configurations ``sigma ~ 1e-2`` and the
inverse is exact.

**Targets** (eq. 15-17):

* base: ``x_BT = l0 zeta(r_bg)/|zeta(r_bg)| + zeta(x_g)``, ``r_bg = x_b - x_g``
  (``zeta`` = planar part) -- a planar distance ``l0`` from the goal, on the
  base's side.  The direction ``zeta(r_bg)/|zeta(r_bg)|`` is singular when the
  base is straight below the goal, which is where the range-scaled null space
  tends to leave it (the tendon target wins over the base target): within
  ``BASE_FREEZE`` = 1 cm of that point the previous direction is kept
  (``(-1, 0)`` before any), so the target does not spin with millimetre
  motions of the base;
* tendons: ``f_T = (f_min + f_max) / 2`` (the paper's mid-value) plus, when
  the pressure set-point last sent, ``p_cmd``, is outside the pressure
  target range ``[p_lo, p_hi]``, the equal tensions that make the length it
  asks for with the pressure at that range's bound:
  ``f_T = f_m + A (max(p_lo - p_cmd, 0) - max(p_cmd - p_hi, 0)) / 3``
  (:func:`tendon_target`; beyond the paper: with the mid-value alone the arm
  cannot get shorter than ~73.6 mm, and a task that needs a shorter arm runs
  the pressure set-point out of its range while the tip's velocity is not
  realised);
* pressure: ``p_T = p0 + sum(f_i)/A + (l_T - l0) E / l0`` (eq. 16, with the
  measured tensions), which makes the length ``l_T``;
  ``l_T = (2/kappa) arcsin(kappa |r_d| / 2)`` (``|r_d|`` for kappa = 0;
  ``kappa |r_d| / 2`` clamped to <= 1, i.e. at most a half circle),
  ``r_d = x_g - (x_BT, 0)`` (eq. 17).

All targets are then clamped into the actuator range shrunk by
``TARGET_MARGIN`` of its width at each end (the paper leaves this open: a
target on or beyond a limit would pull the actuator onto it).

**Null-space dynamics** (eq. 18): ``zdot = -K_Pz (q - q_T) - K_Dz qdot`` and
``z <- qdot + zdot dt`` with the measured ``q``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Targets stay this fraction of each actuator's range inside the range.
TARGET_MARGIN = 0.05
#: Smallest-eigenvalue floor of J S^2 J^T below which damping is added.
EPS_M = 1e-4
#: Planar base-goal distance [m] below which the base target keeps its direction.
BASE_FREEZE = 0.01


def scaled_pinv(J: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
    """``J+ = S (J S)+`` with ``S = diag(s)`` (6x3), via ``numpy.linalg.pinv``.

    Reference implementation (tests, analysis); the controller uses
    :func:`resolve`.
    """
    J = np.asarray(J, dtype=float)
    S = np.diag(np.asarray(s, dtype=float))
    return S @ np.linalg.pinv(J @ S)


def resolve(J: Sequence[Sequence[float]], s2: Sequence[float], xdot: Sequence[float],
            z: Sequence[float], lam: float) -> list[float]:
    """Actuator velocities of eq. 14 with the scaled pseudo-inverse.

    Parameters
    ----------
    J : 3 rows of 6 floats
        Tip Jacobian ``dx_tip/dq``.
    s2 : 6 floats
        Squared scales ``(q_max - q_min)**2``.
    xdot : 3 floats
        Commanded tip velocity.
    z : 6 floats
        Null-space vector of eq. 14.
    lam : float
        Null-space weight ``lambda``.

    Returns
    -------
    list of 6 float
        ``qdot = lambda z + S^2 J^T (J S^2 J^T)^-1 (xdot - lambda J z)``.
    """
    # Written out term by term on local names (no indexing, no generator): the same products and
    # the same left-to-right sums as sum() of Python <= 3.11 (3.12's sum of floats is compensated,
    # which would change the last bits).
    (j00, j01, j02, j03, j04, j05), (j10, j11, j12, j13, j14, j15), (j20, j21, j22, j23, j24, j25) = J
    z0, z1, z2, z3, z4, z5 = z
    # w = xdot - lam J z
    w0 = xdot[0] - lam * (j00 * z0 + j01 * z1 + j02 * z2 + j03 * z3 + j04 * z4 + j05 * z5)
    w1 = xdot[1] - lam * (j10 * z0 + j11 * z1 + j12 * z2 + j13 * z3 + j14 * z4 + j15 * z5)
    w2 = xdot[2] - lam * (j20 * z0 + j21 * z1 + j22 * z2 + j23 * z3 + j24 * z4 + j25 * z5)
    # B = J S^2 (3x6), M = B J^T (3x3 symmetric)
    s0, s1, s2_, s3, s4, s5 = s2
    b00, b01, b02, b03, b04, b05 = j00 * s0, j01 * s1, j02 * s2_, j03 * s3, j04 * s4, j05 * s5
    b10, b11, b12, b13, b14, b15 = j10 * s0, j11 * s1, j12 * s2_, j13 * s3, j14 * s4, j15 * s5
    b20, b21, b22, b23, b24, b25 = j20 * s0, j21 * s1, j22 * s2_, j23 * s3, j24 * s4, j25 * s5
    m00 = b00 * j00 + b01 * j01 + b02 * j02 + b03 * j03 + b04 * j04 + b05 * j05
    m01 = b00 * j10 + b01 * j11 + b02 * j12 + b03 * j13 + b04 * j14 + b05 * j15
    m02 = b00 * j20 + b01 * j21 + b02 * j22 + b03 * j23 + b04 * j24 + b05 * j25
    m11 = b10 * j10 + b11 * j11 + b12 * j12 + b13 * j13 + b14 * j14 + b15 * j15
    m12 = b10 * j20 + b11 * j21 + b12 * j22 + b13 * j23 + b14 * j24 + b15 * j25
    m22 = b20 * j20 + b21 * j21 + b22 * j22 + b23 * j23 + b24 * j24 + b25 * j25
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    det = m00 * c00 + m01 * c01 + m02 * c02
    tr = m00 + m11 + m22
    sigma = det / (0.25 * tr * tr) if tr > 0.0 else 0.0
    if sigma < EPS_M:
        mu2 = EPS_M - sigma
        m00 += mu2
        m11 += mu2
        m22 += mu2
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        det = m00 * c00 + m01 * c01 + m02 * c02
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    inv = 1.0 / det
    y0 = (c00 * w0 + c01 * w1 + c02 * w2) * inv
    y1 = (c01 * w0 + c11 * w1 + c12 * w2) * inv
    y2 = (c02 * w0 + c12 * w1 + c22 * w2) * inv
    # qdot_j = lam z_j + B0_j y0 + B1_j y1 + B2_j y2
    return [lam * z0 + b00 * y0 + b10 * y1 + b20 * y2, lam * z1 + b01 * y0 + b11 * y1 + b21 * y2,
            lam * z2 + b02 * y0 + b12 * y1 + b22 * y2, lam * z3 + b03 * y0 + b13 * y1 + b23 * y2,
            lam * z4 + b04 * y0 + b14 * y1 + b24 * y2, lam * z5 + b05 * y0 + b15 * y1 + b25 * y2]


def base_target(x_b: float, y_b: float, x_g: Sequence[float], l0: float,
                previous: tuple[float, float] = (-1.0, 0.0),
                freeze: float = BASE_FREEZE) -> tuple[float, float, tuple[float, float]]:
    """Base target of eq. 15 and the planar direction used.

    Returns
    -------
    (x_BT, y_BT, direction)
        ``direction = zeta(r_bg)/|zeta(r_bg)|``; ``previous`` when the base is
        within ``freeze`` of straight below the goal.
    """
    dx, dy = x_b - x_g[0], y_b - x_g[1]
    n = math.sqrt(dx * dx + dy * dy)
    d = (dx / n, dy / n) if n > freeze and n > 1e-12 else previous  # n > max(freeze, 1e-12), without the call
    return (x_g[0] + l0 * d[0], x_g[1] + l0 * d[1], d)


def target_length(kappa: float, chord: float) -> float:
    """Arc length ``l_T`` of eq. 17 for curvature ``kappa`` spanning ``chord``.

    ``(2/kappa) arcsin(min(kappa chord / 2, 1))``; its series
    ``chord (1 + (kappa chord)^2 / 24)`` when ``kappa chord < 1e-4``
    (``chord`` for kappa = 0).
    """
    x = abs(kappa) * chord
    if x < 1e-4:
        return chord * (1.0 + x * x / 24.0)
    h = 0.5 * x
    return 2.0 / abs(kappa) * math.asin(1.0 if 1.0 < h else h)  # min(h, 1.0) without the call


def arm_length(p: float, f_sum: float, r: float, E: float, p0: float, l0: float) -> float:
    """Arm length ``l = l0 (1 + ((p - p0) A - sum(f)) / (E A))`` of eq. 4-5, ``A = pi r^2``.

    The plant's length law (the FMU's ``length`` output) for pressure ``p``
    and tendon tensions summing to ``f_sum``; :func:`target_pressure` is its
    inverse.  For what needs the length without an FMU instance (the start
    configuration of the randomised environments, the length floor of the
    claims report).
    """
    A = math.pi * r * r
    return l0 * (1.0 + ((p - p0) * A - f_sum) / (E * A))


def target_pressure(f_sum: float, l_T: float, r: float, E: float, p0: float, l0: float) -> float:
    """Pressure of eq. 16 that makes the length ``l_T`` with tensions summing to ``f_sum``."""
    A = math.pi * r * r
    return p0 + f_sum / A + (l_T - l0) / l0 * E


def tendon_target(f_min: float, f_max: float, r: float, p_lo: float, p_hi: float,
                  p_cmd: float | None) -> float:
    """Tendon target: the paper's mid-value plus the length the pressure cannot make.

    The length depends on ``(p - p0) A - sum(f)`` only (eq. 4-5), so a
    pressure set-point ``p_cmd`` below ``p_lo`` with the tensions at the
    mid-value ``f_m = (f_min + f_max) / 2`` asks for the same length as the
    pressure ``p_lo`` with equal tensions ``f_m + A (p_lo - p_cmd) / 3``;
    likewise above ``p_hi``, less tension.  That is the target:

        f_T = f_m + A (max(p_lo - p_cmd, 0) - max(p_cmd - p_hi, 0)) / 3

    (beyond the paper, whose target is ``f_m``, which it equals while
    ``p_lo <= p_cmd <= p_hi`` or for ``p_cmd = None``).  With ``f_m`` alone
    the arm cannot get shorter than ~73.6 mm (2.5 N at p_min), although
    5 N allow ~58 mm; the set-point then runs out of range and the commanded
    velocity is not realised.  The caller clamps the result into the tendon
    target range.
    """
    f = 0.5 * (f_min + f_max)
    if p_cmd is None:
        return f
    A = math.pi * r * r
    if p_cmd < p_lo:
        return f + A * (p_lo - p_cmd) / 3.0
    if p_cmd > p_hi:
        return f - A * (p_cmd - p_hi) / 3.0
    return f


@dataclass
class TargetState:
    """Memory of :func:`targets` between steps (the base direction)."""

    direction: tuple[float, float] = (-1.0, 0.0)


def targets(q: Sequence[float], x_g: Sequence[float], kappa: float, *, r: float, E: float,
            p0: float, l0: float, f_min: float, f_max: float, lo: Sequence[float],
            hi: Sequence[float], state: TargetState | None = None,
            p_cmd: float | None = None) -> list[float]:
    """Null-space target ``q_T = [x_BT, f_T, f_T, f_T, p_T]`` (eq. 15-17), clamped.

    Parameters
    ----------
    q : 6 floats
        Measured actuator state.
    x_g : 3 floats
        Current goal.
    kappa : float
        Measured curvature [1/m].
    r, E, p0, l0 : float
        Plant parameters.
    f_min, f_max : float
        Tendon bounds of the tendon target.
    lo, hi : 6 floats
        Clamp interval of the targets (the range shrunk by ``TARGET_MARGIN``).
    state : TargetState, optional
        Keeps the base direction for the degenerate case of :func:`base_target`.
    p_cmd : float, optional
        The pressure set-point last sent; the tendon target takes over what it
        asks beyond the pressure target's range (:func:`tendon_target`).
        None: the paper's mid-value.
    """
    prev = state.direction if state is not None else (-1.0, 0.0)
    xb, yb, d = base_target(q[0], q[1], x_g, l0, prev)
    if state is not None:
        state.direction = d
    rx, ry, rz = x_g[0] - xb, x_g[1] - yb, x_g[2]
    l_T = target_length(kappa, math.sqrt(rx * rx + ry * ry + rz * rz))
    f_T = tendon_target(f_min, f_max, r, lo[5], hi[5], p_cmd)
    p_T = target_pressure(q[2] + q[3] + q[4], l_T, r, E, p0, l0)
    # each target clamped into [lo_j, hi_j], written out (a loop over j, or a comprehension over
    # zip, costs more than the six comparisons)
    lo0, lo1, lo2, lo3, lo4, lo5 = lo
    hi0, hi1, hi2, hi3, hi4, hi5 = hi
    return [lo0 if xb < lo0 else (hi0 if xb > hi0 else xb), lo1 if yb < lo1 else (hi1 if yb > hi1 else yb),
            lo2 if f_T < lo2 else (hi2 if f_T > hi2 else f_T), lo3 if f_T < lo3 else (hi3 if f_T > hi3 else f_T),
            lo4 if f_T < lo4 else (hi4 if f_T > hi4 else f_T), lo5 if p_T < lo5 else (hi5 if p_T > hi5 else p_T)]


def target_bounds(q_min: Sequence[float], q_max: Sequence[float],
                  margin: float = TARGET_MARGIN) -> tuple[list[float], list[float]]:
    """The actuator range shrunk by ``margin`` of its width at each end."""
    lo = [a + margin * (b - a) for a, b in zip(q_min, q_max)]
    hi = [b - margin * (b - a) for a, b in zip(q_min, q_max)]
    return lo, hi

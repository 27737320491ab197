"""Small rotation and vector helpers of the controller (plain-float 3-vectors).

The controller runs once per communication step (every 0.02 s of simulated time)
and the closed loop must reach thousands of steps per second, so these helpers
work on plain Python floats: tuples ``Vec3 = (x, y, z)`` and row-major
``Mat3 = (row0, row1, row2)``.  NumPy's per-call overhead dominates on
3-vectors.  Every function also accepts NumPy arrays as input (anything
indexable by 0, 1, 2); wrap results with ``numpy.array`` where needed.

Singular cases handled here (docs/model.md#navigation):

* :func:`rotation_onto` -- the paper's Rodrigues form
  ``R = I + w^ + w^2 / (1 + cos phi)``, ``w = r_ref x d``, is singular when
  ``d = -r_ref``; ``1 + cos phi`` is computed as ``|r_ref + d|^2 / 2`` (no
  cancellation) and the antipodal case uses the rotation by pi about a fixed
  axis perpendicular to ``r_ref`` (:func:`antipodal_axis`).
* :func:`log_so3` -- ``log R = beta / (2 sin beta) (R - R^T)`` is singular at
  ``beta = 0`` (series ``1/2 + beta^2/12``) and at ``beta = pi`` (axis from the
  symmetric part of ``R``, sign from the antisymmetric part).  ``beta`` is
  computed with ``atan2`` so it is accurate over the whole range.
"""
from __future__ import annotations

import math
from typing import Sequence

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: Below this |r_ref + d| the direction d counts as antipodal to r_ref.
ANTIPODAL_EPS = 1e-8
#: Below this rotation angle [rad] log_so3 uses the series of beta / (2 sin beta).
SMALL_ANGLE = 1e-4
#: Below this sin(beta), with cos(beta) < 0, log_so3 takes the axis from R + R^T.
NEAR_PI_SIN = 1e-4

IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    """Scalar product of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """Cross product ``a x b``."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def norm(a: Sequence[float]) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def normalized(a: Sequence[float]) -> Vec3:
    """``a / |a|``.

    Raises
    ------
    ZeroDivisionError
        If ``a`` is the zero vector (callers handle that case explicitly).
    """
    n = norm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


def skew(v: Sequence[float]) -> Mat3:
    """Skew-symmetric matrix ``v^`` of eq. 7, so that ``v^ w = v x w``."""
    return ((0.0, -v[2], v[1]), (v[2], 0.0, -v[0]), (-v[1], v[0], 0.0))


def vee(m: Sequence[Sequence[float]]) -> Vec3:
    """Inverse of :func:`skew` applied to the antisymmetric part of ``m``.

    Returns ``((m21 - m12) / 2, (m02 - m20) / 2, (m10 - m01) / 2)``.
    """
    return (0.5 * (m[2][1] - m[1][2]), 0.5 * (m[0][2] - m[2][0]), 0.5 * (m[1][0] - m[0][1]))


def matmul(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]]) -> Mat3:
    """Product of two 3x3 matrices."""
    # unrolled: the same products and sums, in the same order, as
    # a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for each (i, j)
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return ((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22))


def matvec(a: Sequence[Sequence[float]], v: Sequence[float]) -> Vec3:
    """``a v`` for a 3x3 matrix ``a``."""
    # on unpacked entries: the same products and sums as a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2]
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    v0, v1, v2 = v
    return (a00 * v0 + a01 * v1 + a02 * v2, a10 * v0 + a11 * v1 + a12 * v2, a20 * v0 + a21 * v1 + a22 * v2)


def transpose(a: Sequence[Sequence[float]]) -> Mat3:
    """Transpose of a 3x3 matrix."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return ((a00, a10, a20), (a01, a11, a21), (a02, a12, a22))


def antipodal_axis(r_ref: Sequence[float]) -> Vec3:
    """Fixed unit axis perpendicular to ``r_ref`` used when ``d = -r_ref``.

    ``normalize(r_ref x e_z)``, or ``normalize(r_ref x e_x)`` when ``r_ref`` is
    (nearly) vertical.  For ``r_ref = e_x`` this is ``-e_y``.
    """
    a = cross(r_ref, (0.0, 0.0, 1.0))
    if norm(a) < 0.1:
        a = cross(r_ref, (1.0, 0.0, 0.0))
    return normalized(a)


def rotation_onto(r_ref: Sequence[float], d: Sequence[float]) -> Mat3:
    """Rotation ``R`` with ``R r_ref = d / |d|`` (the paper's R_v and R_g).

    The minimal rotation (about ``r_ref x d``), in the paper's Rodrigues form
    ``R = I + w^ + w^2 / (1 + cos phi)`` with ``w = r_ref x d``,
    ``cos phi = r_ref . d``.  ``1 + cos phi`` is evaluated as
    ``|r_ref + d|^2 / 2``, which keeps full relative accuracy close to the
    antipode.  When ``|r_ref + d| < ANTIPODAL_EPS`` (``d = -r_ref``) the
    result is the rotation by pi about :func:`antipodal_axis`,
    ``R = 2 a a^T - I``.

    Parameters
    ----------
    r_ref : sequence of 3 float
        Unit reference vector.
    d : sequence of 3 float
        Non-zero target direction (normalised here).

    Raises
    ------
    ZeroDivisionError
        If ``d`` is the zero vector.
    """
    # normalized(d) and cross(r_ref, d) written out (the same operations, without the calls)
    d0, d1, d2 = d
    n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    d0, d1, d2 = d0 / n, d1 / n, d2 / n
    r0, r1, r2 = r_ref
    s0, s1, s2 = r0 + d0, r1 + d1, r2 + d2
    one_plus_c = 0.5 * (s0 * s0 + s1 * s1 + s2 * s2)
    if math.sqrt(2.0 * one_plus_c) < ANTIPODAL_EPS:
        a = antipodal_axis(r_ref)
        return (
            (2 * a[0] * a[0] - 1.0, 2 * a[0] * a[1], 2 * a[0] * a[2]),
            (2 * a[1] * a[0], 2 * a[1] * a[1] - 1.0, 2 * a[1] * a[2]),
            (2 * a[2] * a[0], 2 * a[2] * a[1], 2 * a[2] * a[2] - 1.0),
        )
    wx, wy, wz = r1 * d2 - r2 * d1, r2 * d0 - r0 * d2, r0 * d1 - r1 * d0
    k = 1.0 / one_plus_c
    # w^2 = w w^T - |w|^2 I
    ww = wx * wx + wy * wy + wz * wz
    return (
        (1.0 + k * (wx * wx - ww), -wz + k * wx * wy, wy + k * wx * wz),
        (wz + k * wy * wx, 1.0 + k * (wy * wy - ww), -wx + k * wy * wz),
        (-wy + k * wz * wx, wx + k * wz * wy, 1.0 + k * (wz * wz - ww)),
    )


def exp_so3(w: Sequence[float]) -> Mat3:
    """Rotation matrix ``exp(w^)`` (rotation by ``|w|`` about ``w``), Rodrigues' formula."""
    th = norm(w)
    if th < SMALL_ANGLE:
        a = 1.0 - th * th / 6.0
        b = 0.5 - th * th / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
    wx, wy, wz = w[0], w[1], w[2]
    ww = th * th
    return (
        (1.0 + b * (wx * wx - ww), -a * wz + b * wx * wy, a * wy + b * wx * wz),
        (a * wz + b * wy * wx, 1.0 + b * (wy * wy - ww), -a * wx + b * wy * wz),
        (-a * wy + b * wz * wx, a * wx + b * wz * wy, 1.0 + b * (wz * wz - ww)),
    )


def log_so3(R: Sequence[Sequence[float]]) -> Vec3:
    """Rotation vector ``w`` with ``exp(w^) = R`` and ``|w| = beta`` in ``[0, pi]``.

    ``log(R)^ = beta / (2 sin beta) (R - R^T)`` with
    ``beta = atan2(|vee(R - R^T)|, (tr R - 1) / 2)`` -- the paper's
    ``arccos((tr R - 1) / 2)``, evaluated accurately everywhere.

    * ``beta < SMALL_ANGLE``: the factor ``beta / sin beta`` uses its series.
    * ``cos beta < 0`` and ``sin beta < NEAR_PI_SIN`` (``beta`` near pi):
      the axis ``a`` comes from ``a a^T = ((R + R^T)/2 - cos beta I) / (1 - cos beta)``
      (the column with the largest diagonal entry), its sign from
      ``vee(R - R^T)`` (at exactly pi both signs are valid; the one whose
      largest component is positive is returned).

    Parameters
    ----------
    R : 3x3 nested sequence
        A rotation matrix.
    """
    # vee(R) and the trace written out on the unpacked entries (the same operations, no call or indexing)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    vx, vy, vz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)  # = sin(beta) * axis
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = 0.5 * (r00 + r11 + r22 - 1.0)
    beta = math.atan2(s, c)
    if beta < SMALL_ANGLE:
        f = 1.0 + beta * beta / 6.0  # beta / sin(beta)
        return (f * vx, f * vy, f * vz)
    if c < 0.0 and s < NEAR_PI_SIN:
        one_minus_c = 1.0 - c
        diag = [(R[i][i] - c) / one_minus_c for i in range(3)]
        i = max(range(3), key=lambda j: diag[j])
        # column i of a a^T is a_i * a
        col = [0.5 * (R[j][i] + R[i][j]) / one_minus_c for j in range(3)]
        col[i] = diag[i]
        ai = math.sqrt(max(diag[i], 0.0))
        a = [col[j] / ai for j in range(3)]
        n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        a = [x / n for x in a]
        if a[0] * vx + a[1] * vy + a[2] * vz < 0.0:
            a = [-x for x in a]
        return (beta * a[0], beta * a[1], beta * a[2])
    f = beta / s
    return (f * vx, f * vy, f * vz)

"""Whole-body obstacle avoidance: what the arm's body senses and how it acts.

The paper's avoidance acts on the tip only.  In ``avoidance = "body"`` mode the
controller (:class:`softarm_fmu.controller.core.Controller`) also lets every
part of the arm that senses an obstacle act through its own Jacobian, with the
same field as the tip (MFI, or EFP for the baseline).  This module holds the
three pieces; the reasoning is in ``docs/body_avoidance.md``.

Body sensing (:class:`BodySensor`)
    The backbone is the constant-curvature arc of the plant (``docs/model.md``,
    *Tip and backbone*): base ``b = (q[0], q[1], 0)``, curvature ``kappa``,
    bending plane ``phi``, length ``l`` -- all four are plant outputs.  For every
    obstacle whose surface is closer than ``r_l`` to the arc, the sensor reports
    the arc length ``s*`` of the arc's closest point and the vector ``r_o`` from
    that arc point to the obstacle's closest surface point (into the material
    when the arc point is inside a solid, as the tip's
    :class:`~softarm_fmu.controller.sensor.Sensor` does).  Nothing beyond ``r_l``
    is known.  The closest point is exact, not the nearest of the backbone
    samples: closed form for a sphere (the circle of the arc's plane seen from
    the sphere's centre), and for a plate, a box or any other convex obstacle a
    sampled minimum refined by a golden-section search of
    ``f(s) = sd(p(s))`` -- the same problem and method as
    :mod:`softarm_fmu.world.clearance` (which the metrics use, vectorised over a
    whole recording), here in plain floats because it runs every control
    step; the tests check the two against each other.

Jacobian at a closest point between samples (:func:`jacobian_at`)
    The plant outputs ``J_body[k] = d body[k] / d q`` at the backbone samples
    ``s_k = l k / (N - 1)`` (fixed *fractions* ``sigma_k = k / (N - 1)`` of the
    length).  The Jacobian of the arc point at the fraction ``sigma* = s*/l``
    is taken by quadratic (3-point Lagrange) interpolation in ``sigma`` of
    the plant's ``J_body``.  It is exact where ``d p / d q`` is a quadratic
    in ``sigma`` -- in particular at the straight configuration, where the
    bending columns are ``sigma^2 l^2 / 2`` times a constant and the length
    and base columns linear -- and otherwise has an error of order
    ``h^3 |d^3 J / d sigma^3|``, ``h = 1/(N - 1)``: measured against the exact
    Jacobian (complex step of the reference backbone, ``tests/test_body_avoidance.py``)
    below ``1.4e-3`` of each column's largest entry for ``kappa l`` up to 1.5 rad and
    ``2.2e-3`` at ``kappa l = 3`` rad, with ``N = 11``; exact (``1e-9``) for a straight arm.  Why the Jacobian at fixed
    ``sigma*`` is the right one: at the closest point ``d dist / d s = 0`` (or
    ``s*`` sits on an end), so the rate of change of the distance is
    ``n . (d p / d q) qdot`` at fixed ``s*`` (envelope theorem).

Acting (:func:`null_space_correction`)
    Each body reading ``i`` (closest point strictly below the tip: the tip end,
    ``s* = l``, is the tip's own sensor's case) gives the velocity the tip-mode
    solution ``qdot_0`` would give that point, ``v_i = J_i qdot_0``, and the
    velocity the field wants, ``v_i'`` (MFI: :func:`~softarm_fmu.controller.avoidance.mfi_turn`
    of ``v_i``; EFP: ``v_i + F_e dt``).  The correction is the damped
    least-squares solution of ``J_i dq = v_i' - v_i`` restricted to the null
    space of the tip task, in the range-scaled coordinates of the redundancy
    resolution (``dq = S w``, ``N_s = I - J_s^+ J_s``, ``J_s = J S``,
    ``A_s = [J_i S]_i``):

        ``w = N_s A_s^T (A_s N_s A_s^T + mu^2 I)^-1 e``,   ``J dq = 0``,

    and is then kept within the actuator limits (:func:`guarded_correction`): an
    actuator whose set-point the correction would push beyond the target band
    (the range shrunk by 5 % at each end) is taken out of it (its scale set to 0,
    so the correction leaves it alone and still lies in the null space of the
    tip task -- saturation in the null space), and what remains is scaled by the
    largest ``alpha in [0, 1]`` that keeps every set-point as far inside its
    range as the tip-mode step leaves it (:func:`limit_scale`).  Hence, step for step from the same state, body mode
    commands the same tip velocity as the paper's mode and never moves a
    set-point out of (or further out of) the target band where the tip-mode
    step would not.

Safety layer (:func:`approach_limit`, :func:`safety_correction`)
    Near contact the priority is inverted: a body point whose approach speed
    ``n . J_i qdot`` exceeds ``K_SAFE (d - D_STOP)`` (``d`` the tube's clearance,
    less the set-points' lead) is corrected first, the tip task restored in the
    null space of those constraints; actuators at their range are taken out and
    the correction re-distributed.  This may change the tip velocity (only as much
    as the constraints force); docs/body_avoidance.md says where and why.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..world.obstacles import Obstacle, Sphere
from .redundancy import EPS_M

__all__ = [
    "BodyReading",
    "BodySensor",
    "arc_point",
    "jacobian_at",
    "null_space_correction",
    "limit_scale",
    "guarded_correction",
    "MU2",
    "GOLDEN_TOL",
    "TIP_END",
    "approach_limit",
    "safety_correction",
    "D_STOP",
    "K_SAFE",
]

#: Damping ``mu^2`` of the body correction's least squares (range-scaled units^2).
#: It caps ``|w|`` at ``|e| / (2 mu)``: for ``mu = 0.05`` and ``|e| = v_d`` a quarter of
#: an actuator's range per second, beyond every rate limit but the tendons'.
MU2 = 2.5e-3
#: Resolution of the golden-section refinement of the closest arc point [m of arc].
GOLDEN_TOL = 1e-7
#: Samples of the arc for the coarse minimum of a non-spherical obstacle.
N_COARSE = 9
#: A closest point with ``s* >= (1 - TIP_END) l`` is the tip's (its own sensor acts).
TIP_END = 1e-6

_GR = 0.6180339887498949  # (sqrt 5 - 1) / 2


def arc_point(bx: float, by: float, kappa: float, phi: float, s: float) -> tuple[float, float, float]:
    """Backbone point at arc length ``s``: ``b + (k_x s^2 g1, k_y s^2 g1, s g2)``, ``theta = kappa s``.

    ``g1 = (1 - cos theta)/theta^2``, ``g2 = sin theta / theta`` (series below
    ``theta = 1e-3``), ``(k_x, k_y) = kappa (cos phi, sin phi)``: the plant's
    ``body`` formula (``docs/model.md``, *Tip and backbone*).
    """
    th = kappa * s
    t2 = th * th
    if abs(th) < 1e-3:
        g1 = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        g2 = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
    else:
        g1 = (1.0 - math.cos(th)) / t2
        g2 = math.sin(th) / th
    a = kappa * s * s * g1
    return (bx + a * math.cos(phi), by + a * math.sin(phi), s * g2)


@dataclass(frozen=True)
class BodyReading:
    """One obstacle sensed by the body.

    Attributes
    ----------
    index : int
        The obstacle's index in the sensor's list.
    s : float
        Arc length of the arc's closest point [m], ``0 <= s <= l``.
    point : tuple of 3 float
        That arc point.
    r_o : tuple of 3 float
        From the arc point to the obstacle's closest surface point (into the
        material when the point is inside a solid); ``|r_o| < r_l``.
    inside : bool
        The arc point (the centre line) is inside the solid.
    """

    index: int
    s: float
    point: tuple[float, float, float]
    r_o: tuple[float, float, float]
    inside: bool = False

    @property
    def distance(self) -> float:
        """``|r_o|`` (the centre line's distance; minus ``r`` is the tube's clearance)."""
        return math.sqrt(self.r_o[0] ** 2 + self.r_o[1] ** 2 + self.r_o[2] ** 2)


def _sphere_closest(ob: Sphere, bx: float, by: float, kappa: float, phi: float,
                    l: float) -> float:
    """Arc length of the arc point closest to the sphere's centre (closed form)."""
    cx, cy, cz = (float(v) for v in ob.center)
    ex, ey = math.cos(phi), math.sin(phi)
    wx, wy = cx - bx, cy - by
    xp = wx * ex + wy * ey
    zp = cz
    if kappa <= 1e-100 or kappa * l < 1e-12:
        return min(max(zp, 0.0), l)
    alpha = math.atan2(kappa * zp, 1.0 - kappa * xp)
    th_l = kappa * l
    for a in (alpha, alpha + 2.0 * math.pi):
        if 0.0 <= a <= th_l:
            return a / kappa
    # outside the arc: the nearer end (by actual distance)
    d0 = (bx - cx) ** 2 + (by - cy) ** 2 + cz * cz
    px, py, pz = arc_point(bx, by, kappa, phi, l)
    d1 = (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2
    return 0.0 if d0 <= d1 else l


def _signed(ob: Obstacle, p: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """Signed distance from ``p`` to ``ob`` and the vector into the material."""
    cx, cy, cz, inside = ob.closest_point_xyz(p[0], p[1], p[2])
    rx, ry, rz = cx - p[0], cy - p[1], cz - p[2]
    d = math.sqrt(rx * rx + ry * ry + rz * rz)
    if inside:
        return -d, -rx, -ry, -rz
    return d, rx, ry, rz


def closest_on_arc(ob: Obstacle, bx: float, by: float, kappa: float, phi: float, l: float,
                   tol: float = GOLDEN_TOL) -> tuple[float, float]:
    """``(s*, sd(p(s*)))``: the arc point closest to ``ob`` and its signed distance.

    Sphere: closed form.  Other obstacles: the smallest of :data:`N_COARSE`
    samples, refined by golden-section search in its two neighbouring
    intervals to ``tol`` (``f = sd(p(s))`` plus ``kappa s^2 / 2`` is convex for
    a convex obstacle, see :mod:`softarm_fmu.world.clearance`).
    """
    if isinstance(ob, Sphere):
        s = _sphere_closest(ob, bx, by, kappa, phi, l)
        return s, _signed(ob, arc_point(bx, by, kappa, phi, s))[0]
    if l <= 0.0:
        return 0.0, _signed(ob, (bx, by, 0.0))[0]
    n = N_COARSE
    h = l / (n - 1)
    f = [_signed(ob, arc_point(bx, by, kappa, phi, j * h))[0] for j in range(n)]
    j = min(range(n), key=f.__getitem__)
    a, b = max(j - 1, 0) * h, min(j + 1, n - 1) * h
    x1 = b - _GR * (b - a)
    x2 = a + _GR * (b - a)
    f1 = _signed(ob, arc_point(bx, by, kappa, phi, x1))[0]
    f2 = _signed(ob, arc_point(bx, by, kappa, phi, x2))[0]
    while b - a > tol:
        if f1 < f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _GR * (b - a)
            f1 = _signed(ob, arc_point(bx, by, kappa, phi, x1))[0]
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GR * (b - a)
            f2 = _signed(ob, arc_point(bx, by, kappa, phi, x2))[0]
    s, fs = (x1, f1) if f1 < f2 else (x2, f2)
    if f[j] < fs:  # the sample itself (an end of the arc)
        s, fs = j * h, f[j]
    return s, fs


class BodySensor:
    """Proximity sensing of the whole backbone, range ``r_l`` (see the module docstring).

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The environment (hidden from the controller).
    r_l : float
        Sensing range [m], positive; an obstacle at exactly ``r_l`` is not seen.
    """

    def __init__(self, obstacles: Sequence[Obstacle], r_l: float) -> None:
        if not (math.isfinite(r_l) and r_l > 0):
            raise ParameterError(f"sensor range r_l must be a positive number, got {r_l!r}")
        self.r_l = float(r_l)
        self.obstacles = tuple(obstacles)
        self._bounds = tuple((float(o.center[0]), float(o.center[1]), float(o.center[2]),
                              float(o.bounding_radius) + self.r_l) for o in self.obstacles)

    def sense(self, bx: float, by: float, kappa: float, phi: float, l: float) -> list[BodyReading]:
        """Every obstacle closer than ``r_l`` to the arc, nearest first.

        Parameters
        ----------
        bx, by : float
            Base position [m].
        kappa, phi, l : float
            Curvature [1/m], bending-plane angle [rad], length [m] (the plant's outputs).
        """
        mx, my, mz = arc_point(bx, by, kappa, phi, 0.5 * l)
        half = 0.5 * l  # every arc point is within l/2 (of arc, hence of space) of the midpoint
        out: list[BodyReading] = []
        for m, (ob, (cx, cy, cz, reach)) in enumerate(zip(self.obstacles, self._bounds)):
            dx, dy, dz = cx - mx, cy - my, cz - mz
            lim = reach + half
            if dx * dx + dy * dy + dz * dz >= lim * lim:
                continue
            if not isinstance(ob, Sphere):
                # exact cull: every arc point is within l/2 of the midpoint, so none is
                # closer to the obstacle than (its distance from the midpoint) - l/2
                qx, qy, qz, _inside = ob.closest_point_xyz(mx, my, mz)
                ex, ey, ez = qx - mx, qy - my, qz - mz
                far = self.r_l + half
                if not _inside and ex * ex + ey * ey + ez * ez >= far * far:
                    continue
            s, _ = closest_on_arc(ob, bx, by, kappa, phi, l)
            p = arc_point(bx, by, kappa, phi, s)
            d, rx, ry, rz = _signed(ob, p)
            if abs(d) < self.r_l:
                out.append(BodyReading(m, s, p, (rx, ry, rz), d < 0.0))
        out.sort(key=lambda b: b.distance)
        return out


def jacobian_at(J_body: ArrayLike, sigma: float) -> NDArray[np.float64]:
    """Jacobian ``d p / d q`` (3 x 6) of the arc point at length fraction ``sigma``.

    Quadratic Lagrange interpolation in ``sigma`` of the plant's ``J_body``
    (shape ``(N, 3, 6)``, samples at ``sigma_k = k / (N - 1)``) through the
    three samples nearest ``sigma`` (exact at the samples; error bound in the
    module docstring).  ``N = 2`` falls back to linear interpolation.

    Raises
    ------
    ParameterError
        If ``J_body`` is not ``(N, 3, 6)`` with ``N >= 2`` or ``sigma`` is outside ``[0, 1]``.
    """
    Jb = np.asarray(J_body, dtype=float)
    if Jb.ndim != 3 or Jb.shape[1:] != (3, 6) or Jb.shape[0] < 2:
        raise ParameterError(f"J_body must have shape (N >= 2, 3, 6), got {Jb.shape}")
    if not (0.0 <= sigma <= 1.0):
        raise ParameterError(f"length fraction sigma must be in [0, 1], got {sigma!r}")
    n = Jb.shape[0]
    x = sigma * (n - 1)
    if n == 2:
        return (1.0 - x) * Jb[0] + x * Jb[1]
    k = min(max(int(round(x)), 1), n - 2)  # centre sample of the three
    t = x - k  # in [-1.5, 1.5], |t| <= 1 except next to the ends
    w_m = 0.5 * t * (t - 1.0)
    w_0 = 1.0 - t * t
    w_p = 0.5 * t * (t + 1.0)
    return w_m * Jb[k - 1] + w_0 * Jb[k] + w_p * Jb[k + 1]


def limit_scale(q_cmd: Sequence[float], qdot0: Sequence[float], delta: Sequence[float], dt: float,
                lo: Sequence[float], hi: Sequence[float]) -> float:
    """Largest ``alpha in [0, 1]`` such that adding ``alpha delta`` keeps the set-points in band.

    For each actuator ``j`` with the tip-mode set-point ``u_j = q_cmd_j + qdot0_j dt``:
    if ``delta_j`` moves it up (down), ``u_j + alpha delta_j dt`` must stay
    ``<= hi_j`` (``>= lo_j``); where ``u_j`` is already beyond that bound,
    ``alpha = 0`` (the correction may move a set-point back into the band,
    never further out).
    """
    alpha = 1.0
    for j in range(len(delta)):
        dj = delta[j] * dt
        if dj == 0.0:
            continue
        u = q_cmd[j] + qdot0[j] * dt
        room = (hi[j] - u) if dj > 0.0 else (lo[j] - u)
        a = room / dj
        if a < alpha:
            alpha = a if a > 0.0 else 0.0
    return alpha


def null_space_correction(J: ArrayLike, s: ArrayLike, A: ArrayLike, e: ArrayLike,
                          mu2: float = MU2) -> NDArray[np.float64] | None:
    """Actuator velocity ``dq`` in the null space of ``J`` that best realises ``A dq = e``.

    Parameters
    ----------
    J : (3, 6) array
        Tip Jacobian.
    s : (6,) array
        Actuator scales (``q_max - q_min``).
    A : (3m, 6) array
        Stacked Jacobians of the body points.
    e : (3m,) array
        Wanted changes of their velocities.
    mu2 : float
        Damping of the least squares.

    Returns
    -------
    ndarray (6,) or None
        ``dq = S N_s A_s^T (A_s N_s A_s^T + mu2 I)^-1 e`` (so ``J dq = 0`` to
        rounding); ``None`` when ``J S`` is near singular (the tip-mode
        resolution is damped there, so its null space is not exact).
    """
    J = np.asarray(J, dtype=float)
    S = np.asarray(s, dtype=float)
    Js = J * S
    M = Js @ Js.T
    tr = float(np.trace(M))
    if not tr > 0.0 or np.linalg.det(M) / (0.25 * tr * tr) < EPS_M:
        return None
    Ns = np.eye(6) - Js.T @ np.linalg.solve(M, Js)
    As = np.asarray(A, dtype=float) * S
    B = As @ Ns
    G = B @ As.T
    G[np.diag_indices_from(G)] += mu2
    w = B.T @ np.linalg.solve(G, np.asarray(e, dtype=float))
    return S * w


def _newly_blocked(dq: Sequence[float], q_cmd: Sequence[float], qdot: Sequence[float], dt: float,
                   lo: Sequence[float], hi: Sequence[float], blocked: int) -> int:
    """Bit mask of the actuators not in ``blocked`` that ``q_cmd + (qdot + dq) dt`` pushes beyond ``[lo, hi]``."""
    new = 0
    for j in range(6):
        if blocked >> j & 1:
            continue
        u = q_cmd[j] + (qdot[j] + dq[j]) * dt
        if (dq[j] > 0.0 and u > hi[j]) or (dq[j] < 0.0 and u < lo[j]):
            new |= 1 << j
    return new


def guarded_correction(J: ArrayLike, s: ArrayLike, A: ArrayLike, e: ArrayLike, q_cmd: Sequence[float],
                       qdot0: Sequence[float], dt: float, lo: Sequence[float], hi: Sequence[float],
                       mu2: float = MU2, passes: int = 3) -> tuple[NDArray[np.float64] | None, float, int]:
    """:func:`null_space_correction` that leaves actuators at their band alone, then :func:`limit_scale`.

    Each pass computes the correction with the scales of the blocked
    actuators set to 0 and blocks every further actuator it would push
    beyond ``[lo, hi]`` (set-point ``q_cmd + (qdot0 + dq) dt``); after
    ``passes`` passes (or when nothing new is blocked) the correction is
    scaled by :func:`limit_scale`.

    Returns
    -------
    (dq, alpha, blocked)
        The correction already scaled (``None`` if none is possible: the tip
        task is near singular or the blocked actuators leave ``J`` rank
        deficient), the scale ``alpha`` applied and the bit mask of the
        blocked actuators.
    """
    sc = np.array(s, dtype=float)
    blocked = 0
    dq = None
    for _ in range(passes):
        dq = null_space_correction(J, sc, A, e, mu2)
        if dq is None:
            return None, 0.0, blocked
        new = _newly_blocked(dq, q_cmd, qdot0, dt, lo, hi, blocked)
        if not new:
            break
        blocked |= new
        sc[[j for j in range(6) if new >> j & 1]] = 0.0
    assert dq is not None
    alpha = limit_scale(q_cmd, qdot0, dq, dt, lo, hi)
    return alpha * dq, alpha, blocked


# --------------------------------------------------------------------------- safety layer

#: Safety layer: clearance of the tube [m] at which a body point may no longer approach.
D_STOP = 0.004
#: Safety layer: gain [1/s] of the allowed approach speed ``K_SAFE (d - D_STOP)``.
K_SAFE = 2.0
#: Relative damping of the safety layer's tip restoration (of the trace of ``J_s P J_s^T``).
MU2_SAFE = 1e-7
#: Constraint directions below this fraction of the largest singular value are dropped.
RCOND_SAFE = 1e-6


def approach_limit(d: float, d_stop: float = D_STOP, k: float = K_SAFE) -> float:
    """Largest speed [m/s] a body point at tube clearance ``d`` may approach its obstacle with.

    ``k (d - d_stop)``: the velocity damper of Faverjon and Tournassoud -- the
    clearance can shrink at most exponentially towards ``d_stop`` (rate ``k``);
    below ``d_stop`` it is negative, the point must move away.
    """
    return k * (d - d_stop)


def safety_correction(J: ArrayLike, s: ArrayLike, N: ArrayLike, deficit: ArrayLike,
                      q_cmd: Sequence[float], qdot: Sequence[float], dt: float,
                      lo: Sequence[float], hi: Sequence[float], mu2: float = MU2_SAFE,
                      passes: int = 4) -> tuple[NDArray[np.float64] | None, int]:
    """Task-priority inversion: the body's constraints first, the tip task in their null space.

    Parameters
    ----------
    J : (3, 6) array
        Tip Jacobian.
    s : (6,) array
        Actuator scales (``q_max - q_min``).
    N : (m, 6) array
        One row per active constraint: ``n_i^T J_i`` (unit normal towards the obstacle
        times the arc point's Jacobian), so ``N qdot`` are the approach speeds.
    deficit : (m,) array
        How much each approach speed must drop (``n_i . v_i - approach_limit(d_i) > 0``).
    q_cmd, qdot, dt, lo, hi
        Set-points, the step's actuator velocity, period and the bounds the corrected
        set-points must keep (``q_cmd + (qdot + dq) dt`` in ``[lo, hi]``).

    Returns
    -------
    (dq, blocked)
        ``dq`` (6,) such that ``N (qdot + dq) = N qdot - deficit`` with the smallest
        range-scaled norm, plus the tip's restoration in the null space of
        ``N``: ``dq = S (d1 + (J_s P)^+ (-J_s d1))``, ``d1 = A^+ deficit``,
        ``A = N S``, ``P = I - A^+ A`` (pseudo-inverse by SVD, directions below
        ``RCOND_SAFE`` of the largest dropped; the restoration damped by ``mu2`` of its
        trace) -- so the tip velocity changes only as much as the constraints force it to.  Actuators that would leave ``[lo, hi]`` are taken out
        (their scale set to 0) and the rest re-solves (the correction is re-distributed).
        ``None`` when no correction within the bounds exists; ``blocked``: bit mask.
    """
    Jm = np.asarray(J, dtype=float)
    Nm = np.atleast_2d(np.asarray(N, dtype=float))
    e = -np.asarray(deficit, dtype=float)
    sc = np.array(s, dtype=float)
    blocked = 0
    m = Nm.shape[0]
    for _ in range(passes):
        A = Nm * sc
        Js = Jm * sc
        if not np.all(np.isfinite(A)):
            return None, blocked
        U, sv, Vt = np.linalg.svd(A, full_matrices=False)
        if sv.size == 0 or not sv[0] > 0.0:
            return None, blocked
        keep = sv > RCOND_SAFE * sv[0]
        Vr = Vt[keep].T
        d1 = Vr @ ((U[:, keep].T @ e) / sv[keep])
        P = np.eye(6) - Vr @ Vr.T  # the exact null space of the constraints kept
        B = Js @ P
        M = B @ B.T
        M[np.diag_indices(3)] += mu2 * max(1e-300, float(np.trace(M)))
        d2 = B.T @ np.linalg.solve(M, -(Js @ d1))
        dq = sc * (d1 + d2)
        new = _newly_blocked(dq, q_cmd, qdot, dt, lo, hi, blocked)
        if not new:
            return dq, blocked
        blocked |= new
        sc[[j for j in range(6) if new >> j & 1]] = 0.0
    return None, blocked

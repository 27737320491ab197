"""Independent numpy transcription of the SoftArm plant (docs/model.md#kinematics and #actuator-dynamics).

This module is the tests' reference for the C model in ``fmu_src/SoftArm``.  It
is written directly from the equations of ``docs/model.md`` and
shares no code with the FMU or with :mod:`softarm_fmu`:

* bending moment ``M = sum_i r_i x (0, 0, -f_i)`` with
  ``r_i = r (cos(2 pi i / 3), sin(2 pi i / 3), 0)``, i = 1, 2, 3 (the physical
  sign of docs/model.md#curvature, which differs from eq. 1 as printed in the paper);
* curvature vector ``k = (M_y, -M_x) / (E I)``, ``I = pi r^4 / 2``,
  ``kappa = |k|``, ``phi = atan2(k_y, k_x)`` (``phi = 0`` when ``kappa = 0``);
* length ``l = l0 (1 + F_tot / (E A))``, ``F_tot = (p - p0) A - sum_i f_i``,
  ``A = pi r^2``;
* backbone point at arc length ``s`` (arm frame, z up), with ``theta = kappa s``:
  ``(k_x s^2 g1(theta), k_y s^2 g1(theta), s g2(theta))``,
  ``g1(theta) = (1 - cos theta) / theta^2 = 0.5 sinc(theta / 2 pi)^2`` and
  ``g2(theta) = sin theta / theta = sinc(theta / pi)`` with numpy's
  *normalised* ``sinc`` (exact and smooth at ``theta = 0``);
* unit tangent at ``s``: the derivative of the point with respect to ``s``,
  ``(k_x s g2(theta), k_y s g2(theta), cos theta)``;
* world frame: ``x = (x_b, y_b, 0) + arm point``; ``body`` holds the points at
  ``s = l i / 10``, i = 0..10 (:func:`body_points`: any number of points);
* Jacobians ``J = d x_tip / d q`` and ``J_body[k] = d body[k] / d q`` by
  complex-step differentiation of these formulas (no code shared with the
  FMU's hyper-dual arithmetic).

The actuator dynamics (lag with time constant ``tau``, rate limit ``R`` and
range ``[lo, hi]``) are solved here in closed form, piecewise: the set-point is
clamped into the range, the state then moves at the constant rate ``R``
towards it while ``|error| > R tau`` and decays exponentially afterwards.
:func:`actuator_rhs` is the right-hand side of the same ODE so that the
closed form can itself be checked against a numerical integrator.

The sines and cosines of the tendon angles 2 pi/3, 4 pi/3 and 2 pi are used
with their exact values (-1/2, +-sqrt(3)/2, 1, 0) so that equal tensions give
an exactly straight arm, as the physics says.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Number of backbone samples in ``body``.
N_BODY = 11

#: Tendon angles theta_i = 2 pi i / 3, i = 1, 2, 3, as exact cosines and sines.
TENDON_COS = np.array([-0.5, -0.5, 1.0])
TENDON_SIN = np.array([np.sqrt(3.0) / 2.0, -np.sqrt(3.0) / 2.0, 0.0])


@dataclass(frozen=True)
class Plant:
    """Geometric and material parameters of the arm (Table 1 defaults).

    Parameters
    ----------
    r : float
        Cross-sectional radius and tendon offset [m].
    E : float
        Young's modulus [Pa].
    p0 : float
        Relaxed pressure [Pa].
    l0 : float
        Relaxed length [m].
    """

    r: float = 0.015
    E: float = 60000.0
    p0: float = 100000.0
    l0: float = 0.09

    @property
    def I(self) -> float:  # noqa: E743 - the paper's symbol
        """Second moment of area, pi r^4 / 2 (as the paper defines it)."""
        return np.pi * self.r**4 / 2.0

    @property
    def A(self) -> float:
        """Cross-sectional area, pi r^2."""
        return np.pi * self.r**2


@dataclass(frozen=True)
class Actuators:
    """Actuator dynamics and ranges, one entry per coordinate of q.

    Parameters
    ----------
    tau, rate_max, q_min, q_max : tuple of float
        Time constants [s] (0 = ideal), rate limits (0 = none), range bounds.
    """

    tau: tuple[float, ...] = (0.10, 0.10, 0.05, 0.05, 0.05, 0.10)
    rate_max: tuple[float, ...] = (0.10, 0.10, 20.0, 20.0, 20.0, 1.0e5)
    q_min: tuple[float, ...] = (-1.0, -1.0, 0.0, 0.0, 0.0, 1.0e5)
    q_max: tuple[float, ...] = (1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5)


# ---------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------


#: Below this |theta|, complex arguments use the power series (see :func:`_even_series`).
_SERIES_BELOW = 0.5


def _even_series(theta: NDArray, first: int) -> NDArray:
    """``sum_n (-1)^n theta^(2n) / (2n + first)!`` to n = 10 (error < 1e-26 for |theta| < 0.5).

    Only for complex arguments (complex-step differentiation): ``sin(y) / y``
    with a complex ``y`` of tiny real part cancels in its imaginary part, which
    would lose the derivative near straight configurations; the series has
    no cancellation.  ``first = 1`` gives g2, ``first = 2`` gives g1.
    """
    t2 = theta * theta
    out = np.zeros_like(theta)
    term = np.ones_like(theta) / float(np.prod(np.arange(1, first + 1)))
    for n in range(11):
        out = out + term
        term = -term * t2 / ((2 * n + first + 1) * (2 * n + first + 2))
    return out


def g1(theta: ArrayLike) -> NDArray:
    """``(1 - cos theta) / theta^2``, written as ``0.5 sinc(theta / 2 pi)^2``.

    ``1 - cos t = 2 sin^2(t / 2)``, so ``g1 = 0.5 (sin(t/2) / (t/2))^2``; numpy's
    ``sinc(x) = sin(pi x) / (pi x)`` is exact at 0 and accurate for every real
    argument.  Complex input (complex-step differentiation) below
    ``|theta| = 0.5`` is evaluated by the power series instead.
    """
    theta = np.asarray(theta)
    value = 0.5 * np.sinc(theta / (2.0 * np.pi)) ** 2
    if np.iscomplexobj(theta):
        value = np.where(np.abs(theta) < _SERIES_BELOW, _even_series(theta, 2), value)
    return value


def g2(theta: ArrayLike) -> NDArray:
    """``sin theta / theta``, written as ``sinc(theta / pi)`` (complex: as :func:`g1`)."""
    theta = np.asarray(theta)
    value = np.sinc(theta / np.pi)
    if np.iscomplexobj(theta):
        value = np.where(np.abs(theta) < _SERIES_BELOW, _even_series(theta, 1), value)
    return value


def tendon_positions(plant: Plant) -> NDArray:
    """Tendon attachment vectors r_i (rows), shape (3, 3)."""
    return plant.r * np.stack([TENDON_COS, TENDON_SIN, np.zeros(3)], axis=1)


def bending_moment(q: ArrayLike, plant: Plant) -> NDArray:
    """``M = sum_i r_i x (0, 0, -f_i)``, shape (..., 3)."""
    q = np.asarray(q)
    f = q[..., 2:5]
    forces = np.zeros(f.shape + (3,), dtype=np.result_type(f, float))
    forces[..., 2] = -f
    return np.sum(np.cross(tendon_positions(plant), forces), axis=-2)


def curvature_vector(q: ArrayLike, plant: Plant) -> NDArray:
    """``k = (M_y, -M_x) / (E I)``, shape (..., 2)."""
    M = bending_moment(q, plant)
    return np.stack([M[..., 1], -M[..., 0]], axis=-1) / (plant.E * plant.I)


def arm_length(q: ArrayLike, plant: Plant) -> NDArray:
    """``l = l0 (1 + F_tot / (E A))``, ``F_tot = (p - p0) A - sum f_i``."""
    q = np.asarray(q)
    F_tot = (q[..., 5] - plant.p0) * plant.A - np.sum(q[..., 2:5], axis=-1)
    return plant.l0 * (1.0 + F_tot / (plant.E * plant.A))


def _kappa(k: NDArray) -> NDArray:
    # sqrt(k.k), not abs(), so that complex-step perturbations pass through.
    return np.sqrt(k[..., 0] ** 2 + k[..., 1] ** 2)


def arm_point(k: NDArray, s: ArrayLike) -> NDArray:
    """Backbone point at arc length ``s`` in the arm frame, shape (..., 3)."""
    s = np.asarray(s)
    th = _kappa(k) * s
    a = s**2 * g1(th)
    return np.stack([k[..., 0] * a, k[..., 1] * a, s * g2(th)], axis=-1)


def arm_tangent(k: NDArray, s: ArrayLike) -> NDArray:
    """Unit tangent d(point)/ds at arc length ``s``, shape (..., 3)."""
    s = np.asarray(s)
    th = _kappa(k) * s
    b = s * g2(th)
    return np.stack([k[..., 0] * b, k[..., 1] * b, np.cos(th)], axis=-1)


def tip_position(q: ArrayLike, plant: Plant = Plant()) -> NDArray:
    """World tip position ``x_tip(q)``, shape (..., 3); complex-step safe."""
    q = np.asarray(q)
    k = curvature_vector(q, plant)
    base = np.stack([q[..., 0], q[..., 1], np.zeros_like(q[..., 0])], axis=-1)
    return base + arm_point(k, arm_length(q, plant))


def body_points(q: ArrayLike, plant: Plant = Plant(), n_body: int = N_BODY) -> NDArray:
    """World backbone points at ``s = l i / (n_body - 1)``, shape (..., n_body, 3); complex-step safe."""
    q = np.asarray(q)
    k = curvature_vector(q, plant)
    l = arm_length(q, plant)
    base = np.stack([q[..., 0], q[..., 1], np.zeros_like(l)], axis=-1)
    s = l[..., None] * (np.arange(n_body) / (n_body - 1))
    return base[..., None, :] + arm_point(k[..., None, :], s)


def kinematics(q: ArrayLike, plant: Plant = Plant(), n_body: int = N_BODY) -> dict[str, NDArray]:
    """All configuration outputs of the FMU for configurations ``q`` (..., 6).

    Returns
    -------
    dict
        ``kappa``, ``phi``, ``length`` of shape (...), ``x_tip``, ``t_tip`` of
        shape (..., 3) and ``body`` of shape (..., n_body, 3) (row ``i`` at
        ``s = l i / (n_body - 1)``).
    """
    q = np.asarray(q, dtype=float)
    k = curvature_vector(q, plant)
    kappa = _kappa(k)
    phi = np.where(kappa > 0.0, np.arctan2(k[..., 1], k[..., 0]), 0.0)
    l = arm_length(q, plant)
    base = np.stack([q[..., 0], q[..., 1], np.zeros_like(l)], axis=-1)
    body = body_points(q, plant, n_body)
    return {
        "kappa": kappa,
        "phi": phi,
        "length": l,
        "x_tip": base + arm_point(k, l),
        "t_tip": arm_tangent(k, l),
        "body": body,
    }


def jacobian_complex_step(q: ArrayLike, plant: Plant = Plant(), h: float = 1e-30) -> NDArray:
    """``d x_tip / d q`` (..., 3, 6) by complex-step differentiation.

    ``Im f(q + i h e_j) / h`` has no subtractive cancellation, so it is exact
    to rounding for any tiny ``h``; it is an independent reference for the
    FMU's analytic Jacobian, also at straight configurations.
    """
    q = np.asarray(q, dtype=float)
    J = np.empty(q.shape[:-1] + (3, 6))
    for j in range(6):
        qc = q.astype(complex)
        qc[..., j] += 1j * h
        J[..., :, j] = np.imag(tip_position(qc, plant)) / h
    return J


def body_jacobian_complex_step(q: ArrayLike, plant: Plant = Plant(), n_body: int = N_BODY,
                               h: float = 1e-30) -> NDArray:
    """``d body[k] / d q`` (..., n_body, 3, 6) by complex-step differentiation of :func:`body_points`.

    As :func:`jacobian_complex_step`, point by point: exact to rounding, also at
    straight configurations (g1 and g2 of a complex argument near 0 come from
    their series, so the even functions of theta need no real square root).
    """
    q = np.asarray(q, dtype=float)
    Jb = np.empty(q.shape[:-1] + (n_body, 3, 6))
    for j in range(6):
        qc = q.astype(complex)
        qc[..., j] += 1j * h
        Jb[..., :, :, j] = np.imag(body_points(qc, plant, n_body)) / h
    return Jb


def central_difference(f, q: NDArray, steps: ArrayLike) -> NDArray:
    """Central differences ``(f(q + h_j e_j) - f(q - h_j e_j)) / (2 h_j)``.

    Parameters
    ----------
    f : callable
        Maps one configuration (6,) to an array of any shape ``S``.
    q : ndarray, shape (6,)
        Point of differentiation.
    steps : array_like, shape (6,)
        Step ``h_j`` per coordinate.

    Returns
    -------
    ndarray, shape ``S + (6,)``
    """
    cols = []
    for j, h in enumerate(np.asarray(steps, dtype=float)):
        e = np.zeros(6)
        e[j] = h
        cols.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2.0 * h))
    return np.stack(cols, axis=-1)


# ---------------------------------------------------------------------------
# actuator dynamics
# ---------------------------------------------------------------------------


def clamp_setpoint(u: ArrayLike, act: Actuators = Actuators()) -> NDArray:
    """Set-point clamped into ``[q_min, q_max]``."""
    return np.minimum(np.maximum(np.asarray(u, dtype=float), act.q_min), act.q_max)


def actuator_rhs(x: ArrayLike, u: ArrayLike, act: Actuators = Actuators()) -> NDArray:
    """``dq/dt = clip((clamp(u) - q) / tau, -R, R)`` (R = 0: no limit).

    Only defined for ``tau > 0``.
    """
    x = np.asarray(x, dtype=float)
    e = clamp_setpoint(u, act) - x
    tau = np.asarray(act.tau, dtype=float)
    R = np.asarray(act.rate_max, dtype=float)
    v = e / tau
    return np.where(R > 0.0, np.clip(v, -R, R), v)


def _actuator_exact_scalar(x0: float, uc: float, tau: float, R: float, t: float) -> float:
    """Closed-form state after time ``t`` for a constant clamped set-point."""
    if tau == 0.0:
        return uc
    e0 = uc - x0
    if R == 0.0 or abs(e0) <= R * tau:
        return uc - e0 * np.exp(-t / tau)
    # Rate-limited ramp until |e| = R tau, at time t1; exponential afterwards.
    sgn = 1.0 if e0 > 0.0 else -1.0
    t1 = (abs(e0) - R * tau) / R
    if t <= t1:
        return x0 + sgn * R * t
    return uc - sgn * R * tau * np.exp(-(t - t1) / tau)


def actuator_exact(x0: ArrayLike, u: ArrayLike, t: float, act: Actuators = Actuators()) -> NDArray:
    """State of the six actuators after holding set-point ``u`` for time ``t``.

    Parameters
    ----------
    x0 : array_like, shape (6,)
        Initial state (inside the range).
    u : array_like, shape (6,)
        Set-point (clamped into the range first).
    t : float
        Elapsed time [s], >= 0.
    act : Actuators
        Dynamics and ranges.
    """
    uc = clamp_setpoint(u, act)
    return np.array([
        _actuator_exact_scalar(float(x0[j]), float(uc[j]), float(act.tau[j]),
                               float(act.rate_max[j]), float(t))
        for j in range(6)
    ])


def actuator_trajectory(x0: ArrayLike, schedule: list[tuple[float, ArrayLike]],
                        times: ArrayLike, act: Actuators = Actuators()) -> NDArray:
    """States at ``times`` for a piecewise-constant set-point ``schedule``.

    Parameters
    ----------
    x0 : array_like, shape (6,)
        State at time 0.
    schedule : list of (t_start, u)
        Set-point ``u`` applies from ``t_start`` (ascending, first at 0).
    times : array_like
        Ascending output times >= 0.
    """
    x0 = np.asarray(x0, dtype=float)
    ends = [s for s, _ in schedule[1:]] + [np.inf]
    out = []
    for t in np.asarray(times, dtype=float):
        x = x0.copy()
        for (ts, u), te in zip(schedule, ends):
            if t <= ts:
                break
            x = actuator_exact(x, u, min(t, te) - ts, act)
        out.append(x)
    return np.array(out)

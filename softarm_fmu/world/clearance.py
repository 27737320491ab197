"""Clearance of the arm's constant-curvature backbone (and of its tube) to the obstacles.

The backbone is the arc of ``fmu_src/SoftArm/model.c`` (``arm_point``): base
``b = (bx, by, 0)`` on the floor, arm pointing up (+z) at ``s = 0``, bending in
the vertical plane through ``e = (cos phi, sin phi, 0)`` with curvature
``kappa >= 0``; with ``theta = kappa s``,

.. math::

    p(s) = b + e \\, \\frac{1 - \\cos\\theta}{\\kappa} + e_z \\, \\frac{\\sin\\theta}{\\kappa}
         = b + (k_x s^2 g_1, k_y s^2 g_1, s g_2),\\quad
    g_1 = \\frac{1-\\cos\\theta}{\\theta^2},\\ g_2 = \\frac{\\sin\\theta}{\\theta},

``(k_x, k_y) = kappa (cos phi, sin phi)``, for ``0 <= s <= l``, written with
``g1, g2`` so that it is exact and smooth at ``kappa = 0`` (a vertical segment).
``s`` is arc length (``|p'(s)| = 1``) and ``|p''(s)| = kappa``.  The FMU's
``body`` output holds ``p(l i / 10)``, i = 0..10 (:func:`body_points`).

For each configuration and obstacle the kernels return the minimum over the arc
of the obstacle's signed distance (negative inside a solid), the arc length
``s*`` where it is attained, the arc point ``p(s*)`` and the obstacle's
closest (surface) point to it, ``obstacle_point`` (so ``obstacle_point -
point`` is the vector from the body to the obstacle).  The tube of radius ``r``
about the arc (the whole arm) has clearance ``distance - r`` with the same
``s*`` and points (``radius=`` argument, :func:`tube_clearances`).

Exactness
---------
*Sphere* (closed form).  In the arc's plane, with ``w = c - b`` the sphere
centre relative to the base, ``x' = w . e``, ``z' = w_z``, the angle of the
centre seen from the circle's centre ``b + e / kappa``, measured like
``theta``, is ``alpha = atan2(kappa z', 1 - kappa x')``.  The squared distance
to the circle is ``h^2 + rho^2 + R^2 - 2 R rho cos(theta - alpha)`` (``R = 1 /
kappa``, ``rho`` the in-plane and ``h`` the out-of-plane offset of the centre),
increasing in the angular distance ``|theta - alpha|`` (mod 2 pi), so the closest arc point is at
``theta = alpha`` (or ``alpha + 2 pi``) if that lies in ``[0, kappa l]`` and
otherwise at the arc end nearer in angle, i.e. the nearer of ``p(0)``,
``p(l)`` (compared by their actual distances).  ``s* = alpha / kappa`` tends
to ``z'`` as ``kappa -> 0`` (the projection onto the straight segment), which
is used at ``kappa = 0``: the result is continuous in ``kappa``.

*Rectangle (plate), Box and any other Obstacle* (sampling + refinement, with a
proven bound).  ``f(s) = sd(p(s))`` is 1-Lipschitz in ``s`` (``sd`` is
1-Lipschitz in space and ``|p'| = 1``).  With ``n`` samples ``s_j = j h``,
``h = l / (n - 1)``, every ``s`` is within ``h / 2`` of a sample, so the
sampled minimum exceeds the true minimum by at most ``h / 2``; more sharply,
on ``[s_j, s_j+1]`` ``f >= (f_j + f_j+1 - h) / 2``, and ``bound`` reports
``distance - min_j (f_j + f_j+1 - h) / 2`` (clipped at 0, always ``<= h/2``).
The ``n_brackets`` lowest sampled local minima are then refined by a
vectorised golden-section search on the bracketing triple
``(s_j-1, s_j, s_j+1)``, which keeps ``f(x) <= f(a), f(b)`` and so always
contains a local minimiser; it stops when ``b - a <= tol``, so the returned
point is within ``tol`` of a local minimiser and (Lipschitz) its value within
``tol`` of that local minimum.  The returned distance is ``f`` evaluated at an
actual arc point and never above the sampled minimum, hence always

    ``true_min <= distance <= true_min + bound``,  ``bound <= h / 2``,

and ``distance`` equals the true minimum to ``tol`` (1e-10 m) whenever the
global minimiser lies in a refined bracket on which ``f`` has a single local
minimum.  Sharper: for a convex obstacle (all three types) ``sd`` is convex
and 1-Lipschitz, so ``f(s) + kappa s^2 / 2`` is convex (second differences
of ``f`` are ``>= -kappa``); at any local minimiser ``s0`` this gives
``f(t) >= f(s0) - kappa (t - s0)^2 / 2``, so even a second local minimum
inside the same bracket (width ``2h``) can be lower by at most
``2 kappa h^2``.  Measured against brute force (1e5 samples + refinement),
the refined results agree to ~1e-12 m (tests/test_clearance.py).  A bracket at an arc
end is not searched where the obstacle's tangent plane at the end point proves that no
point of the bracket is nearer (``sd`` is convex; :func:`_end_is_minimum`): its result is
the end sample itself, where a search would wander by rounding at most.

All functions broadcast the configuration arguments ``bx, by, kappa, phi, l``
(any common shape ``S``, e.g. ``(T,)`` for a recording) and return arrays of
shape ``S`` (one obstacle) or ``S + (M,)`` (a list of ``M`` obstacles).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import BuildError, ParameterError
from .obstacles import Box, Obstacle, Rectangle, Sphere

__all__ = [
    "Clearance", "arc_points", "body_points", "arc_clearance", "arc_clearances",
    "tube_clearances", "min_tube_clearance", "tube_closest", "local_clearances", "local_contacts",
]

_TWO_PI = 2.0 * math.pi
_GOLD = 0.38196601125010515  # (3 - sqrt 5) / 2
_KAPPA_TINY = 1e-100  # below: s* of the sphere kernel is the straight-segment projection z'

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class Clearance:
    """Closest approach of arc(s) to obstacle(s); every field has the query's shape.

    Attributes
    ----------
    distance : ndarray, shape S (or S + (M,))
        Minimum over the arc of the obstacle's signed distance, minus ``radius``
        (the tube clearance); negative = penetration [m].
    s : ndarray
        Arc length of the closest arc point [m], ``0 <= s <= l``.
    point : ndarray, shape ... + (3,)
        Closest point on the arc (backbone), ``p(s)``.
    obstacle_point : ndarray, shape ... + (3,)
        The obstacle's closest surface point to ``point``; ``obstacle_point -
        point`` is the vector from the body to the obstacle.
    bound : ndarray
        Proven bound: the exact minimum lies in ``[distance - bound, distance]``
        (0 for spheres, ``<= h / 2`` for sampled obstacles).
    """

    distance: Floats
    s: Floats
    point: Floats
    obstacle_point: Floats
    bound: Floats

    @property
    def vector(self) -> Floats:
        """``obstacle_point - point``, from the body to the obstacle."""
        return self.obstacle_point - self.point


# -- configurations and arc points -------------------------------------------

def _configs(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike,
             l: ArrayLike) -> tuple[tuple[int, ...], list[Floats]]:
    arrs = [np.asarray(a, dtype=float) for a in (bx, by, kappa, phi, l)]
    if any(a.shape != arrs[0].shape for a in arrs[1:]):
        arrs = np.broadcast_arrays(*arrs)
    flat = np.stack(arrs).reshape(5, -1)  # one check of all five, the names only on failure
    if not np.isfinite(flat).all():
        name, a = next((n, a) for n, a in zip(("bx", "by", "kappa", "phi", "l"), arrs) if not np.all(np.isfinite(a)))
        raise ParameterError(f"{name} must be finite, got {a!r}")
    if (flat[2] < 0).any():
        raise ParameterError(f"kappa must be >= 0, got min {arrs[2].min()!r}")
    if (flat[4] < 0).any():
        raise ParameterError(f"l must be >= 0, got min {arrs[4].min()!r}")
    return arrs[0].shape, list(flat)


def _arc_xyz(bx: Floats, by: Floats, kappa: Floats, cphi: Floats, sphi: Floats,
             s: Floats) -> tuple[Floats, Floats, Floats]:
    """Coordinates of ``p(s)`` (broadcasting), the formula of model.c ``arm_point``."""
    # with psi = theta / 2: (1 - cos theta) / kappa = 2 sin^2 psi / kappa and
    # sin theta / kappa = 2 sin psi cos psi / kappa; kappa -> 0: (0, s)
    tiny = kappa < _KAPPA_TINY
    k = np.where(tiny, 1.0, kappa)
    psi = 0.5 * k * s
    sp, cp = np.sin(psi), np.cos(psi)
    two_sp_k = 2.0 * sp / k
    r = np.where(tiny, 0.0, two_sp_k * sp)
    z = np.where(tiny, s, two_sp_k * cp)
    return bx + r * cphi, by + r * sphi, z


def arc_points(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike,
               s: ArrayLike) -> Floats:
    """Backbone points ``p(s)`` in the world frame.

    Parameters
    ----------
    bx, by : array_like
        Base position [m] (the base is at height 0).
    kappa : array_like
        Curvature [1/m], ``>= 0``.
    phi : array_like
        Bending-plane angle [rad].
    s : array_like
        Arc length(s) [m]; all arguments broadcast together.

    Returns
    -------
    ndarray, shape ``broadcast + (3,)``
    """
    a = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (bx, by, kappa, phi, s)))
    x, y, z = _arc_xyz(a[0], a[1], a[2], np.cos(a[3]), np.sin(a[3]), a[4])
    return np.stack([x, y, z], axis=-1)


def body_points(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike, l: ArrayLike,
                n: int = 11) -> Floats:
    """The FMU's ``body``: ``p(l k / (n - 1))``, k = 0..n-1, shape ``S + (n, 3)``."""
    frac = np.arange(n) / (n - 1)
    b = [np.asarray(x, dtype=float)[..., None] for x in (bx, by, kappa, phi)]
    return arc_points(*b, np.asarray(l, dtype=float)[..., None] * frac)


# -- signed-distance kernels on coordinate arrays ----------------------------

SdFn = Callable[[Floats, Floats, Floats], Floats]


def _sd_kernel(ob: Obstacle) -> SdFn:
    """``(X, Y, Z) -> sd`` for coordinate arrays of any shape (same values as
    ``ob.signed_distance``, without stacking into (..., 3))."""
    if isinstance(ob, Rectangle):
        cx, cy, cz = (float(v) for v in ob.center)
        ux, uy, uz = (float(v) for v in ob.u)
        vx, vy, vz = (float(v) for v in ob.v)
        nx, ny, nz = (float(v) for v in ob.normal)
        ha, hb = 0.5 * float(ob.size[0]), 0.5 * float(ob.size[1])

        def sd_rect(X: Floats, Y: Floats, Z: Floats) -> Floats:
            dx, dy, dz = X - cx, Y - cy, Z - cz
            ea = np.maximum(np.abs(dx * ux + dy * uy + dz * uz) - ha, 0.0)
            eb = np.maximum(np.abs(dx * vx + dy * vy + dz * vz) - hb, 0.0)
            w = dx * nx + dy * ny + dz * nz
            return np.sqrt(ea * ea + eb * eb + w * w)

        return sd_rect
    if isinstance(ob, Box):
        cx, cy, cz = (float(v) for v in ob.center)
        hx, hy, hz = (0.5 * float(v) for v in ob.size)

        def sd_box(X: Floats, Y: Floats, Z: Floats) -> Floats:
            dx, dy, dz = np.abs(X - cx) - hx, np.abs(Y - cy) - hy, np.abs(Z - cz) - hz
            ox, oy, oz = np.maximum(dx, 0.0), np.maximum(dy, 0.0), np.maximum(dz, 0.0)
            inside = np.minimum(np.maximum(np.maximum(dx, dy), dz), 0.0)
            return np.sqrt(ox * ox + oy * oy + oz * oz) + inside

        return sd_box

    def sd_generic(X: Floats, Y: Floats, Z: Floats) -> Floats:
        return np.asarray(ob.signed_distance(np.stack([X, Y, Z], axis=-1)), dtype=float)

    return sd_generic


GradFn = Callable[[Floats, Floats, Floats], tuple[Floats, Floats, Floats]]


def _grad_kernel(ob: Obstacle) -> GradFn | None:
    """``(X, Y, Z) -> grad sd`` where ``sd > 0`` (there the distance to a convex set is
    differentiable, its gradient the unit vector from the closest point), NaN elsewhere; ``None``
    for an obstacle without one (its end brackets are always searched)."""
    if isinstance(ob, Rectangle):
        cx, cy, cz = (float(v) for v in ob.center)
        ux, uy, uz = (float(v) for v in ob.u)
        vx, vy, vz = (float(v) for v in ob.v)
        ha, hb = 0.5 * float(ob.size[0]), 0.5 * float(ob.size[1])

        def grad_rect(X: Floats, Y: Floats, Z: Floats) -> tuple[Floats, Floats, Floats]:
            dx, dy, dz = X - cx, Y - cy, Z - cz
            a = np.minimum(np.maximum(dx * ux + dy * uy + dz * uz, -ha), ha)
            b = np.minimum(np.maximum(dx * vx + dy * vy + dz * vz, -hb), hb)
            ex, ey, ez = dx - a * ux - b * vx, dy - a * uy - b * vy, dz - a * uz - b * vz
            n = np.sqrt(ex * ex + ey * ey + ez * ez)
            k = np.where(n > 0.0, 1.0 / np.where(n > 0.0, n, 1.0), np.nan)
            return ex * k, ey * k, ez * k

        return grad_rect
    if isinstance(ob, Box):
        cx, cy, cz = (float(v) for v in ob.center)
        hx, hy, hz = (0.5 * float(v) for v in ob.size)

        def grad_box(X: Floats, Y: Floats, Z: Floats) -> tuple[Floats, Floats, Floats]:
            dx, dy, dz = X - cx, Y - cy, Z - cz
            ox, oy, oz = (np.maximum(np.abs(dx) - hx, 0.0), np.maximum(np.abs(dy) - hy, 0.0),
                          np.maximum(np.abs(dz) - hz, 0.0))
            n = np.sqrt(ox * ox + oy * oy + oz * oz)
            k = np.where(n > 0.0, 1.0 / np.where(n > 0.0, n, 1.0), np.nan)
            return np.sign(dx) * ox * k, np.sign(dy) * oy * k, np.sign(dz) * oz * k

        return grad_box
    return None


# -- per-obstacle kernels on flat configuration arrays (P,) -----------------

def _sphere_min(c: Floats, rad: float, bx: Floats, by: Floats, kappa: Floats, phi: Floats,
                l: Floats) -> tuple[Floats, Floats, Floats, Floats, Floats]:
    """Closed form: s*, distance, point coordinates of the arc closest to sphere (c, rad)."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    wx, wy, wz = c[0] - bx, c[1] - by, c[2]
    xp = wx * cphi + wy * sphi          # along e
    zp = wz + 0.0 * bx                  # along e_z (broadcast to (P,))
    th_end = kappa * l
    alpha = np.arctan2(kappa * zp, 1.0 - kappa * xp)
    tiny = kappa < _KAPPA_TINY
    ksafe = np.where(tiny, 1.0, kappa)
    s_a = np.where(tiny, zp, alpha / ksafe)
    s_b = np.where(tiny, np.inf, (alpha + _TWO_PI) / ksafe)
    in_a = (alpha >= 0.0) & (s_a <= l) & (s_a >= 0.0)
    in_b = (alpha < 0.0) & (alpha + _TWO_PI <= th_end) & ~tiny
    # ends: compared by their actual distances (robust as kappa -> 0)
    x0, y0, z0 = bx, by, 0.0 * bx
    x1, y1, z1 = _arc_xyz(bx, by, kappa, cphi, sphi, l)
    d0 = (x0 - c[0]) ** 2 + (y0 - c[1]) ** 2 + (z0 - c[2]) ** 2
    d1 = (x1 - c[0]) ** 2 + (y1 - c[1]) ** 2 + (z1 - c[2]) ** 2
    s_end = np.where(d1 < d0, l, 0.0)
    s = np.where(in_a, s_a, np.where(in_b, s_b, s_end))
    s = np.clip(s, 0.0, l)
    x, y, z = _arc_xyz(bx, by, kappa, cphi, sphi, s)
    dist = np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) - rad
    return s, dist, x, y, z


def _refine_triples(f: SdFn, bx: Floats, by: Floats, kappa: Floats, cphi: Floats, sphi: Floats,
                    a: Floats, x: Floats, b: Floats, fa: Floats, fx: Floats, fb: Floats,
                    tol: float, max_iter: int = 200, prune: bool = False) -> tuple[Floats, Floats]:
    """Vectorised Brent-type bounded minimiser on bracketing triples (1-D arrays).

    Keeps ``a <= x <= b`` with ``f(x) <= f(a), f(b)`` (so ``[a, b]`` always
    holds a local minimiser) and stops when ``b - a <= tol``.  Each step is a
    parabolic step through ``(a, x, b)`` if it falls inside the bracket and is
    shorter than half the step before last, else a golden-section step into
    the larger part; steps are at least ``tol / 4`` long so that the bracket
    closes from both sides; a bracket that has not halved within three steps
    takes a golden step.  A triple's result is taken when it has converged; converged
    triples leave the working set once they are a quarter of it (until then they go on
    stepping, unread: every operation is per element, so the others' values are the same
    as with the set compacted at every step).

    ``prune``: only the smallest result is wanted.  Every third step, a triple whose
    1-Lipschitz lower bound over its bracket, ``min((f(a) + f(x) - (x - a)) / 2, (f(x) + f(b)
    - (b - x)) / 2)``, exceeds the smallest ``f(x)`` of all (plus :data:`_CLOSEST_MARGIN`)
    cannot end below it and stops, with ``f = inf``; the others' values are unchanged.

    Returns
    -------
    x, f(x) : ndarray
    """
    x_out, f_out = x.copy(), fx.copy()
    idx = np.arange(x.size)
    delta = 0.25 * tol
    e_prev = b - a  # step before last
    d_last = b - a
    w_mark = b - a  # bracket width at the last check (every 3rd step)
    taken = np.zeros(x.size, dtype=bool)  # converged, result taken (working-set order)
    n_taken = 0
    for it in range(max_iter):
        done = ~taken & ~(b - a > tol)
        if done.any():
            x_out[idx[done]], f_out[idx[done]] = x[done], fx[done]
            taken |= done
            n_taken += int(np.count_nonzero(done))
            if n_taken == idx.size:
                break
            if 4 * n_taken >= idx.size:
                keep = ~taken
                idx, a, x, b, fa, fx, fb, e_prev, d_last, w_mark, bx, by, kappa, cphi, sphi = (
                    v[keep] for v in (idx, a, x, b, fa, fx, fb, e_prev, d_last, w_mark,
                                      bx, by, kappa, cphi, sphi))
                taken = np.zeros(idx.size, dtype=bool)
                n_taken = 0
        # safeguard: a bracket that did not halve in 3 steps takes a golden step
        force = None
        if it % 3 == 2:
            if prune:  # f_out: taken results, the start values of the others, inf for those out
                best = min(float(np.min(fx[~taken])), float(np.min(f_out)))
                lb = np.minimum(fa + fx - (x - a), fx + fb - (b - x)) * 0.5
                out = ~taken & (lb > best + _CLOSEST_MARGIN)
                if out.any():
                    x_out[idx[out]], f_out[idx[out]] = x[out], np.inf
                    taken |= out
                    n_taken += int(np.count_nonzero(out))
                    if n_taken == idx.size:
                        break
            force = (b - a) > 0.5 * w_mark
            w_mark = b - a
        # each difference once (the same values as written out at every use)
        xa, xb, bx_ = x - a, x - b, b - x
        dfb, dfa = fx - fb, fx - fa
        num = xa * xa * dfb - xb * xb * dfa
        den = 2.0 * (xa * dfb - xb * dfa)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = -num / den
        right = bx_ >= xa
        u_par = x + step
        use_par = (np.isfinite(step) & (np.abs(step) < 0.5 * np.abs(e_prev))
                   & (u_par > a + delta) & (u_par < b - delta))
        if force is not None:
            use_par &= ~force
        step = np.where(use_par, step, np.where(right, _GOLD * bx_, -_GOLD * xa))
        step = np.where(np.abs(step) < delta, np.where(right, delta, -delta), step)
        e_prev = np.where(use_par, d_last, np.where(right, bx_, xa))
        d_last = step
        u = x + step
        fu = f(*_arc_xyz(bx, by, kappa, cphi, sphi, u))
        better = fu < fx
        hi = u > x
        # better: (x, u, b) or (a, u, x); worse: (a, x, u) or (u, x, b)
        to_a = better == hi      # the bracket's left end moves
        to_b = ~to_a
        moved, f_moved = np.where(better, x, u), np.where(better, fx, fu)
        a_new = np.where(to_a, moved, a)
        fa = np.where(to_a, f_moved, fa)
        b = np.where(to_b, moved, b)
        fb = np.where(to_b, f_moved, fb)
        a = a_new
        x = np.where(better, u, x)
        fx = np.where(better, fu, fx)
    else:
        x_out[idx[~taken]], f_out[idx[~taken]] = x[~taken], fx[~taken]
    return x_out, f_out


def _sample(f: SdFn, bx: Floats, by: Floats, kappa: Floats, phi: Floats, l: Floats,
            n_samples: int) -> tuple[Floats, Floats, Floats, Floats, Floats]:
    """The sampling stage of :func:`_sampled_min`: ``(fj (P, n), h, lb, cphi, sphi)``.

    ``lb`` is the proven lower bound of the row's minimum over the arc (1-Lipschitz over
    every sample interval); every operation is per row.
    """
    cphi, sphi = np.cos(phi)[:, None], np.sin(phi)[:, None]
    B = [bx[:, None], by[:, None], kappa[:, None]]
    h = l / (n_samples - 1)
    grid = l[:, None] * (np.arange(n_samples) / (n_samples - 1))          # (P, n)
    fj = f(*_arc_xyz(*B, cphi, sphi, grid))                                 # (P, n)
    # Lipschitz lower bound over every sample interval
    lb = 0.5 * (fj[:, :-1] + fj[:, 1:] - h[:, None]).min(axis=1) if n_samples > 1 else fj[:, 0]
    return fj, h, lb, cphi, sphi


def _end_is_minimum(grad: GradFn, bx: Floats, by: Floats, kappa: Floats, cphi: Floats, sphi: Floats,
                    s: Floats, h: Floats, at_start: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Brackets at an arc end ``s`` (``0`` where ``at_start``, else ``l``) of width ``h`` whose
    minimum is that end.

    ``sd`` is convex, so at a point ``p0 = p(s)`` where it is differentiable (``sd > 0``) it lies
    above its tangent plane everywhere: ``f(s') >= f(s) + g . (p(s') - p0)``, ``g = grad sd(p0)``.
    A distance ``delta`` into the bracket, ``p(s') - p0 = (t sin(kappa delta) + N (1 - cos(kappa
    delta))) / kappa`` with ``t = +-p'(s)`` pointing into it and ``N = p''(s) / kappa``, so the
    bound is ``(g.t sin + g.N (1 - cos)) / kappa``; divided by ``sin > 0`` it is
    ``g.t + g.N tan(kappa delta / 2)``, linear in the tangent, so it is ``>= 0`` over the whole
    bracket iff ``g.t >= 0`` and ``g.t + g.N tan(kappa h / 2) >= 0`` (for ``kappa h < 3``; at
    ``kappa = 0`` the bound is ``g.t delta``).  Then no point of the bracket is below the end,
    and its end sample is its minimum (a search returns it to within rounding).
    """
    X, Y, Z = _arc_xyz(bx, by, kappa, cphi, sphi, s)
    th = kappa * s
    st, ct = np.sin(th), np.cos(th)
    gx, gy, gz = grad(X, Y, Z)
    ge = gx * cphi + gy * sphi
    gt = ge * st + gz * ct                                           # g . p'(s)
    gn = ge * ct - gz * st                                           # g . p''(s) / kappa
    into = np.where(at_start, gt, -gt)
    half = 0.5 * kappa * h
    t = np.minimum(half, 1.5)
    ok = (into >= 0.0) & (into + gn * (np.sin(t) / np.cos(t)) >= 0.0) & (half < 1.5)
    return ok & np.isfinite(gt)


def _refine_sampled(f: SdFn, bx: Floats, by: Floats, kappa: Floats, cphi: Floats, sphi: Floats,
                    fj: Floats, h: Floats, lb: Floats, n_brackets: int, tol: float,
                    grad: GradFn | None = None, only_min: bool = False) -> tuple[Floats, Floats, Floats]:
    """The refinement stage of :func:`_sampled_min` on sampled rows: ``s*, distance, bound``.

    With ``grad`` (:func:`_grad_kernel`), a bracket at an arc end that :func:`_end_is_minimum`
    proves to have its minimum there is not searched: its result is its end sample.
    ``only_min``: only the smallest distance over the rows is wanted (and its ``s``); a row
    that cannot hold it may end with ``inf`` (``prune`` of :func:`_refine_triples`).
    """
    n_samples = fj.shape[1]
    # sampled local minima (ends have one neighbour), the n_brackets lowest
    pad = np.pad(fj, ((0, 0), (1, 1)), constant_values=np.inf)
    is_min = (fj <= pad[:, :-2]) & (fj <= pad[:, 2:])
    k = min(n_brackets, n_samples)
    key = np.where(is_min, fj, np.inf)
    j = np.argsort(key, axis=1, kind="stable")[:, :k]                      # (P, k)
    valid = np.isfinite(np.take_along_axis(key, j, axis=1))
    valid[:, 0] = True                                                      # the global sampled min
    jm, jp = np.maximum(j - 1, 0), np.minimum(j + 1, n_samples - 1)
    fx = np.take_along_axis(fj, j, axis=1)
    # a bracket's points are within h of its sample s_j, so (1-Lipschitz) it cannot
    # go below f_j - h: skip brackets that cannot beat the best sample
    valid &= fx - h[:, None] <= fx[:, :1]
    rows, cols = np.nonzero(valid)
    hr = h[rows]
    jr, jmr, jpr = j[rows, cols], jm[rows, cols], jp[rows, cols]
    xr, fr = jr * hr, fx[rows, cols]
    search = np.ones(rows.size, dtype=bool)
    end = np.flatnonzero((jr == 0) | (jr == n_samples - 1))
    if grad is not None and end.size:
        re = rows[end]
        search[end] = ~_end_is_minimum(grad, bx[re], by[re], kappa[re], cphi[re, 0], sphi[re, 0], xr[end],
                                       hr[end], jr[end] == 0)
    w, rw = np.flatnonzero(search), rows[search]
    if w.size:
        xr[w], fr[w] = _refine_triples(
            f, bx[rw], by[rw], kappa[rw], cphi[rw, 0], sphi[rw, 0],
            jmr[w] * hr[w], xr[w], jpr[w] * hr[w], fj[rw, jmr[w]], fr[w], fj[rw, jpr[w]], tol,
            prune=only_min)
    x = np.zeros_like(fx)
    fx = np.full_like(fx, np.inf)
    x[rows, cols], fx[rows, cols] = xr, fr
    best = np.argmin(fx, axis=1)[:, None]
    s = np.take_along_axis(x, best, axis=1)[:, 0]
    d = np.take_along_axis(fx, best, axis=1)[:, 0]
    bound = np.maximum(d - lb, 0.0)
    return s, d, bound


def _sampled_min(f: SdFn, bx: Floats, by: Floats, kappa: Floats, phi: Floats, l: Floats,
                 n_samples: int, n_brackets: int, tol: float,
                 grad: GradFn | None = None) -> tuple[Floats, Floats, Floats]:
    """Sampling + golden refinement (see module docstring): s*, distance, bound."""
    fj, h, lb, cphi, sphi = _sample(f, bx, by, kappa, phi, l, n_samples)
    return _refine_sampled(f, bx, by, kappa, cphi, sphi, fj, h, lb, n_brackets, tol, grad)


def _one_obstacle(ob: Obstacle, bx: Floats, by: Floats, kappa: Floats, phi: Floats, l: Floats,
                  n_samples: int, n_brackets: int, tol: float
                  ) -> tuple[Floats, Floats, Floats, Floats, Floats]:
    """(distance, s, point (P, 3), obstacle_point (P, 3), bound) for flat configs."""
    if isinstance(ob, Sphere):
        s, d, x, y, z = _sphere_min(ob.center, ob.radius, bx, by, kappa, phi, l)
        bound = np.zeros_like(d)
        pt = np.stack([x, y, z], axis=-1)
    else:
        s, d, bound = _sampled_min(_sd_kernel(ob), bx, by, kappa, phi, l,
                                   n_samples, n_brackets, tol, _grad_kernel(ob))
        pt = np.stack(_arc_xyz(bx, by, kappa, np.cos(phi), np.sin(phi), s), axis=-1)
    return d, s, pt, np.asarray(ob.closest_point(pt), dtype=float).reshape(pt.shape), bound


def _check_opts(n_samples: int, n_brackets: int, tol: float) -> None:
    if int(n_samples) != n_samples or n_samples < 2:
        raise ParameterError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    if int(n_brackets) != n_brackets or n_brackets < 1:
        raise ParameterError(f"n_brackets must be an integer >= 1, got {n_brackets!r}")
    if not (math.isfinite(tol) and tol > 0):
        raise ParameterError(f"tol must be a positive number, got {tol!r}")


# -- public API ---------------------------------------------------------------

def arc_clearance(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike, l: ArrayLike,
                  obstacle: Obstacle, *, radius: float = 0.0, n_samples: int = 33,
                  n_brackets: int = 2, tol: float = 1e-10) -> Clearance:
    """Closest approach of the arc (or, with ``radius``, of the tube) to one obstacle.

    Parameters
    ----------
    bx, by, kappa, phi, l : array_like
        Configurations (broadcast to a common shape ``S``): base position [m],
        curvature [1/m] (``>= 0``), bending-plane angle [rad], length [m].
    obstacle : Obstacle
        A :class:`Sphere` (closed form), :class:`Rectangle`, :class:`Box` or
        any other :class:`Obstacle` (sampling + refinement).
    radius : float
        Tube radius subtracted from the distance (0: the backbone curve).
    n_samples : int
        Samples along the arc for non-spherical obstacles (spacing
        ``h = l / (n_samples - 1)``, proven bound ``h / 2``).
    n_brackets : int
        Number of sampled local minima refined.
    tol : float
        Width [m] of the final golden-section bracket (error in ``s`` and,
        by 1-Lipschitz continuity, in the distance of the refined minimum).

    Returns
    -------
    Clearance
        Fields of shape ``S`` (points ``S + (3,)``).
    """
    _check_opts(n_samples, n_brackets, tol)
    shape, (bx_, by_, k_, p_, l_) = _configs(bx, by, kappa, phi, l)
    d, s, pt, op, bound = _one_obstacle(obstacle, bx_, by_, k_, p_, l_,
                                        n_samples, n_brackets, tol)
    return Clearance(distance=(d - radius).reshape(shape), s=s.reshape(shape),
                     point=pt.reshape(shape + (3,)), obstacle_point=op.reshape(shape + (3,)),
                     bound=bound.reshape(shape))


def arc_clearances(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike, l: ArrayLike,
                   obstacles: Sequence[Obstacle], *, radius: float = 0.0, n_samples: int = 33,
                   n_brackets: int = 2, tol: float = 1e-10) -> Clearance:
    """:func:`arc_clearance` for every obstacle: fields of shape ``S + (M,)``
    (points ``S + (M, 3)``), ``M = len(obstacles)``; e.g. ``S = (T,)`` for a
    recording of ``T`` samples."""
    _check_opts(n_samples, n_brackets, tol)
    shape, cfg = _configs(bx, by, kappa, phi, l)
    P, M = cfg[0].shape[0], len(obstacles)
    d = np.empty((P, M))
    s = np.empty((P, M))
    bound = np.empty((P, M))
    pt = np.empty((P, M, 3))
    op = np.empty((P, M, 3))
    for m, ob in enumerate(obstacles):
        d[:, m], s[:, m], pt[:, m], op[:, m], bound[:, m] = _one_obstacle(
            ob, *cfg, n_samples, n_brackets, tol)
    return Clearance(distance=(d - radius).reshape(shape + (M,)), s=s.reshape(shape + (M,)),
                     point=pt.reshape(shape + (M, 3)), obstacle_point=op.reshape(shape + (M, 3)),
                     bound=bound.reshape(shape + (M,)))


def tube_clearances(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike, l: ArrayLike,
                    obstacles: Sequence[Obstacle], r: float, **options: float) -> Clearance:
    """Whole-arm clearance: :func:`arc_clearances` with ``radius = r`` (arm radius [m])."""
    if not (math.isfinite(r) and r >= 0):
        raise ParameterError(f"tube radius r must be a number >= 0, got {r!r}")
    return arc_clearances(bx, by, kappa, phi, l, obstacles, radius=r, **options)  # type: ignore[arg-type]


def min_tube_clearance(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike,
                       l: ArrayLike, obstacles: Sequence[Obstacle], r: float,
                       **options: float) -> tuple[Floats, NDArray[np.intp]]:
    """Smallest tube clearance over the obstacles and the index of that obstacle.

    Returns
    -------
    distance : ndarray, shape S (``+inf`` if there are no obstacles)
    index : ndarray of int, shape S (-1 if there are no obstacles)
    """
    if len(obstacles) == 0:
        shape = np.broadcast_shapes(*(np.shape(a) for a in (bx, by, kappa, phi, l)))
        return np.full(shape, np.inf), np.full(shape, -1, dtype=np.intp)
    c = tube_clearances(bx, by, kappa, phi, l, obstacles, r, **options)
    idx = np.argmin(c.distance, axis=-1)
    return np.take_along_axis(c.distance, idx[..., None], axis=-1)[..., 0], idx


def _coarse_samples(n_samples: int) -> int:
    """Samples of :func:`tube_closest`'s coarse pass: every 4th of the ``n_samples`` (their arc
    lengths ``l j / (n - 1)`` are then the same numbers, so the same points), 0 if they are not."""
    return (n_samples - 1) // 4 + 1 if (n_samples - 1) % 4 == 0 and n_samples > 5 else 0


#: Margin [m] above the best sampled distance within which :func:`tube_closest` still refines
#: a configuration: far above the rounding of the distances, so an unrefined one is never a tie.
_CLOSEST_MARGIN = 1e-12


def tube_closest(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike, l: ArrayLike,
                 obstacles: Sequence[Obstacle], r: float, *, n_samples: int = 33, n_brackets: int = 2,
                 tol: float = 1e-10, kernel: str = "auto", hint: int | None = None) -> tuple[float, int, int, float]:
    """The tube's closest approach over every configuration and obstacle, refined only where it can be.

    The same values as the minimum of :func:`tube_clearances` over all configurations and
    obstacles (``np.argmin`` of its ``distance``: the first in (configuration, obstacle)
    order among equal ones), without refining the configurations that cannot hold it: a
    sampled obstacle's configuration whose proven lower bound (the samples' 1-Lipschitz
    bound) exceeds the best distance sampled anywhere (plus :data:`_CLOSEST_MARGIN`) is
    never the minimum, and every kernel computes per configuration, so the others' values
    are those of the full computation.  The same bound from a coarse pass (every 4th
    sample, :func:`_coarse_samples`) first excludes the configurations that need no fine
    samples at all.  Spheres are closed form and computed everywhere.

    ``kernel``: ``"auto"`` (default) computes rectangles and boxes with the compiled kernel
    (:mod:`softarm_fmu.world.tube_kernel`: the same operations, so the same values, in the order
    of the configurations' lower bounds) where it can be built, else with numpy; ``"numpy"``
    always with numpy; ``"c"`` with the kernel or a :class:`~softarm_fmu.errors.BuildError`.
    Other obstacle classes are always computed with numpy.

    ``hint``: a configuration (flat index) that is probably the closest, e.g. the one whose
    recorded backbone comes nearest; the kernel samples it first, so that the others' bounds
    can exclude them from the start.  Any value, or none, gives the same result.

    Returns
    -------
    (distance, k, m, s)
        Tube clearance [m], flat configuration index, obstacle index and the arc length of
        the closest arc point [m].

    Raises
    ------
    ParameterError
        No obstacles, no configurations, or bad options / radius / kernel.
    BuildError
        ``kernel="c"`` where the kernel cannot be built or loaded.
    """
    _check_opts(n_samples, n_brackets, tol)
    if kernel not in ("auto", "c", "numpy"):
        raise ParameterError(f"kernel must be 'auto', 'c' or 'numpy', got {kernel!r}")
    if not (math.isfinite(r) and r >= 0):
        raise ParameterError(f"tube radius r must be a number >= 0, got {r!r}")
    if len(obstacles) == 0:
        raise ParameterError("tube_closest needs at least one obstacle")
    _, (bx_, by_, k_, p_, l_) = _configs(bx, by, kappa, phi, l)
    P, M = bx_.shape[0], len(obstacles)
    if P == 0:
        raise ParameterError("tube_closest needs at least one configuration")
    n_coarse = _coarse_samples(n_samples)
    fn = _kernel(obstacles, kernel)
    if fn is not None:
        return _tube_closest_kernel(fn, bx_, by_, k_, p_, l_, obstacles, float(r), n_samples, n_coarse,
                                    n_brackets, tol, -1 if hint is None else int(hint))
    d = np.full((P, M), np.inf)
    s = np.zeros((P, M))
    upper = np.inf
    coarse = []
    for m, ob in enumerate(obstacles):
        if isinstance(ob, Sphere):
            sm, dm, _, _, _ = _sphere_min(ob.center, ob.radius, bx_, by_, k_, p_, l_)
            d[:, m], s[:, m] = dm, sm
            upper = min(upper, float(np.min(dm)))
        else:
            f = _sd_kernel(ob)
            lb = np.full(P, -np.inf)  # no coarse pass: every configuration gets the fine samples
            if n_coarse:
                fj, _, lb, _, _ = _sample(f, bx_, by_, k_, p_, l_, n_coarse)
                upper = min(upper, float(np.min(fj)))
            coarse.append((m, f, _grad_kernel(ob), lb))
    sampled = []
    for m, f, grad, lb in coarse:  # the fine samples where the coarse bound does not exclude the minimum
        rows = np.flatnonzero(lb <= upper + _CLOSEST_MARGIN)
        if rows.size == 0:
            continue
        fj, h, lb, cphi, sphi = _sample(f, bx_[rows], by_[rows], k_[rows], p_[rows], l_[rows], n_samples)
        upper = min(upper, float(np.min(fj)))
        sampled.append((m, f, grad, rows, fj, h, lb, cphi, sphi))
    for m, f, grad, rows0, fj, h, lb, cphi, sphi in sampled:
        keep = np.flatnonzero(lb <= upper + _CLOSEST_MARGIN)
        rows, fj, h, lb, cphi, sphi = rows0[keep], fj[keep], h[keep], lb[keep], cphi[keep], sphi[keep]
        if rows.size:
            sm, dm, _ = _refine_sampled(f, bx_[rows], by_[rows], k_[rows], cphi, sphi, fj, h, lb, n_brackets, tol,
                                        grad, only_min=True)
            d[rows, m], s[rows, m] = dm, sm
    dr = d - r
    k, m = np.unravel_index(int(np.argmin(dr)), dr.shape)
    return float(dr[k, m]), int(k), int(m), float(s[k, m])


def _kernel(obstacles: Sequence[Obstacle], kernel: str) -> Any:
    """The compiled kernel for these obstacles under ``kernel``, or ``None`` for numpy."""
    if kernel == "numpy":
        return None
    if not all(isinstance(ob, (Sphere, Rectangle, Box)) for ob in obstacles):
        if kernel == "c":
            other = sorted({type(ob).__name__ for ob in obstacles if not isinstance(ob, (Sphere, Rectangle, Box))})
            raise ParameterError(f"kernel='c' computes spheres, rectangles and boxes, not {', '.join(other)}")
        return None
    if all(isinstance(ob, Sphere) for ob in obstacles):  # closed form: nothing to search
        return None
    from . import tube_kernel

    fn = tube_kernel.library()
    if fn is None and kernel == "c":
        raise BuildError(f"the tube kernel is not available: {tube_kernel.status()}")
    return fn


def _tube_closest_kernel(fn: Any, bx: Floats, by: Floats, kappa: Floats, phi: Floats, l: Floats,
                         obstacles: Sequence[Obstacle], r: float, n_samples: int, n_coarse: int,
                         n_brackets: int, tol: float, hint: int = -1) -> tuple[float, int, int, float]:
    """:func:`tube_closest` with the spheres in numpy and the rest in the compiled kernel: the
    smallest ``distance - r``, first in (configuration, obstacle) order among equal ones."""
    from . import tube_kernel

    M = len(obstacles)
    others = [m for m, ob in enumerate(obstacles) if not isinstance(ob, Sphere)]
    upper = np.inf
    if len(others) < M:  # the spheres in closed form (without them the kernel's values are all there is)
        v, k, s = np.full(M, np.inf), np.full(M, -1, dtype=np.intp), np.zeros(M)
        for m, ob in enumerate(obstacles):
            if isinstance(ob, Sphere):
                sm, dm, _, _, _ = _sphere_min(ob.center, ob.radius, bx, by, kappa, phi, l)
                dr = dm - r
                k[m] = int(np.argmin(dr))
                v[m], s[m] = dr[k[m]], sm[k[m]]
                upper = min(upper, float(np.min(dm)))
    vo, ko, so = tube_kernel.closest(fn, bx, by, kappa, phi, l, [obstacles[m] for m in others], r, upper,
                                     n_samples, n_coarse, n_brackets, tol, _CLOSEST_MARGIN, hint)
    if len(others) == M:
        v, k, s = vo, ko, so
    else:
        v[others], k[others], s[others] = vo, ko, so
    best = -1
    for m in range(M):  # the smallest value; among equal ones the first configuration, then obstacle
        if k[m] >= 0 and (best < 0 or v[m] < v[best] or (v[m] == v[best] and k[m] < k[best])):
            best = m
    if best < 0 or not math.isfinite(v[best]):
        return math.inf, 0, 0, 0.0
    return float(v[best]), int(k[best]), int(best), float(s[best])


def local_clearances(bx: ArrayLike, by: ArrayLike, kappa: ArrayLike, phi: ArrayLike,
                     l: ArrayLike, obstacles: Sequence[Obstacle], r_l: float, *,
                     n_samples: int = 33, n_brackets: int = 2,
                     tol: float = 1e-10) -> tuple[Clearance, NDArray[np.bool_]]:
    """Sensor query: only obstacles whose arc (backbone) distance is ``< r_l``.

    An obstacle is first rejected if the arc's exact (closed-form) distance to
    its bounding sphere is ``>= r_l`` (the obstacle lies inside that sphere, so
    it is at least as far); the survivors are evaluated exactly and kept if
    ``distance < r_l`` (strict, as :class:`~softarm_fmu.controller.sensor.Sensor`).

    Returns
    -------
    clearance : Clearance
        Shape ``S + (M,)``; NaN wherever the obstacle is not in range (nothing
        beyond ``r_l`` is known).
    in_range : ndarray of bool, shape ``S + (M,)``
    """
    if not (math.isfinite(r_l) and r_l > 0):
        raise ParameterError(f"sensor range r_l must be a positive number, got {r_l!r}")
    _check_opts(n_samples, n_brackets, tol)
    shape, cfg = _configs(bx, by, kappa, phi, l)
    P, M = cfg[0].shape[0], len(obstacles)
    d = np.full((P, M), np.nan)
    s = np.full((P, M), np.nan)
    bound = np.full((P, M), np.nan)
    pt = np.full((P, M, 3), np.nan)
    op = np.full((P, M, 3), np.nan)
    ok = np.zeros((P, M), dtype=bool)
    for m, ob in enumerate(obstacles):
        _, lower, *_ = _sphere_min(np.asarray(ob.center, float), ob.bounding_radius, *cfg)
        cand = np.flatnonzero(lower < r_l)
        if cand.size == 0:
            continue
        sub = [a[cand] for a in cfg]
        dm, sm, pm, om, bm = _one_obstacle(ob, *sub, n_samples, n_brackets, tol)
        keep = dm < r_l
        rows = cand[keep]
        d[rows, m], s[rows, m], bound[rows, m] = dm[keep], sm[keep], bm[keep]
        pt[rows, m], op[rows, m] = pm[keep], om[keep]
        ok[rows, m] = True
    c = Clearance(distance=d.reshape(shape + (M,)), s=s.reshape(shape + (M,)),
                  point=pt.reshape(shape + (M, 3)), obstacle_point=op.reshape(shape + (M, 3)),
                  bound=bound.reshape(shape + (M,)))
    return c, ok.reshape(shape + (M,))


@dataclass(frozen=True)
class Contact:
    """One obstacle in range of the arc (see :func:`local_contacts`)."""

    index: int
    distance: float
    s: float
    point: Floats
    obstacle_point: Floats


def local_contacts(bx: float, by: float, kappa: float, phi: float, l: float,
                   obstacles: Sequence[Obstacle], r_l: float, **options: float) -> list[Contact]:
    """For one configuration: the obstacles with arc distance ``< r_l``, nearest first."""
    c, ok = local_clearances(bx, by, kappa, phi, l, obstacles, r_l, **options)  # type: ignore[arg-type]
    out = [Contact(int(m), float(c.distance[m]), float(c.s[m]), c.point[m].copy(),
                   c.obstacle_point[m].copy()) for m in np.flatnonzero(ok)]
    return sorted(out, key=lambda k: k.distance)

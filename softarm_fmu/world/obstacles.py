"""Static obstacles: spheres, planar rectangles and axis-aligned boxes.

Every obstacle answers two kinds of queries:

* vectorised NumPy queries over many points (``closest_point``,
  ``signed_distance``), for clearance metrics of the arm body;
* a plain-float query for one point (``closest_point_xyz``), for the
  proximity sensor inside the 50 Hz control loop.

Signed distance is negative inside the solids (sphere, box) and never
negative for a rectangle, which has zero thickness: a point can only touch
it.  Because a point can pass *through* a plate between two samples without
its sampled distance ever reaching zero, :meth:`Obstacle.segment_distance`
gives the exact minimum (signed) distance over straight segments between
samples.  The (signed) distance to a convex set is a convex function along a
line.  For the three solids here it is also piecewise simple along a segment
``a + t (b - a)``: in the obstacle's frame (axes ``R``, half sizes ``h``; a
rectangle is a box of zero thickness, a sphere a point of radius ``R``) each
coordinate ``x_i(t)`` is linear, the squared distance outside is
``sum_i max(|x_i| - h_i, 0)^2`` (a quadratic on each interval between the
breakpoints ``x_i = +-h_i``) and the signed distance inside a box is
``max_i(|x_i| - h_i)`` (linear between its kinks).  So the minimiser is an end
point, a breakpoint, a kink, or the vertex of one of the quadratics, all in
closed form; :func:`segment_candidates` lists them and the minimum of
``signed_distance`` over those points is the exact minimum (to rounding: every
candidate is a point of the segment, so it is never below it).  Any other
:class:`Obstacle` gets a golden-section search (:func:`golden_segment_distance`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_EYE3 = np.eye(3)
_ZERO3 = np.zeros(3)
#: Corner signs of :meth:`Rectangle.corners`, in order around the rectangle.
_RECT_SU, _RECT_SV = np.array([-1.0, 1.0, 1.0, -1.0]), np.array([-1.0, -1.0, 1.0, 1.0])


def _vec3(x: ArrayLike, what: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not all(map(math.isfinite, a.tolist())):
        raise ParameterError(f"{what} must be 3 finite numbers, got {x!r}")
    return a


def _points(points: ArrayLike) -> NDArray[np.float64]:
    """``points`` as a float array of shape ``(..., 3)``; a :class:`ParameterError` naming the shape otherwise."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ParameterError(f"points must have shape (..., 3), got shape {p.shape}")
    return p


def norm3(x: ArrayLike, y: ArrayLike, z: ArrayLike) -> NDArray[np.float64]:
    """``np.linalg.norm(stack([x, y, z], -1), axis=-1)``, the same numbers (``sqrt((x^2 + y^2) + z^2)``,
    the order of its reduction), without the (..., 3) temporaries that make it slow on short rows."""
    x, y, z = np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(z, dtype=float)
    return np.sqrt(x * x + y * y + z * z)


def _dot3(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> float:
    """``a.dot(b)`` of two 3-vectors given by their coordinates, the same number: the products
    summed left to right, as numpy's (BLAS's) dot of three numbers does."""
    return (ax * bx + ay * by) + az * bz


class Obstacle:
    """Common interface of all obstacles (see the subclasses)."""

    #: Centre of the obstacle [m].
    center: NDArray[np.float64]

    @property
    def bounding_radius(self) -> float:
        """Radius of a sphere about :attr:`center` that contains the obstacle."""
        raise NotImplementedError

    def closest_point(self, points: ArrayLike) -> NDArray[np.float64]:
        """Closest point of the obstacle (its surface, for points inside) to each point.

        Parameters
        ----------
        points : array_like, shape (3,) or (N, 3)

        Returns
        -------
        ndarray, same shape as ``points``
        """
        raise NotImplementedError

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64] | float:
        """Distance to the obstacle, negative inside a solid; shape (N,) or a float."""
        raise NotImplementedError

    def closest_point_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float, bool]:
        """Closest surface point to one point, as plain floats, and whether it is inside.

        Returns
        -------
        (cx, cy, cz, inside)
        """
        raise NotImplementedError

    def segment_distance(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Minimum signed distance to the obstacle over segments ``a[i] -> b[i]``.

        Exact (closed form, see the module docstring) for spheres, rectangles and boxes;
        a golden-section search (:func:`golden_segment_distance`) for any other obstacle.

        Parameters
        ----------
        a, b : array_like, shape (N, 3) or (3,)
            Segment end points.

        Returns
        -------
        ndarray, shape (N,) (or a 0-d array for a single segment)
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        frame = self._segment_frame()
        if frame is None:
            return golden_segment_distance(self, a, b)
        single = a.ndim == 1
        a2 = np.atleast_2d(a)
        d = np.atleast_2d(b) - a2
        t = segment_candidates(a2, d, *frame)                                  # (N, K)
        pts = a2[:, None, :] + t[:, :, None] * d[:, None, :]
        out = np.min(np.asarray(self.signed_distance(pts), dtype=float).reshape(t.shape), axis=1)
        return out[0] if single else out

    def _segment_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool] | None:
        """``(center, axes (3, 3) rows, half sizes (3,), solid)`` of the obstacle's own frame, for
        :func:`segment_candidates`; ``None``: no closed form (golden-section search)."""
        return None


#: Golden-section iterations of :func:`golden_segment_distance` (bracket ``0.618**60 ~ 3e-13``).
GOLDEN_ITERATIONS = 60


def golden_segment_distance(ob: Obstacle, a: ArrayLike, b: ArrayLike,
                            iterations: int = GOLDEN_ITERATIONS) -> NDArray[np.float64]:
    """Minimum of ``ob.signed_distance`` over segments ``a[i] -> b[i]`` by golden-section search.

    For any convex obstacle (the function is convex along the segment); ``iterations``
    shrink the bracket by ``0.618**iterations``.  The value is the smallest of the search's
    last two interior points and the end points, so it is never below the exact minimum.

    Parameters
    ----------
    ob : Obstacle
    a, b : array_like, shape (N, 3) or (3,)
        Segment end points.
    iterations : int

    Returns
    -------
    ndarray, shape (N,) (or a 0-d array for a single segment)
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    single = a.ndim == 1
    a2 = np.atleast_2d(a)
    d = np.atleast_2d(b) - a2
    lo = np.zeros(len(a2))
    hi = np.ones(len(a2))
    t1 = hi - _GOLDEN * (hi - lo)
    t2 = lo + _GOLDEN * (hi - lo)
    f1 = np.asarray(ob.signed_distance(a2 + t1[:, None] * d))
    f2 = np.asarray(ob.signed_distance(a2 + t2[:, None] * d))
    for _ in range(iterations):
        left = f1 < f2  # the minimum lies in [lo, t2]
        hi = np.where(left, t2, hi)
        lo = np.where(left, lo, t1)
        keep_t = np.where(left, t1, t2)  # the interior point that survives
        keep_f = np.where(left, f1, f2)
        new_t = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        new_f = np.asarray(ob.signed_distance(a2 + new_t[:, None] * d))
        t1 = np.where(left, new_t, keep_t)
        f1 = np.where(left, new_f, keep_f)
        t2 = np.where(left, keep_t, new_t)
        f2 = np.where(left, keep_f, new_f)
    fa = np.asarray(ob.signed_distance(a2))
    fb = np.asarray(ob.signed_distance(a2 + d))
    out = np.minimum(np.minimum(f1, f2), np.minimum(fa, fb))
    return out[0] if single else out


def _state_matrices() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The 26 outside states ``sigma`` in {-1, 0, 1}^3 \\ {0} (below, between, above each face pair)
    and their masks ``|sigma|``."""
    s = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)],
                 dtype=float)
    return s, np.abs(s)


_SIGMA, _ACTIVE = _state_matrices()
#: Index pairs and sign pairs of the kinks of ``max_i(|x_i| - h_i)`` inside a box.
_PAIRS = np.array([(i, j) for i in range(3) for j in range(i + 1, 3)])
_SIGNS = np.array([(si, sj) for si in (-1.0, 1.0) for sj in (-1.0, 1.0)])


def _sum3(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x[..., 0] + x[..., 1] + x[..., 2]``, in that order."""
    return x[..., 0] + x[..., 1] + x[..., 2]


def segment_candidates(a: NDArray[np.float64], d: NDArray[np.float64], center: NDArray[np.float64],
                       axes: NDArray[np.float64], half: NDArray[np.float64], solid: bool) -> NDArray[np.float64]:
    """Parameters ``t`` in [0, 1] among which ``a + t d`` holds the segment's closest point to a box.

    The box has centre ``center``, axes the rows of ``axes`` and half sizes ``half``
    (zero along an axis: a rectangle; all zero: a point, e.g. a sphere's centre).  With
    ``x_i(t) = a'_i + t d'_i`` the coordinates in its frame, the candidates are
    ``t = 0, 1``; the breakpoints ``x_i = +-h_i``; for each of the 26 outside states
    ``sigma`` (``x_i`` below, between or above its face pair) the vertex of
    ``sum_{sigma_i != 0} (x_i - sigma_i h_i)^2``,
    ``t = -sum (a'_i - sigma_i h_i) d'_i / sum d'_i^2``; and for a solid the kinks of
    ``max_i(|x_i| - h_i)``: ``x_i = 0`` and ``s_i x_i - h_i = s_j x_j - h_j``.  Undefined
    ones (a zero denominator) become 0; all are clipped to [0, 1].

    Returns
    -------
    ndarray, shape (N, K)
    """
    # every product and sum written out per element (no BLAS: a row's values do not depend on N)
    al = _sum3((a - center)[:, None, :] * axes[None])                           # (N, 3)
    dl = _sum3(d[:, None, :] * axes[None])
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = -(_sum3((al * dl)[:, None, :] * _ACTIVE[None] - dl[:, None, :] * (_SIGMA * half)[None])
                   / _sum3((dl * dl)[:, None, :] * _ACTIVE[None]))              # (N, 26)
        parts = [np.zeros((len(a), 1)), np.ones((len(a), 1)), (half - al) / dl, (-half - al) / dl, vertex]
        if solid:
            i, j = _PAIRS[:, 0], _PAIRS[:, 1]
            si, sj = _SIGNS[:, 0][:, None], _SIGNS[:, 1][:, None]                  # (4, 1) x (3,) pairs
            num = (half[i] - half[j])[None, None, :] - si[None] * al[:, None, i] + sj[None] * al[:, None, j]
            den = si[None] * dl[:, None, i] - sj[None] * dl[:, None, j]
            parts += [-al / dl, (num / den).reshape(len(a), -1)]
        t = np.concatenate(parts, axis=1)
    t[~np.isfinite(t)] = 0.0
    return np.minimum(np.maximum(t, 0.0), 1.0)


@dataclass
class Sphere(Obstacle):
    """Solid sphere.

    Parameters
    ----------
    center : array_like, shape (3,)
    radius : float
        Positive radius [m].
    """

    center: NDArray[np.float64]
    radius: float

    def __post_init__(self) -> None:
        self.center = _vec3(self.center, "sphere center")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ParameterError(f"sphere radius must be a positive number, got {self.radius!r}")
        self.radius = float(self.radius)
        self._c = tuple(float(x) for x in self.center)

    @property
    def bounding_radius(self) -> float:
        return self.radius

    def closest_point(self, points: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(points, dtype=float)
        d = p - self.center
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        # at the centre every surface point is closest: take +x
        safe = np.where(n > 0, n, 1.0)
        u = np.where(n > 0, d / safe, np.array([1.0, 0.0, 0.0]))
        return self.center + self.radius * u

    def _segment_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
        return self.center, _EYE3, _ZERO3, False  # a point; the radius is in signed_distance

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64] | float:
        p = _points(points)
        cx, cy, cz = self._c
        return norm3(p[..., 0] - cx, p[..., 1] - cy, p[..., 2] - cz) - self.radius

    def closest_point_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float, bool]:
        cx, cy, cz = self._c
        dx, dy, dz = x - cx, y - cy, z - cz
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if n == 0.0:
            return (cx + self.radius, cy, cz, True)
        k = self.radius / n
        return (cx + k * dx, cy + k * dy, cz + k * dz, n < self.radius)


@dataclass
class Rectangle(Obstacle):
    """Planar rectangle (a plate of zero thickness).

    Parameters
    ----------
    center : array_like, shape (3,)
    u, v : array_like, shape (3,)
        Orthonormal in-plane axes (normalised here; must be unit length and
        perpendicular within 1e-3).
    size : array_like, shape (2,)
        Side lengths along ``u`` and along ``v`` [m], positive.
    """

    center: NDArray[np.float64]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    size: NDArray[np.float64]
    normal: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        # the numpy construction (norms by ``sqrt(a.dot(a))``, ``u / |u|``, ``v - (v.u) u``,
        # ``np.cross``) in scalar arithmetic: the same operations in the same order on each
        # number (a 3-vector dot product is the left-to-right sum of its products), so the same
        # values, at a quarter of the cost (the bench's sampler builds ~30 a scene)
        self.center = _vec3(self.center, "rectangle center")
        u = _vec3(self.u, "rectangle u")
        v = _vec3(self.v, "rectangle v")
        ux, uy, uz = u.tolist()
        vx, vy, vz = v.tolist()
        nu = math.sqrt(_dot3(ux, uy, uz, ux, uy, uz))
        for name, a, na in (("u", u, nu), ("v", v, math.sqrt(_dot3(vx, vy, vz, vx, vy, vz)))):
            if abs(na - 1.0) > 1e-3:
                raise ParameterError(f"rectangle {name} must be a unit vector, got {a.tolist()} "
                                     f"(length {na:.6g})")
        uv = _dot3(ux, uy, uz, vx, vy, vz)
        if abs(uv) > 1e-3:
            raise ParameterError(f"rectangle u and v must be perpendicular, got u.v = {uv:.6g}")
        ux, uy, uz = ux / nu, uy / nu, uz / nu
        k = _dot3(vx, vy, vz, ux, uy, uz)
        vx, vy, vz = vx - k * ux, vy - k * uy, vz - k * uz
        nv = math.sqrt(_dot3(vx, vy, vz, vx, vy, vz))
        vx, vy, vz = vx / nv, vy / nv, vz / nv
        self.u, self.v = np.array([ux, uy, uz]), np.array([vx, vy, vz])
        s = np.asarray(self.size, dtype=float)
        sl = s.tolist() if s.shape == (2,) else []
        if len(sl) != 2 or not all(math.isfinite(x) and x > 0 for x in sl):
            raise ParameterError(f"rectangle size must be 2 positive numbers, got {self.size!r}")
        self.size = s
        # np.cross(u, v): each product and difference rounded once
        self.normal = np.array([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx])
        self._h = (0.5 * sl[0], 0.5 * sl[1])
        self._cuv = (*self.center.tolist(), ux, uy, uz, vx, vy, vz)
        self._rb = Rectangle.bounding_radius_of(*sl)

    @staticmethod
    def bounding_radius_of(width: float, height: float) -> float:
        """The bounding radius of a rectangle of that size, half its diagonal (before it is built)."""
        return float(0.5 * np.hypot(width, height))

    @property
    def bounding_radius(self) -> float:
        return self._rb

    def corners(self) -> NDArray[np.float64]:
        """The four corners, shape (4, 3), in order around the rectangle."""
        a, b = 0.5 * self.size
        return self.center + (_RECT_SU * a)[:, None] * self.u + (_RECT_SV * b)[:, None] * self.v

    def _in_plane(self, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The in-plane coordinates of points ``p`` (..., 3) clamped to the rectangle, written out per
        coordinate ((dx ux + dy uy) + dz uz, not ``d @ u``: BLAS rounds a row by its kernel and the
        number of rows), so each point's value is the same in any batch, on any machine, and in the
        compiled kernel (softarm_fmu.world.distance_kernel); np.minimum(np.maximum(.)): np.clip's
        values without its dispatch."""
        cx, cy, cz, ux, uy, uz, vx, vy, vz = self._cuv
        dx, dy, dz = p[..., 0] - cx, p[..., 1] - cy, p[..., 2] - cz
        ha, hb = self._h
        return (np.minimum(np.maximum(dx * ux + dy * uy + dz * uz, -ha), ha),
                np.minimum(np.maximum(dx * vx + dy * vy + dz * vz, -hb), hb))

    def closest_point(self, points: ArrayLike) -> NDArray[np.float64]:
        a, b = self._in_plane(np.asarray(points, dtype=float))
        return self.center + a[..., None] * self.u + b[..., None] * self.v

    def _segment_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
        return self.center, np.array([self.u, self.v, self.normal]), np.array([*self._h, 0.0]), False

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64] | float:
        # norm(p - closest_point(p)) written out per coordinate, as _in_plane is
        p = _points(points)
        cx, cy, cz, ux, uy, uz, vx, vy, vz = self._cuv
        a, b = self._in_plane(p)
        return norm3(p[..., 0] - (cx + a * ux + b * vx), p[..., 1] - (cy + a * uy + b * vy),
                     p[..., 2] - (cz + a * uz + b * vz))

    def closest_point_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float, bool]:
        cx, cy, cz, ux, uy, uz, vx, vy, vz = self._cuv
        dx, dy, dz = x - cx, y - cy, z - cz
        ha, hb = self._h
        a = dx * ux + dy * uy + dz * uz
        b = dx * vx + dy * vy + dz * vz
        a = ha if a > ha else (-ha if a < -ha else a)
        b = hb if b > hb else (-hb if b < -hb else b)
        return (cx + a * ux + b * vx, cy + a * uy + b * vy, cz + a * uz + b * vz, False)


@dataclass
class Box(Obstacle):
    """Solid axis-aligned box.

    Parameters
    ----------
    center : array_like, shape (3,)
    size : array_like, shape (3,)
        Side lengths along x, y, z [m], positive.
    """

    center: NDArray[np.float64]
    size: NDArray[np.float64]

    def __post_init__(self) -> None:
        self.center = _vec3(self.center, "box center")
        s = np.asarray(self.size, dtype=float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ParameterError(f"box size must be 3 positive numbers, got {self.size!r}")
        self.size = s
        self._half = 0.5 * s
        self._ch = (*self.center.tolist(), *self._half.tolist())
        self._rb = Box.bounding_radius_of(s)

    @staticmethod
    def bounding_radius_of(size: NDArray[np.float64]) -> float:
        """The bounding radius of a box of that size (3,), half its diagonal (before it is built)."""
        return float(np.linalg.norm(0.5 * np.asarray(size, dtype=float)))

    @property
    def bounding_radius(self) -> float:
        return self._rb

    def corners(self) -> NDArray[np.float64]:
        """The eight corners, shape (8, 3)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return self.center + signs * self._half

    def closest_point(self, points: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(points, dtype=float)
        d = p - self.center
        h = self._half
        q = np.clip(d, -h, h)
        inside = np.all(np.abs(d) < h, axis=-1)
        if np.any(inside):
            # inside points go to the nearest face: replace the coordinate with the smallest gap
            d2 = d.reshape(-1, 3)
            k = np.argmin(h - np.abs(d2), axis=-1)[:, None]
            onface = d2.copy()
            face = np.where(np.take_along_axis(d2, k, axis=-1) >= 0, h[k], -h[k])
            np.put_along_axis(onface, k, face, axis=-1)
            q = np.where(inside[..., None], onface.reshape(d.shape), q)
        return self.center + q

    def _segment_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
        return self.center, _EYE3, self._half, True

    def signed_distance(self, points: ArrayLike) -> NDArray[np.float64] | float:
        p = _points(points)
        cx, cy, cz, hx, hy, hz = self._ch
        dx, dy, dz = np.abs(p[..., 0] - cx) - hx, np.abs(p[..., 1] - cy) - hy, np.abs(p[..., 2] - cz) - hz
        outside = norm3(np.maximum(dx, 0.0), np.maximum(dy, 0.0), np.maximum(dz, 0.0))
        inside = np.minimum(np.maximum(np.maximum(dx, dy), dz), 0.0)
        return outside + inside

    def closest_point_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float, bool]:
        cx, cy, cz, hx, hy, hz = self._ch
        d = [x - cx, y - cy, z - cz]
        h = (hx, hy, hz)
        inside = abs(d[0]) < hx and abs(d[1]) < hy and abs(d[2]) < hz
        if inside:
            k = min(range(3), key=lambda i: h[i] - abs(d[i]))
            d[k] = h[k] if d[k] >= 0 else -h[k]
        else:
            for i in range(3):
                if d[i] > h[i]:
                    d[i] = h[i]
                elif d[i] < -h[i]:
                    d[i] = -h[i]
        return (cx + d[0], cy + d[1], cz + d[2], inside)


def min_signed_distance(obstacles: Sequence[Obstacle], points: ArrayLike) -> NDArray[np.float64]:
    """Smallest signed distance of each point to any obstacle (``+inf`` if none).

    Parameters
    ----------
    obstacles : sequence of Obstacle
    points : array_like, shape (N, 3) or (..., 3)

    Returns
    -------
    ndarray, shape ``points.shape[:-1]``
    """
    p = np.asarray(points, dtype=float)
    out = np.full(p.shape[:-1], np.inf)
    for ob in obstacles:
        out = np.minimum(out, ob.signed_distance(p))
    return out

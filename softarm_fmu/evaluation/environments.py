"""Randomised navigation environments for ``softarm bench``.

Every environment is generated from its seed by ``numpy.random.default_rng(seed)``
alone, so it is the same on every machine and in every worker, and no generator
ever runs a controller (nothing is selected by outcome).  Two distributions:

``paper`` (the default): the obstacle classes of the paper's scenarios
    The start is the default configuration (base at the origin, equal tendon
    tensions, tip straight above the base at z = 0.1168 m).  The goal lies in a
    horizontal direction uniform in [-pi, pi), at a horizontal distance from the
    start tip uniform in [0.12, 0.30] m and a height uniform in [0.08, 0.15] m
    (the arm reaches 0.058-0.315 m straight up).  1 to 3 obstacles (equally
    likely) are drawn one after the other, each on the straight tip path at
    25-75 % of the way with a lateral offset ~ N(0, 2 cm), and each, with
    probability 1/3, a

    * ``wall`` (Fig. 5): a vertical plate standing on the floor, 0.40 m tall
      (above the arm's reach, so it can only be passed round its edges, by tip
      *and* body), 60-160 mm wide, facing the start (its normal within +-30 deg
      of the start-to-goal direction): the local-minimum trap of the
      electric-field baseline.  At most one per environment: two walls can
      close a pocket, which neither reactive method claims to escape;
    * ``plate`` (Fig. 6): a vertical plate hanging across the way, 60-120 mm
      wide and 60-100 mm tall, facing the start (+-30 deg), its lower edge
      5-20 mm below the straight tip path there;
    * ``sphere`` (Fig. 6, Fig. 7): radius 15-30 mm, its centre 0 to 1 radius
      *above* the straight tip path (as every sphere on the tip path in the
      project's fig6/fig7 scenarios).  A sphere *below* the tip path can only be
      passed by going round it or by sweeping the body (a column below the tip)
      through it; the paper's avoidance acts on the tip only and does not claim
      the body avoids anything, so that case is the ``clutter`` distribution's.

    An obstacle is redrawn (its kind, place and size; up to
    :data:`OBSTACLE_TRIES` times, after which it is left out, so short paths hold
    fewer obstacles) until: it is at least ``r + 10 mm`` from the goal, from the
    straight column standing under the goal (base below it, 0 <= z <= goal
    height: a collision-free configuration at the goal exists) and from the
    start body; it is farther than ``r_l + 10 mm`` from the start tip (nothing is
    sensed at the start); and it is at least ``2 r + 10 mm`` from every obstacle
    already placed (:func:`obstacle_gap`: the arm fits between any two, no
    crevice narrower than the arm).  An environment without any obstacle is
    redrawn.  Every obstacle is finite (the wall in width), so a way round
    exists; ``run_bench(..., reference=True)`` measures reachability by running
    MFI in the same environment with the obstacles removed.

``clutter``: the first generator (a stress test of *body* clearance)
    Same start, goal distance and height; 1-3 obstacles at 35-65 % of the way,
    lateral offset ~ N(0, 2 cm), vertical offset uniform in +-1 cm about the tip
    path: spheres of radius 15-35 mm or floating plates (yaw +-30 deg) of
    40-100 mm by 30-60 mm, with equal probability.  Constraints: goal and start
    body ``r + 10 mm`` from every obstacle, no obstacle within ``r_l + 10 mm`` of
    the start tip.  Obstacles centred at tip height on the way make the tip pass
    over about half of them, sweeping the body through them.

``body``: obstacles where the *body* sweeps (the blind spot of tip-only avoidance)
    Same start, goal distance and height and the same per-obstacle rejection
    rules as ``paper`` (goal, goal column, start body, start tip, gaps); 1-3
    obstacles at 25-75 % of the way, lateral offset ~ N(0, 2 cm), each with
    probability 1/4 a

    * ``low_sphere``: radius 15-35 mm, entirely *below* the straight tip path
      (top 5 mm + r to half the path height below it, never through the
      floor): the tip passes over it, the shaft would sweep through it;
    * ``floor_box``: an axis-aligned box standing on the floor, footprint
      30-80 mm a side, 20-70 mm tall (at most the path height minus r + 10 mm):
      the base and the lower shaft must go round it;
    * ``curtain``: a plate hanging from above the arm's reach (top at 0.40 m)
      across the way, 60-120 mm wide, facing the start (+-30 deg), its lower
      edge 10-40 mm below the straight tip path: passed under (the whole arm
      shorter) or round an edge;
    * ``fence``: a plate standing on the floor across the way, 60-160 mm wide,
      30-80 % of the path height tall, facing the start (+-30 deg): the tip can
      pass over it, the body only round an edge.

    At most one ``curtain`` or ``wall`` and at most one ``fence`` per
    environment (two can close a pocket).

``mixed`` (the bench's default): every obstacle of every kind above
    1-3 obstacles, each of a kind drawn uniformly from all nine: ``wall``,
    ``plate``, ``sphere`` (``paper``), ``float_sphere`` and ``float_plate``
    (``clutter``'s spheres and plates centred +-1 cm about the tip path, radius
    15-35 mm, plates 40-100 x 30-60 mm, yaw +-30 deg), ``low_sphere``,
    ``floor_box``, ``curtain`` and ``fence`` (``body``), with the rejection
    rules of ``paper``.

Feasibility is checked without running any controller: only the geometric
rules above decide whether an obstacle is kept (the same for every kind).

:func:`generate` draws with the compiled sampler (:mod:`softarm_fmu.evaluation.env_kernel`:
these draws and rules in C, on the same generator through numpy's C random library) where it
can be built, else with the Python code below; the scenes are the same, byte for byte.
"""
from __future__ import annotations

import functools
import math
import numbers
import re
from dataclasses import dataclass
from typing import Any, NamedTuple, Union

import numpy as np

from ..errors import ParameterError, SoftArmError
from ..controller.gains import Gains
from ..controller.redundancy import arm_length
from ..variables import N_BODY
from ..world.obstacles import Box, Rectangle, Sphere, min_signed_distance

__all__ = [
    "PaperSpec",
    "ClutterSpec",
    "BodySpec",
    "ALL_KINDS",
    "EnvironmentSpec",
    "SPECS",
    "Environment",
    "resolve_spec",
    "obstacle_gap",
    "generate",
    "make_environment",
    "scene_name",
    "scene_by_name",
    "environment_dict",
]

#: Clearance the goal (and the start body) keep from every obstacle, beyond the arm radius [m].
GOAL_MARGIN = 0.010
#: Attempts of the rejection sampler before giving up.
MAX_TRIES = 1000
#: Draws of one obstacle of the ``paper`` distribution before it is left out (it does not fit).
OBSTACLE_TRIES = 100
#: Sensor range the start tip keeps clear of (the default r_l) [m].
SENSOR_RANGE = Gains().r_l
#: Desired tip speed v_d of the default gains (the default duration) [m/s].
V_D = Gains().v_d


@dataclass(frozen=True)
class PaperSpec:
    """Ranges of the ``paper`` distribution (lengths in m, angles in rad); see the module docstring."""

    name: str = "paper"
    goal_distance: tuple[float, float] = (0.12, 0.30)
    goal_height: tuple[float, float] = (0.08, 0.15)
    n_obstacles: tuple[int, int] = (1, 3)
    along: tuple[float, float] = (0.25, 0.75)
    lateral_sigma: float = 0.02
    yaw: float = math.radians(30.0)
    kinds: tuple[str, ...] = ("wall", "plate", "sphere")
    max_walls: int = 1
    wall_width: tuple[float, float] = (0.06, 0.16)
    wall_top: float = 0.40
    plate_width: tuple[float, float] = (0.06, 0.12)
    plate_height: tuple[float, float] = (0.06, 0.10)
    plate_dip: tuple[float, float] = (0.005, 0.020)
    sphere_radius: tuple[float, float] = (0.015, 0.030)
    sphere_lift: tuple[float, float] = (0.0, 1.0)
    min_gap: float = 0.040


@dataclass(frozen=True)
class ClutterSpec:
    """Ranges of the ``clutter`` distribution (the first generator, kept draw for draw)."""

    name: str = "clutter"
    goal_distance: tuple[float, float] = (0.12, 0.30)
    goal_height: tuple[float, float] = (0.08, 0.15)
    n_obstacles: tuple[int, int] = (1, 3)
    along: tuple[float, float] = (0.35, 0.65)
    lateral_sigma: float = 0.02
    vertical: tuple[float, float] = (-0.01, 0.01)
    sphere_radius: tuple[float, float] = (0.015, 0.035)
    rect_width: tuple[float, float] = (0.04, 0.10)
    rect_height: tuple[float, float] = (0.03, 0.06)
    rect_yaw: float = math.radians(30.0)
    p_sphere: float = 0.5


@dataclass(frozen=True)
class BodySpec:
    """Ranges of the ``body`` and ``mixed`` distributions (lengths in m, angles in rad)."""

    name: str = "body"
    goal_distance: tuple[float, float] = (0.12, 0.30)
    goal_height: tuple[float, float] = (0.08, 0.15)
    n_obstacles: tuple[int, int] = (1, 3)
    along: tuple[float, float] = (0.25, 0.75)
    lateral_sigma: float = 0.02
    yaw: float = math.radians(30.0)
    kinds: tuple[str, ...] = ("low_sphere", "floor_box", "curtain", "fence")
    max_walls: int = 1
    max_fences: int = 1
    wall_width: tuple[float, float] = (0.06, 0.16)
    wall_top: float = 0.40
    plate_width: tuple[float, float] = (0.06, 0.12)
    plate_height: tuple[float, float] = (0.06, 0.10)
    plate_dip: tuple[float, float] = (0.005, 0.020)
    sphere_radius: tuple[float, float] = (0.015, 0.030)
    sphere_lift: tuple[float, float] = (0.0, 1.0)
    float_radius: tuple[float, float] = (0.015, 0.035)
    float_vertical: tuple[float, float] = (-0.01, 0.01)
    float_plate: tuple[tuple[float, float], tuple[float, float]] = ((0.04, 0.10), (0.03, 0.06))
    low_radius: tuple[float, float] = (0.015, 0.035)
    low_depth: tuple[float, float] = (0.005, 0.5)
    box_side: tuple[float, float] = (0.03, 0.08)
    box_height: tuple[float, float] = (0.02, 0.07)
    curtain_width: tuple[float, float] = (0.06, 0.12)
    curtain_dip: tuple[float, float] = (0.010, 0.040)
    fence_width: tuple[float, float] = (0.06, 0.16)
    fence_height: tuple[float, float] = (0.3, 0.8)
    min_gap: float = 0.040


#: Every obstacle kind of the ``mixed`` distribution.
ALL_KINDS: tuple[str, ...] = ("wall", "plate", "sphere", "float_sphere", "float_plate",
                              "low_sphere", "floor_box", "curtain", "fence")

#: Former name of :class:`ClutterSpec`.
EnvironmentSpec = ClutterSpec
#: The named distributions.
SPECS: dict[str, PaperSpec | ClutterSpec | BodySpec] = {
    "paper": PaperSpec(), "clutter": ClutterSpec(), "body": BodySpec(),
    "mixed": BodySpec(name="mixed", kinds=ALL_KINDS)}
SpecLike = Union[str, PaperSpec, ClutterSpec, BodySpec]


@dataclass(frozen=True)
class Environment:
    """One generated environment: the scenario and the class of each obstacle."""

    seed: int
    distribution: str
    scenario: Any
    kinds: tuple[str, ...]


def resolve_spec(spec: SpecLike) -> PaperSpec | ClutterSpec | BodySpec:
    """The distribution named ``spec`` (or ``spec`` itself if it is a spec).

    Raises
    ------
    ParameterError
        For an unknown name or a value of the wrong type.
    """
    if isinstance(spec, str):
        try:
            return SPECS[spec]
        except KeyError:
            raise ParameterError(f"environment distribution {spec!r}: expected one of {sorted(SPECS)}") from None
    if not isinstance(spec, (PaperSpec, ClutterSpec, BodySpec)):
        raise ParameterError(f"environment distribution {spec!r}: expected a name or a "
                             "PaperSpec/ClutterSpec/BodySpec")
    return spec


def _start_body(q: np.ndarray, r: float, l0: float, E: float, p0: float) -> np.ndarray:
    """Backbone of the (straight, equal-tension) start configuration, ``N_BODY`` points."""
    l = arm_length(q[5], float(np.sum(q[2:5])), r, E, p0, l0)
    s = np.linspace(0.0, l, N_BODY)
    return np.column_stack([np.full(N_BODY, q[0]), np.full(N_BODY, q[1]), s])


@functools.lru_cache(maxsize=1)
def _default_start_body() -> np.ndarray:
    """:func:`_start_body` of the default start and Table 1, once per process (read-only)."""
    from ..variables import Q_START_DEFAULT, TABLE1

    body0 = _start_body(np.array(Q_START_DEFAULT, dtype=float), TABLE1["r"], TABLE1["l0"], TABLE1["E"], TABLE1["p0"])
    body0.flags.writeable = False
    return body0


#: Corner index pairs of a box's 12 edges (corners in (sx, sy, sz) binary order).
_BOX_EDGES: tuple[list[int], list[int]] = tuple(  # type: ignore[assignment]
    list(x) for x in zip(*[(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]))


def _edges(ob: Any) -> tuple[np.ndarray, np.ndarray]:
    """End points ``(a, b)`` of the edges of a rectangle (4) or a box (12)."""
    c = ob.corners()
    if isinstance(ob, Rectangle):
        return c, np.roll(c, -1, axis=0)
    if isinstance(ob, Box):  # corners in (sx, sy, sz) binary order: edges differ in one sign
        return c[_BOX_EDGES[0]], c[_BOX_EDGES[1]]
    raise ParameterError(f"obstacle_gap: no edges for a {type(ob).__name__}")


def obstacle_gap(a: Any, b: Any) -> float:
    """Smallest distance between two obstacles (spheres, rectangles, boxes); <= 0 where they touch or overlap.

    Sphere-sphere and sphere-anything are exact (distance of the centre minus the
    radius).  Two polytopes (rectangles, boxes): the smallest distance between two
    disjoint convex polytopes is attained on an edge of one of them (a face-face
    contact region is bounded by edges), and where they intersect an edge of one
    touches the other, so it is the minimum over the edges of each of
    :meth:`~softarm_fmu.world.obstacles.Obstacle.segment_distance` to the other one.
    """
    if isinstance(a, Sphere):
        return float(b.signed_distance(a.center)) - a.radius
    if isinstance(b, Sphere):
        return float(a.signed_distance(b.center)) - b.radius
    if isinstance(a, (Rectangle, Box)) and isinstance(b, (Rectangle, Box)):
        best = math.inf
        for p, q in ((a, b), (b, a)):
            e0, e1 = _edges(p)
            best = min(best, float(np.min(q.segment_distance(e0, e1))))
        return best
    raise ParameterError(f"obstacle_gap: expected spheres, rectangles or boxes, got {type(a).__name__} "
                         f"and {type(b).__name__}")


#: Slack of the cheap bounds of :func:`gap_at_least` against rounding [m] (the bounds are ~1e-3).
GAP_SLACK = 1e-9


def gap_at_least(a: Any, b: Any, min_gap: float) -> bool:
    """``obstacle_gap(a, b) >= min_gap``, the same decision in every case, mostly without computing it.

    Any pair: the gap is at least ``|c_a - c_b| - R_a - R_b`` (bounding spheres) and at most
    ``|c_a - c_b|`` less the radii of spheres (a centre is a point of its obstacle), and for
    two polytopes between the bounds of :func:`_polytope_gap_bounds` (the distance of two of
    their points, a separating axis).  Only between those bounds (with :data:`GAP_SLACK` for
    rounding) is :func:`obstacle_gap` computed; it is exact (closed-form segment distances),
    so each shortcut gives its decision.
    """
    if not (isinstance(a, (Sphere, Rectangle, Box)) and isinstance(b, (Sphere, Rectangle, Box))):
        return obstacle_gap(a, b) >= min_gap
    by_centres = _gap_by_centres(a.center.tolist(), a.bounding_radius, a.radius if isinstance(a, Sphere) else 0.0,
                                 b, min_gap)
    if by_centres is not None:
        return by_centres
    if not (isinstance(a, Sphere) or isinstance(b, Sphere)):
        lower, upper = _polytope_gap_bounds(a, b, below=min_gap - GAP_SLACK)
        if upper < min_gap - GAP_SLACK:
            return False
        if lower >= min_gap + GAP_SLACK:
            return True
    return obstacle_gap(a, b) >= min_gap


def _gap_by_centres(ca: list[float], bound_a: float, core_a: float, b: Any, min_gap: float) -> bool | None:
    """The centres' part of :func:`gap_at_least` for an obstacle ``a`` given by its centre ``ca``,
    bounding radius and sphere radius (``core_a``, 0 for a polytope) and a sphere, rectangle or
    box ``b``: ``True`` or ``False`` where the bounds of the centres' distance decide, else
    ``None``."""
    centre = math.dist(ca, b.center.tolist())
    if centre - bound_a - b.bounding_radius >= min_gap + GAP_SLACK:
        return True
    near = centre - core_a - (b.radius if isinstance(b, Sphere) else 0.0)
    if max(near, 0.0) < min_gap - GAP_SLACK:
        return False
    return None


#: Alternating projections of :func:`_polytope_gap_bounds` from each centre.
GAP_PROJECTIONS = 4


def _extent(ob: Any, nx: float, ny: float, nz: float) -> float:
    """Half-width of a rectangle or box along the unit vector ``n`` (its support about its centre)."""
    if isinstance(ob, Rectangle):
        ha, hb = 0.5 * float(ob.size[0]), 0.5 * float(ob.size[1])
        u, v = ob.u.tolist(), ob.v.tolist()
        return ha * abs(nx * u[0] + ny * u[1] + nz * u[2]) + hb * abs(nx * v[0] + ny * v[1] + nz * v[2])
    hx, hy, hz = (0.5 * float(x) for x in ob.size)
    return hx * abs(nx) + hy * abs(ny) + hz * abs(nz)


def _polytope_gap_bounds(a: Any, b: Any, below: float = -math.inf) -> tuple[float, float]:
    """``(lower, upper)`` bounds of the gap between two rectangles or boxes, in scalar arithmetic.

    Upper: the distance of a point of ``a`` to a point of ``b``, the smallest over
    :data:`GAP_PROJECTIONS` alternating projections (closest point of one to the last point of
    the other) from each centre; 0 where a point of one is inside the other (they intersect).
    Lower: the separation along the last pair's direction ``n`` (a separating-axis bound, true
    for every unit vector): ``n . (c_b - c_a)`` less both half-widths along ``n``.
    As soon as two points closer than ``below`` are found, ``(-inf, their distance)``: the
    upper bound alone decides then (most pairs the sampler draws are that close).
    """
    best, pair = math.inf, None
    for first, second in ((a, b), (b, a)):
        x = tuple(first.center.tolist())
        for _ in range(GAP_PROJECTIONS):
            *y, inside = second.closest_point_xyz(*x)
            d = math.dist(x, y)
            if inside or d == 0.0:
                return -math.inf, 0.0
            if d < below:
                return -math.inf, d
            if d < best:
                best, pair = d, ((x, y) if first is a else (y, x))  # (point of a, point of b)
            *x, inside = first.closest_point_xyz(*y)
            d = math.dist(x, y)
            if inside or d == 0.0:
                return -math.inf, 0.0
            if d < below:
                return -math.inf, d
            if d < best:
                best, pair = d, ((x, y) if first is a else (y, x))
    assert pair is not None
    pa, pb = pair
    nx, ny, nz = ((q - p) / best for p, q in zip(pa, pb))
    ca, cb = a.center.tolist(), b.center.tolist()
    sep = nx * (cb[0] - ca[0]) + ny * (cb[1] - ca[1]) + nz * (cb[2] - ca[2])
    return sep - _extent(a, nx, ny, nz) - _extent(b, nx, ny, nz), best


def _uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """``rng.uniform(low, high)``, the same number from the same draw (numpy computes
    ``low + (high - low) * rng.random()``), without its argument broadcasting: 0.6 against 4 us,
    and the samplers draw ~100 a scene."""
    return low + (high - low) * rng.random()


def _facing(psi: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """In-plane axes (u horizontal, v = e_z) of a vertical plate whose normal is at ``psi + yaw``."""
    n = np.array([math.cos(psi + yaw), math.sin(psi + yaw), 0.0])
    return np.array([-n[1], n[0], 0.0]), np.array([0.0, 0.0, 1.0])


@functools.lru_cache(maxsize=16)
def _lateral(psi: float) -> np.ndarray:
    """The horizontal unit vector to the left of heading ``psi``, read-only: shared by the draws of a scene."""
    lat = np.array([-math.sin(psi), math.cos(psi), 0.0])
    lat.flags.writeable = False
    return lat


class Draw(NamedTuple):
    """One drawn obstacle before it is built (:func:`_paper_draw`, :func:`_body_draw`,
    :func:`_build`): what the placed obstacles' centres are tested against first."""

    kind: str
    cls: type
    args: tuple  # the constructor's arguments, the centre first
    bound: float  # bounding radius
    core: float  # sphere radius, 0 for a polytope


def _path_point(rng: np.random.Generator, spec: Any, tip0: np.ndarray, goal: np.ndarray,
                psi: float) -> tuple[float, float, float]:
    """An obstacle's point on the way: ``tip0 + s (goal - tip0) + N(0, sigma) lat`` with ``s``
    uniform in ``spec.along`` (drawn first), coordinate by coordinate (numpy's operations on
    each number, so its values)."""
    s = _uniform(rng, *spec.along)
    t0x, t0y, t0z = tip0.tolist()
    gx, gy, gz = goal.tolist()
    off = rng.normal(0.0, spec.lateral_sigma)
    lx, ly, lz = _lateral(psi).tolist()
    return t0x + s * (gx - t0x) + off * lx, t0y + s * (gy - t0y) + off * ly, t0z + s * (gz - t0z) + off * lz


def _paper_draw(rng: np.random.Generator, spec: PaperSpec, tip0: np.ndarray, goal: np.ndarray,
                psi: float, kind: str | None = None) -> Draw:
    """The numbers of one obstacle of the ``paper`` distribution on the way from ``tip0`` to
    ``goal``, drawn, not yet built (:func:`_build` builds it): a draw the placed obstacles'
    centres reject (:func:`_crowded`, most of them) is never built.

    ``kind`` given: that kind (the ``mixed`` distribution has drawn it already).
    """
    if kind is None:
        kind = spec.kinds[int(rng.integers(len(spec.kinds)))]
    px, py, pz = _path_point(rng, spec, tip0, goal, psi)
    if kind == "wall":
        u, v = _facing(psi, _uniform(rng, -spec.yaw, spec.yaw))
        w = _uniform(rng, *spec.wall_width)
        return Draw(kind, Rectangle, (np.array([px, py, 0.5 * spec.wall_top]), u, v, np.array([w, spec.wall_top])),
                    Rectangle.bounding_radius_of(w, spec.wall_top), 0.0)
    if kind == "plate":
        u, v = _facing(psi, _uniform(rng, -spec.yaw, spec.yaw))
        w = _uniform(rng, *spec.plate_width)
        h = _uniform(rng, *spec.plate_height)
        lower = pz - _uniform(rng, *spec.plate_dip)
        return Draw(kind, Rectangle, (np.array([px, py, lower + 0.5 * h]), u, v, np.array([w, h])),
                    Rectangle.bounding_radius_of(w, h), 0.0)
    if kind == "sphere":
        rad = float(_uniform(rng, *spec.sphere_radius))
        # on_path + (0, 0, lift * rad): + 0.0 in x and y as numpy adds it
        return Draw(kind, Sphere, (np.array([px + 0.0, py + 0.0, pz + _uniform(rng, *spec.sphere_lift) * rad]), rad),
                    rad, rad)
    raise ParameterError(f"obstacle kind {kind!r}: expected 'wall', 'plate' or 'sphere'")


def _build(draw: Draw) -> tuple[Any, str]:
    """The obstacle of a :class:`Draw`, and its kind."""
    return draw.cls(*draw.args), draw.kind


def _crowded(draw: Draw, placed: list[Any], min_gap: float) -> bool:
    """``True`` if the centres alone put the drawn obstacle closer than ``min_gap`` to one of those
    ``placed`` (:func:`_gap_by_centres`): then :func:`_fits` rejects it, whatever else holds."""
    if not placed:
        return False
    c = draw.args[0].tolist()
    return any(_gap_by_centres(c, draw.bound, draw.core, p, min_gap) is False for p in placed)


def _placed(draw: Draw, placed: list[Any], keep_out: np.ndarray, tip0: np.ndarray, r: float,
            min_gap: float) -> Any:
    """The drawn obstacle, built, if it fits among those ``placed`` (:func:`_fits`), else ``None``;
    one the centres reject (:func:`_crowded`) is not built."""
    if _crowded(draw, placed, min_gap):
        return None
    ob, _ = _build(draw)
    return ob if _fits(ob, placed, keep_out, tip0, r, min_gap) else None


def _body_draw(rng: np.random.Generator, spec: BodySpec, tip0: np.ndarray, goal: np.ndarray,
               psi: float, r: float) -> Draw | None:
    """The numbers of one obstacle of the ``body``/``mixed`` distributions, not yet built
    (:func:`_paper_draw`); ``None`` if its kind does not fit here."""
    kind = spec.kinds[int(rng.integers(len(spec.kinds)))]
    if kind in ("wall", "plate", "sphere"):
        return _paper_draw(rng, spec, tip0, goal, psi, kind=kind)  # type: ignore[arg-type]
    px, py, zp = _path_point(rng, spec, tip0, goal, psi)
    if kind == "float_sphere":
        c = np.array([px + 0.0, py + 0.0, zp + _uniform(rng, *spec.float_vertical)])
        rad = float(_uniform(rng, *spec.float_radius))
        return Draw(kind, Sphere, (c, rad), rad, rad)
    if kind == "float_plate":
        u, v = _facing(psi, _uniform(rng, -spec.yaw, spec.yaw))
        c = np.array([px + 0.0, py + 0.0, zp + _uniform(rng, *spec.float_vertical)])
        w, h = _uniform(rng, *spec.float_plate[0]), _uniform(rng, *spec.float_plate[1])
        return Draw(kind, Rectangle, (c, u, v, np.array([w, h])), Rectangle.bounding_radius_of(w, h), 0.0)
    if kind == "low_sphere":
        rad = float(_uniform(rng, *spec.low_radius))
        # top between 5 mm + r below the path and half the path height below it
        depth = _uniform(rng, spec.low_depth[0] + r, max(spec.low_depth[1] * zp, spec.low_depth[0] + r))
        cz = zp - depth - rad
        if cz < rad:
            return None
        return Draw(kind, Sphere, (np.array([px, py, cz]), rad), rad, rad)
    if kind == "floor_box":
        h = min(_uniform(rng, *spec.box_height), zp - r - GOAL_MARGIN)
        if h <= 0.005:
            return None
        size = np.array([_uniform(rng, *spec.box_side), _uniform(rng, *spec.box_side), h])
        return Draw(kind, Box, (np.array([px, py, 0.5 * h]), size), Box.bounding_radius_of(size), 0.0)
    if kind == "curtain":
        u, v = _facing(psi, _uniform(rng, -spec.yaw, spec.yaw))
        w = _uniform(rng, *spec.curtain_width)
        lower = zp - _uniform(rng, *spec.curtain_dip)
        size = (w, spec.wall_top - lower)
        return Draw(kind, Rectangle, (np.array([px, py, 0.5 * (lower + spec.wall_top)]), u, v, np.array(size)),
                    Rectangle.bounding_radius_of(*size), 0.0)
    if kind == "fence":
        u, v = _facing(psi, _uniform(rng, -spec.yaw, spec.yaw))
        w = _uniform(rng, *spec.fence_width)
        h = _uniform(rng, *spec.fence_height) * zp
        return Draw(kind, Rectangle, (np.array([px, py, 0.5 * h]), u, v, np.array([w, h])),
                    Rectangle.bounding_radius_of(w, h), 0.0)
    raise ParameterError(f"obstacle kind {kind!r}: expected one of {list(ALL_KINDS)}")


def _draw_goal(rng: np.random.Generator, spec: Any, tip0: np.ndarray,
               body0: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Heading ``psi``, goal, and the points obstacles must keep clear of (goal, the column
    below it, the start body); draws ``psi``, the distance and the height, in that order."""
    psi = _uniform(rng, -math.pi, math.pi)
    dist = _uniform(rng, *spec.goal_distance)
    hz = _uniform(rng, *spec.goal_height)
    goal = np.array([tip0[0], tip0[1], 0.0]) + dist * np.array([math.cos(psi), math.sin(psi), 0.0]) \
        + np.array([0.0, 0.0, hz])
    column = np.column_stack([np.full(N_BODY, goal[0]), np.full(N_BODY, goal[1]),
                              np.linspace(0.0, goal[2], N_BODY)])
    return psi, goal, np.vstack([goal[None, :], column, body0])


def _draw_body(rng: np.random.Generator, spec: BodySpec, tip0: np.ndarray, body0: np.ndarray,
               r: float) -> tuple[np.ndarray, list[Any], list[str]] | None:
    """Goal and obstacles of the ``body``/``mixed`` distributions (the rules of :func:`_draw_paper`)."""
    psi, goal, keep_out = _draw_goal(rng, spec, tip0, body0)
    obstacles: list[Any] = []
    kinds: list[str] = []
    for _k in range(int(rng.integers(spec.n_obstacles[0], spec.n_obstacles[1] + 1))):
        for _t in range(OBSTACLE_TRIES):
            draw = _body_draw(rng, spec, tip0, goal, psi, r)
            if draw is None:
                continue
            kind = draw.kind
            if kind in ("wall", "curtain") and (kinds.count("wall") + kinds.count("curtain")) >= spec.max_walls:
                continue
            if kind == "fence" and kinds.count("fence") >= spec.max_fences:
                continue
            ob = _placed(draw, obstacles, keep_out, tip0, r, spec.min_gap)
            if ob is None:
                continue
            obstacles.append(ob)
            kinds.append(kind)
            break
    if not obstacles:
        return None
    return goal, obstacles, kinds


def _fits(ob: Any, placed: list[Any], keep_out: np.ndarray, tip0: np.ndarray, r: float,
          min_gap: float) -> bool:
    """The controller-free feasibility rules of one obstacle (module docstring); the one that
    rejects most draws (the gap to those placed) first, as the order does not change the answer."""
    if not all(gap_at_least(ob, other, min_gap) for other in placed):
        return False
    if float(ob.signed_distance(tip0)) < SENSOR_RANGE + GOAL_MARGIN:
        return False
    return not float(np.min(ob.signed_distance(keep_out))) < r + GOAL_MARGIN


def _draw_paper(rng: np.random.Generator, spec: PaperSpec, tip0: np.ndarray, body0: np.ndarray,
                r: float) -> tuple[np.ndarray, list[Any], list[str]] | None:
    """Goal and obstacles of the ``paper`` distribution, or ``None`` if an obstacle did not fit."""
    psi, goal, keep_out = _draw_goal(rng, spec, tip0, body0)
    obstacles: list[Any] = []
    kinds: list[str] = []
    for _k in range(int(rng.integers(spec.n_obstacles[0], spec.n_obstacles[1] + 1))):
        for _t in range(OBSTACLE_TRIES):
            draw = _paper_draw(rng, spec, tip0, goal, psi)
            kind = draw.kind
            if kind == "wall" and kinds.count("wall") >= spec.max_walls:
                continue
            ob = _placed(draw, obstacles, keep_out, tip0, r, spec.min_gap)
            if ob is None:
                continue
            obstacles.append(ob)
            kinds.append(kind)
            break
    if not obstacles:
        return None
    assert float(np.min(min_signed_distance(obstacles, keep_out))) >= r + GOAL_MARGIN
    return goal, obstacles, kinds


def _draw_clutter(rng: np.random.Generator, spec: ClutterSpec, tip0: np.ndarray) -> tuple[np.ndarray, list[Any], list[str]]:
    psi = _uniform(rng, -math.pi, math.pi)
    dist = _uniform(rng, *spec.goal_distance)
    hz = _uniform(rng, *spec.goal_height)
    d_hat = np.array([math.cos(psi), math.sin(psi), 0.0])
    goal = np.array([tip0[0], tip0[1], 0.0]) + dist * d_hat + np.array([0.0, 0.0, hz])
    lat = np.array([-d_hat[1], d_hat[0], 0.0])
    obstacles: list[Any] = []
    kinds: list[str] = []
    for _k in range(int(rng.integers(spec.n_obstacles[0], spec.n_obstacles[1] + 1))):
        s = _uniform(rng, *spec.along)
        c = tip0 + s * (goal - tip0) + rng.normal(0.0, spec.lateral_sigma) * lat \
            + np.array([0.0, 0.0, _uniform(rng, *spec.vertical)])
        if rng.random() < spec.p_sphere:
            obstacles.append(Sphere(c, float(_uniform(rng, *spec.sphere_radius))))
            kinds.append("sphere")
        else:
            yaw = _uniform(rng, -spec.rect_yaw, spec.rect_yaw)
            u, v = _facing(psi, yaw)
            obstacles.append(Rectangle(c, u, v, np.array([_uniform(rng, *spec.rect_width),
                                                          _uniform(rng, *spec.rect_height)])))
            kinds.append("plate")
    return goal, obstacles, kinds


def check_seed(seed: Any) -> int:
    """``seed`` as an ``int``: a scene's seed is an integer >= 0.

    Raises
    ------
    ParameterError
        Naming the value, for anything else (a float, a string, a negative number, a bool).
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ParameterError(f"seed {seed!r}: expected an integer >= 0")
    return int(seed)


def check_duration(duration: Any) -> float | None:
    """``duration`` as a ``float`` (``None``, the scene's own, stays ``None``): positive and finite [s].

    Raises
    ------
    ParameterError
        Naming the value, for anything else.
    """
    if duration is None:
        return None
    if isinstance(duration, bool) or not isinstance(duration, numbers.Real) or not (
            math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration {duration!r}: expected a positive number of seconds, or None "
                             "(the scene's own)")
    return float(duration)


def generate(seed: int, spec: SpecLike = "paper", duration: float | None = None, *,
             compiled: bool = True) -> Environment:
    """The random environment of ``seed`` drawn from ``spec`` (a name in :data:`SPECS` or a spec).

    Parameters
    ----------
    seed : int
    spec : str, PaperSpec, ClutterSpec or BodySpec
    duration : float, optional
        Simulated time [s]; default ``ceil(2.5 |goal - start tip| / v_d + 10)`` (``v_d`` = 0.025 m/s of the default gains).
    compiled : bool
        Draw with the compiled sampler where it is available
        (:mod:`softarm_fmu.evaluation.env_kernel`: the same draws and rules, the same scene);
        ``False``: always in Python.

    Raises
    ------
    ParameterError
        For an unknown distribution, a seed that is not an integer >= 0 (:func:`check_seed`) or a
        duration that is not positive (:func:`check_duration`).
    SoftArmError
        If no valid environment is found in :data:`MAX_TRIES` attempts.
    """
    from ..world.scenario import Goal, Scenario
    from ..variables import Q_START_DEFAULT, TABLE1

    sp = resolve_spec(spec)
    duration = check_duration(duration)
    seed = check_seed(seed)
    rng = np.random.default_rng(seed)
    q0 = np.array(Q_START_DEFAULT, dtype=float)
    r = TABLE1["r"]
    body0 = _default_start_body()
    tip0 = body0[-1]
    drawn = _draw_compiled(rng, sp, tip0, body0, r) if compiled else None
    if drawn is None:
        drawn = _draw_python(rng, sp, tip0, body0, r)
    if not drawn[1]:
        raise SoftArmError(f"no valid environment for seed {seed} ({sp.name} distribution) in {MAX_TRIES} attempts")
    goal, obstacles, kinds = drawn
    T = duration if duration is not None else float(math.ceil(2.5 * np.linalg.norm(goal - tip0) / V_D + 10.0))
    sc = Scenario(name=scene_name(sp.name, seed), duration=T, q_start=q0, goals=[Goal(goal)],
                  obstacles=obstacles, source=None,
                  description=f"random environment of seed {seed} ({sp.name} distribution: "
                              f"{', '.join(kinds)})")
    return Environment(int(seed), sp.name, sc, tuple(kinds))


def _draw_python(rng: np.random.Generator, sp: Any, tip0: np.ndarray, body0: np.ndarray,
                 r: float) -> tuple[np.ndarray, list[Any], list[str]]:
    """The rejection sampler of :func:`generate` in Python: ``(goal, obstacles, kinds)`` of the
    first of :data:`MAX_TRIES` draws that passes every rule (no obstacles: none did)."""
    goal = tip0
    for _ in range(MAX_TRIES):
        if isinstance(sp, PaperSpec):
            drawn = _draw_paper(rng, sp, tip0, body0, r)
            if drawn is None:
                continue
            goal, obstacles, kinds = drawn
        elif isinstance(sp, BodySpec):
            drawn_b = _draw_body(rng, sp, tip0, body0, r)
            if drawn_b is None:
                continue
            goal, obstacles, kinds = drawn_b
        else:
            goal, obstacles, kinds = _draw_clutter(rng, sp, tip0)
        if float(min_signed_distance(obstacles, goal[None, :])[0]) < r + GOAL_MARGIN:
            continue
        if float(np.min(min_signed_distance(obstacles, body0))) < r + GOAL_MARGIN:
            continue
        if float(min_signed_distance(obstacles, tip0[None, :])[0]) < SENSOR_RANGE + GOAL_MARGIN:
            continue
        return goal, obstacles, kinds
    return goal, [], []


def _draw_compiled(rng: np.random.Generator, sp: Any, tip0: np.ndarray, body0: np.ndarray,
                   r: float) -> tuple[np.ndarray, list[Any], list[str]] | None:
    """:func:`_draw_python` by the compiled sampler (:func:`softarm_fmu.evaluation.env_kernel.sample`,
    the same draws and rules), the obstacles built here from its numbers; ``None`` where it does
    not apply or is not available."""
    from . import env_kernel

    family = "paper" if isinstance(sp, PaperSpec) else ("body" if isinstance(sp, BodySpec) else "clutter")
    out = env_kernel.sample(rng, sp, family, tuple(getattr(sp, "kinds", ())), tip0, body0, r, all_kinds=ALL_KINDS,
                            family_kinds=PaperSpec.kinds if family == "paper" else ALL_KINDS,
                            goal_margin=GOAL_MARGIN, sensor_range=SENSOR_RANGE, gap_slack=GAP_SLACK,
                            max_tries=MAX_TRIES, obstacle_tries=OBSTACLE_TRIES)
    if out is None:
        return None
    goal, drawn = out
    obstacles: list[Any] = []
    for _kind, cls, a in drawn:
        if cls == "sphere":
            obstacles.append(Sphere(np.array(a[:3]), a[3]))
        elif cls == "rectangle":
            obstacles.append(Rectangle(np.array(a[:3]), np.array(a[3:6]), np.array(a[6:9]), np.array(a[9:11])))
        else:
            obstacles.append(Box(np.array(a[:3]), np.array(a[3:6])))
    return goal, obstacles, [k for k, _, _ in drawn]


def make_environment(seed: int, spec: SpecLike = "paper", duration: float | None = None) -> Any:
    """The scenario (:class:`softarm_fmu.world.scenario.Scenario`) of :func:`generate`."""
    return generate(seed, spec, duration).scenario


def scene_name(distribution: str, seed: int) -> str:
    """The name of the scene of ``seed`` of a distribution: ``bench-DIST-SEED`` (``bench-paper-7``),
    as ``softarm bench`` and ``softarm sweep`` report it and ``softarm run`` takes it."""
    return f"bench-{distribution}-{int(seed)}"


_SCENE_NAME = re.compile(r"bench-([a-z_]+)-([0-9]+)")


def scene_by_name(name: str) -> Any:
    """The scenario a :func:`scene_name` names (with its own duration), or ``None`` for a name of
    another form.

    Raises
    ------
    ParameterError
        For the name of a distribution that does not exist (:func:`resolve_spec`).
    """
    m = _SCENE_NAME.fullmatch(name)
    return make_environment(int(m.group(2)), m.group(1)) if m else None


def environment_dict(sc: Any) -> dict[str, Any]:
    """JSON-ready description of a scenario (the TOML schema's fields)."""
    obs = []
    for ob in sc.obstacles:
        kind = type(ob).__name__.lower()
        d: dict[str, Any] = {"type": kind, "center": np.asarray(ob.center).tolist()}
        if kind == "sphere":
            d["radius"] = float(ob.radius)
        elif kind == "rectangle":
            d.update(u=np.asarray(ob.u).tolist(), v=np.asarray(ob.v).tolist(), size=np.asarray(ob.size).tolist())
        else:
            d["size"] = np.asarray(ob.size).tolist()
        obs.append(d)
    return {"name": sc.name, "duration": sc.duration, "start": {"q": np.asarray(sc.q_start).tolist()},
            "goals": [{"position": np.asarray(g.position).tolist(), "tolerance": g.tolerance} for g in sc.goals],
            "obstacles": obs}

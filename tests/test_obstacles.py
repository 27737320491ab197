"""Obstacles and the proximity sensor against brute-force references.

Closest points and distances are checked against dense sampling of each
obstacle's surface (and, for solids, of its volume), inside/outside against
the closed-form membership tests, and the sensor against a brute-force scan
of all obstacles.
"""
from __future__ import annotations

import numpy as np
import pytest

from softarm_fmu.errors import ParameterError
from softarm_fmu.world.obstacles import Box, Obstacle, Rectangle, Sphere, golden_segment_distance, min_signed_distance
from softarm_fmu.controller.sensor import Sensor

RNG = np.random.default_rng(7)


def _sphere_samples(s: Sphere, n: int = 60_000) -> np.ndarray:
    v = RNG.normal(size=(n, 3))
    return s.center + s.radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def _rect_samples(r: Rectangle, n: int = 201) -> np.ndarray:
    a = np.linspace(-0.5, 0.5, n) * r.size[0]
    b = np.linspace(-0.5, 0.5, n) * r.size[1]
    A, B = np.meshgrid(a, b)
    return r.center + A.reshape(-1, 1) * r.u + B.reshape(-1, 1) * r.v


def _box_surface_samples(b: Box, n: int = 121) -> np.ndarray:
    pts = []
    h = b.size / 2
    g = np.linspace(-1, 1, n)
    U, V = np.meshgrid(g, g)
    U, V = U.ravel(), V.ravel()
    for ax in range(3):
        o1, o2 = [i for i in range(3) if i != ax]
        for s in (-1, 1):
            p = np.zeros((U.size, 3))
            p[:, ax] = s * h[ax]
            p[:, o1] = U * h[o1]
            p[:, o2] = V * h[o2]
            pts.append(b.center + p)
    return np.concatenate(pts)


def _brute(points, samples):
    out_p, out_d = [], []
    for p in points:
        d = np.linalg.norm(samples - p, axis=1)
        i = int(np.argmin(d))
        out_p.append(samples[i])
        out_d.append(d[i])
    return np.array(out_p), np.array(out_d)


SPHERE = Sphere([0.1, -0.05, 0.12], 0.03)
RECT = Rectangle([0.2, 0.0, 0.1], [0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.08, 0.05])
BOX = Box([-0.1, 0.05, 0.15], [0.04, 0.06, 0.02])


def _query_points(center, spread, n=60):
    return center + spread * RNG.uniform(-1, 1, size=(n, 3))


def test_sphere_closest_point_and_distance_vs_sampling():
    pts = _query_points(SPHERE.center, 0.08)
    ref_p, ref_d = _brute(pts, _sphere_samples(SPHERE))
    inside = np.linalg.norm(pts - SPHERE.center, axis=1) < SPHERE.radius
    # 60 000 random surface samples: nearest one within ~1 mm, its distance within ~0.1 mm
    np.testing.assert_allclose(SPHERE.closest_point(pts), ref_p, atol=2e-3)
    np.testing.assert_allclose(np.abs(SPHERE.signed_distance(pts)), ref_d, atol=2e-4)
    np.testing.assert_array_equal(SPHERE.signed_distance(pts) < 0, inside)


def test_rectangle_closest_point_and_distance_vs_sampling():
    pts = _query_points(RECT.center, 0.1)
    ref_p, ref_d = _brute(pts, _rect_samples(RECT))
    # sample spacing 0.4 mm x 0.25 mm: the nearest sample is within 0.24 mm
    np.testing.assert_allclose(RECT.closest_point(pts), ref_p, atol=2.5e-4)
    np.testing.assert_allclose(RECT.signed_distance(pts), ref_d, atol=2.5e-4)
    assert np.all(RECT.signed_distance(pts) >= 0)
    # the normal is u x v and the plate lies in its plane
    np.testing.assert_allclose(RECT.normal, np.cross(RECT.u, RECT.v), atol=1e-15)
    np.testing.assert_allclose((RECT.corners() - RECT.center) @ RECT.normal, 0, atol=1e-15)


def test_box_closest_point_and_signed_distance_vs_sampling():
    pts = _query_points(BOX.center, 0.06, n=80)
    pts[:10] = BOX.center + 0.9 * (BOX.size / 2) * RNG.uniform(-1, 1, size=(10, 3))  # inside
    ref_p, ref_d = _brute(pts, _box_surface_samples(BOX))
    inside = np.all(np.abs(pts - BOX.center) < BOX.size / 2, axis=1)
    assert inside[:10].all()
    # sample spacing <= 0.5 mm on the faces
    np.testing.assert_allclose(BOX.closest_point(pts), ref_p, atol=5e-4)
    sd = BOX.signed_distance(pts)
    np.testing.assert_allclose(np.abs(sd), ref_d, atol=5e-4)
    np.testing.assert_array_equal(sd < 0, inside)


@pytest.mark.parametrize("ob", [SPHERE, RECT, BOX], ids=["sphere", "rectangle", "box"])
def test_single_point_query_agrees_with_the_vectorised_one(ob):
    for p in _query_points(ob.center, 0.08, n=40):
        cx, cy, cz, inside = ob.closest_point_xyz(*p)
        np.testing.assert_allclose([cx, cy, cz], ob.closest_point(p), atol=1e-15)
        assert inside == bool(ob.signed_distance(p) < 0)


@pytest.mark.parametrize("ob", [SPHERE, RECT, BOX], ids=["sphere", "rectangle", "box"])
def test_shapes_of_vectorised_queries(ob):
    p = RNG.normal(size=(4, 5, 3)) * 0.1
    assert ob.closest_point(p).shape == (4, 5, 3)
    assert np.shape(ob.signed_distance(p)) == (4, 5)
    assert np.ndim(ob.signed_distance(p[0, 0])) == 0


def _textbook_signed_distance(ob, p: np.ndarray) -> np.ndarray:
    """The definitions on (..., 3) arrays: |p - c| - r; |p - closest point|; the box's outside
    length plus its inside part."""
    if isinstance(ob, Sphere):
        return np.linalg.norm(p - ob.center, axis=-1) - ob.radius
    if isinstance(ob, Rectangle):  # the closest point: the in-plane coordinates clipped to the half sizes
        d = p - ob.center
        a = np.clip(np.sum(d * ob.u, axis=-1), -0.5 * ob.size[0], 0.5 * ob.size[0])
        b = np.clip(np.sum(d * ob.v, axis=-1), -0.5 * ob.size[1], 0.5 * ob.size[1])
        return np.linalg.norm(p - (ob.center + a[..., None] * ob.u + b[..., None] * ob.v), axis=-1)
    d = np.abs(p - ob.center) - 0.5 * ob.size
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(np.max(d, axis=-1), 0.0)


@pytest.mark.parametrize("shape", [(3,), (1, 3), (7, 3), (2500, 3), (40, 11, 3), (2, 3, 4, 3)])
def test_signed_distance_is_the_definition_bit_for_bit(shape):
    """Written out per coordinate (fast on long arrays of short rows), the same numbers as the
    definitions in every shape, on random obstacles and on points with ties and exact zeros."""
    rng = np.random.default_rng(len(shape) * 100 + shape[0])
    for trial in range(20):
        c = rng.uniform(-0.2, 0.3, 3)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        v = np.cross(u, rng.normal(size=3))
        v /= np.linalg.norm(v)
        p = rng.uniform(-0.4, 0.5, shape)
        if trial % 4 == 0:
            p = np.round(p, 2)
        for ob in (Sphere(c, 0.05), Rectangle(c, u, v, rng.uniform(0.01, 0.3, 2)), Box(c, rng.uniform(0.01, 0.2, 3))):
            got = ob.signed_distance(p)
            assert np.shape(got) == shape[:-1]
            np.testing.assert_array_equal(got, _textbook_signed_distance(ob, p))


@pytest.mark.parametrize("ob", [SPHERE, RECT, BOX], ids=["sphere", "rectangle", "box"])
@pytest.mark.parametrize("bad", [np.zeros((5, 2)), np.zeros((4,)), np.float64(1.0)], ids=["5x2", "4", "scalar"])
def test_signed_distance_refuses_points_that_are_not_triples(ob, bad):
    with pytest.raises(ParameterError, match=r"points must have shape \(\.\.\., 3\), got shape"):
        ob.signed_distance(bad)


@pytest.mark.parametrize("ob", [SPHERE, RECT, BOX], ids=["sphere", "rectangle", "box"])
def test_segment_distance_vs_dense_sampling_of_the_segment(ob):
    a = _query_points(ob.center, 0.1, n=30)
    b = _query_points(ob.center, 0.1, n=30)
    got = ob.segment_distance(a, b)
    t = np.linspace(0, 1, 4001)
    for i in range(len(a)):
        seg = a[i] + t[:, None] * (b[i] - a[i])
        ref = np.min(ob.signed_distance(seg))
        step = np.linalg.norm(b[i] - a[i]) / 4000
        assert ref - step <= got[i] <= ref + 1e-12


def _random_obstacle(rng: np.random.Generator) -> Obstacle:
    c = rng.uniform(-0.05, 0.05, 3)
    x = rng.uniform()
    if x < 0.3:
        return Sphere(c, float(rng.uniform(0.01, 0.04)))
    if x < 0.6:
        return Box(c, rng.uniform(0.02, 0.08, 3))
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    v = np.cross(u, rng.normal(size=3))
    v /= np.linalg.norm(v)
    return Rectangle(c, u, v, rng.uniform(0.02, 0.2, 2))


def test_closed_form_segment_distance_equals_the_golden_section_search():
    """The closed form (candidate points) against the independent golden-section search on the same
    convex function: never above it (both are distances of points of the segment, the closed form's
    the minimiser's), below it by at most the search's bracket; segments from 10 um to 30 cm long,
    passing, entering and crossing, axis-parallel ones (zero denominators) and points."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for trial in range(600):
        ob = _random_obstacle(rng)
        a = rng.uniform(-0.1, 0.1, (20, 3))
        b = a + rng.normal(0.0, 10 ** rng.uniform(-5, -0.5), (20, 3))
        b[:3] = a[:3]                       # zero length
        b[3:8, 1:] = a[3:8, 1:]             # parallel to x (zero denominators in the box frame)
        exact = ob.segment_distance(a, b)
        golden = golden_segment_distance(ob, a, b)
        assert np.all(exact <= golden + 1e-16), (trial, ob)
        worst = max(worst, float(np.max(golden - exact)))
        np.testing.assert_array_equal(exact[:3], ob.signed_distance(a[:3]))
    assert worst < 1e-12


def test_an_obstacle_without_a_closed_form_gets_the_golden_section_search():
    class Ball(Obstacle):  # a sphere the closed form does not know
        def __init__(self) -> None:
            self.center = np.zeros(3)

        def signed_distance(self, points):
            return np.linalg.norm(np.asarray(points, dtype=float), axis=-1) - 0.02

    a, b = np.array([[-0.1, 0.03, 0.0]]), np.array([[0.1, 0.03, 0.0]])
    got = Ball().segment_distance(a, b)
    np.testing.assert_array_equal(got, golden_segment_distance(Ball(), a, b))
    assert got[0] == pytest.approx(0.01, abs=1e-12)


def test_segment_through_a_plate_touches_it():
    # both end points are 1 cm away, the segment passes through the plate
    c = RECT.center
    a, b = c + 0.01 * RECT.normal, c - 0.01 * RECT.normal
    assert RECT.signed_distance(a) == pytest.approx(0.01)
    assert RECT.segment_distance(a, b) < 1e-9


def test_min_signed_distance_over_several_obstacles():
    obs = [SPHERE, RECT, BOX]
    pts = RNG.uniform(-0.2, 0.3, size=(100, 3))
    ref = np.min(np.stack([o.signed_distance(pts) for o in obs]), axis=0)
    np.testing.assert_array_equal(min_signed_distance(obs, pts), ref)
    assert np.all(np.isinf(min_signed_distance([], pts)))


def test_bounding_radius_contains_the_obstacle():
    for ob, pts in ((SPHERE, _sphere_samples(SPHERE, 1000)), (RECT, _rect_samples(RECT, 21)),
                    (BOX, _box_surface_samples(BOX, 11))):
        assert np.max(np.linalg.norm(pts - ob.center, axis=1)) <= ob.bounding_radius + 1e-12


def test_bad_obstacles_raise_naming_the_value():
    with pytest.raises(ParameterError, match="radius"):
        Sphere([0, 0, 0], -1.0)
    with pytest.raises(ParameterError, match="unit"):
        Rectangle([0, 0, 0], [0, 2.0, 0], [1, 0, 0], [0.1, 0.1])
    with pytest.raises(ParameterError, match="perpendicular"):
        Rectangle([0, 0, 0], [0, 1.0, 0], [0, 0.6, 0.8], [0.1, 0.1])
    with pytest.raises(ParameterError, match="size"):
        Box([0, 0, 0], [0.1, 0.0, 0.1])
    with pytest.raises(ParameterError, match="center"):
        Sphere([0, 0], 1.0)


# ---------------------------------------------------------------- the sensor
def _brute_sense(obstacles, r_l, p):
    best, out = r_l, None
    for ob in obstacles:
        c = ob.closest_point(p)
        d = float(ob.signed_distance(p))
        r = c - p
        if d < 0:
            r = -r
        if abs(d) < r_l and d < best:
            best, out = d, r
    return out


def test_sensor_reports_the_closest_obstacle_within_range_only():
    obs = [SPHERE, RECT, BOX]
    sensor = Sensor(obs, 0.04)
    n_seen = 0
    for p in RNG.uniform(-0.2, 0.3, size=(3000, 3)):
        got = sensor.sense(p)
        ref = _brute_sense(obs, 0.04, p)
        if ref is None:
            assert got is None
        else:
            n_seen += 1
            np.testing.assert_allclose(got, ref, atol=1e-15)
            assert np.linalg.norm(got) < 0.04
    assert n_seen > 50  # the test visits the sensed region


def test_sensor_range_is_strict_and_nothing_beyond():
    s = Sphere([0, 0, 0], 0.02)
    sensor = Sensor([s], 0.04)
    assert sensor.sense([0.0601, 0, 0]) is None
    np.testing.assert_allclose(sensor.sense([0.0599, 0, 0]), [-0.0399, 0, 0], atol=1e-15)
    assert Sensor([], 0.04).sense([0, 0, 0]) is None


def test_sensor_inside_a_solid_points_into_the_material():
    b = Box([0, 0, 0], [0.1, 0.1, 0.1])
    r = Sensor([b], 0.04).sense([0.045, 0.0, 0.0])  # 5 mm inside the +x face
    np.testing.assert_allclose(r, [-0.005, 0, 0], atol=1e-15)
    r_out = Sensor([b], 0.04).sense([0.055, 0.0, 0.0])  # 5 mm outside
    np.testing.assert_allclose(r_out, [-0.005, 0, 0], atol=1e-15)


def test_sensor_rejects_a_bad_range():
    with pytest.raises(ParameterError, match="r_l"):
        Sensor([], 0.0)

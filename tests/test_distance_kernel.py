"""The compiled signed distances of a recording to its obstacles (softarm_fmu.world.distance_kernel).

Checked bit for bit against numpy's ``signed_distance`` and ``path_segment_distance`` (the
code it repeats) on random walks past, into and through spheres, plates and boxes, and the
path minimum against an independent reference, dense sampling of every segment.  Also: a
rectangle's distance of a point does not depend on the batch it is computed in; the metrics
and collision details of a bench run are the same with and without the kernel; obstacles of
another class, non-finite points and a machine without a compiler fall back to numpy.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from softarm_fmu.evaluation.metrics import obstacle_clearances
from softarm_fmu.studies import bench
from softarm_fmu.world import distance_kernel
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere
from test_bench import _fake_outcome
from test_tube_kernel import random_plate


@pytest.fixture(scope="module", autouse=True)
def _kernel_loaded() -> None:
    if distance_kernel.library() is None:  # the CI machine has a compiler: this is a failure, not a skip
        pytest.fail(f"the distance kernel did not load: {distance_kernel.status()}")


def _obstacles(seed: int) -> list:
    """Spheres, tilted plates (some vertical, some not) and boxes about the walks' region."""
    rng = np.random.default_rng(seed)
    obs: list = []
    for _ in range(int(rng.integers(2, 6))):
        c = rng.uniform([-0.08, -0.08, 0.02], [0.08, 0.08, 0.2])
        k = int(rng.integers(3))
        if k == 0:
            obs.append(Sphere(c, float(rng.uniform(0.01, 0.04))))
        elif k == 1:
            obs.append(random_plate(rng, c, 0.02, 0.12))
        else:
            obs.append(Box(c, rng.uniform(0.01, 0.08, 3)))
    return obs


def _walk(seed: int) -> np.ndarray:
    """A tip path: a drift plus a random walk, with repeated samples and zero-length steps."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 700))
    x = np.array([0.0, 0.0, 0.1]) + np.cumsum(rng.normal(0.0, 0.002, (n, 3)), axis=0) \
        + np.linspace(0.0, 1.0, n)[:, None] * rng.uniform(-0.12, 0.12, 3)
    if seed % 3 == 0:
        x = np.repeat(x, 2, axis=0)  # zero-length segments
    if seed % 4 == 0:
        x[len(x) // 2:] = x[len(x) // 2]  # the tip stops
    return x


@pytest.mark.parametrize("seed", range(30))
def test_signed_distances_are_numpys(seed: int) -> None:
    obs = _obstacles(seed)
    # the walk, and every obstacle's centre and points about it (inside the solids, on the plates)
    near = np.concatenate([ob.center + np.random.default_rng(seed).normal(0.0, 0.01, (20, 3)) for ob in obs])
    x = np.concatenate([_walk(seed), [ob.center for ob in obs], near])
    body = x[:, None, :] * np.linspace(0.2, 1.0, 11)[None, :, None]  # (n, 11, 3)
    got = distance_kernel.signed_distances(obs, x)
    assert got.shape == (len(obs), len(x))
    assert np.array_equal(got, np.array([ob.signed_distance(x) for ob in obs]))
    got_b = distance_kernel.signed_distances(obs, body, 0.015)
    assert np.array_equal(got_b, np.array([ob.signed_distance(body.reshape(-1, 3)) - 0.015 for ob in obs]))
    solid = [j for j, ob in enumerate(obs) if not isinstance(ob, Rectangle)]
    assert all(np.any(got[j] < 0.0) for j in solid)  # points inside each solid


@pytest.mark.parametrize("seed", range(30))
def test_path_segments_are_numpys_and_the_exact_minimum(seed: int) -> None:
    obs = _obstacles(seed)
    x = _walk(seed)
    d_x = np.array([ob.signed_distance(x) for ob in obs])
    seg_min, touch = distance_kernel.path_segments(obs, x, d_x, bench.TOUCH_M, bench.SEGMENT_SLACK)
    assert touch.dtype == bool and touch.shape == (len(obs), len(x) - 1)
    # an independent reference: 41 points on every segment (the exact minimum is at most theirs,
    # and at least theirs less half the spacing of the longest segment, the distance being 1-Lipschitz)
    t = np.linspace(0.0, 1.0, 41)
    pts = x[:-1, None, :] + t[None, :, None] * (x[1:] - x[:-1])[:, None, :]
    half_gap = 0.5 * float(np.max(np.linalg.norm(np.diff(x, axis=0), axis=1))) / 40
    for j, ob in enumerate(obs):
        want_min, want_touch = bench.path_segment_distance(ob, x, d_x[j])
        assert seg_min[j] == want_min and np.array_equal(touch[j], want_touch), (seed, j, ob)
        dense = float(np.min(ob.signed_distance(pts.reshape(-1, 3))))
        assert dense - half_gap - 1e-15 <= seg_min[j] <= dense + 1e-15, (seed, j, ob)


@pytest.mark.parametrize("seed", range(12))
def test_path_segments_grazing_an_obstacle_are_numpys(seed: int) -> None:
    """Paths that approach an obstacle, pass it within a millimetre or touch it and leave, in steps
    of 0.2 to 3 mm (and a few of 2 cm): the segments about the closest sample, which the distance's
    convexity rather than its slope excludes, and those it cannot (an end within 0.1 mm, inside a
    solid, a long step).  The kernel's minimum and touches are numpy's."""
    rng = np.random.default_rng(500 + seed)
    obs = _obstacles(seed)
    for j, ob in enumerate(obs):
        c = ob.center
        miss = [0.0, 5e-5, 8e-4, 3e-3][seed % 4]  # through, just past, near, clear
        ref = ob.closest_point(c + np.array([0.3, 0.2, 0.1])) if not isinstance(ob, Sphere) else \
            c + ob.radius * np.array([0.0, 0.0, 1.0])
        side = np.cross(rng.normal(size=3), ref - c)
        side /= np.linalg.norm(side)
        out = (ref - c) / max(np.linalg.norm(ref - c), 1e-12)
        n = int(rng.integers(50, 400))
        s = np.cumsum(rng.uniform(2e-4, 3e-3, n)) - 0.5 * n * 1.6e-3
        s[n // 3] += 0.02  # a long step
        x = ref + miss * out + s[:, None] * side[None, :]
        d_x = np.array([o.signed_distance(x) for o in obs])
        seg_min, touch = distance_kernel.path_segments(obs, x, d_x, bench.TOUCH_M, bench.SEGMENT_SLACK)
        for k, o in enumerate(obs):
            want_min, want_touch = bench.path_segment_distance(o, x, d_x[k])
            assert seg_min[k] == want_min and np.array_equal(touch[k], want_touch), (seed, j, k, o)


def test_a_rectangles_distance_does_not_depend_on_its_batch() -> None:
    """Each point's value alone, in a batch of 5 and of 2,000, on any machine: no BLAS in it."""
    rng = np.random.default_rng(3)
    plate = Rectangle([0.01, 0.02, 0.1], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0], [0.1, 0.06])
    p = rng.normal(0.0, 0.05, (2000, 3)) + np.array([0.0, 0.0, 0.1])
    alone = np.array([float(plate.signed_distance(q)) for q in p[:5]])
    assert np.array_equal(plate.signed_distance(p[:5]), alone)
    assert np.array_equal(plate.signed_distance(p)[:5], alone)
    # and the distance of the closest point, written out independently
    cp = plate.closest_point(p)
    assert np.allclose(plate.signed_distance(p), np.linalg.norm(p - cp, axis=1), rtol=0.0, atol=1e-15)


def test_bench_details_are_the_same_without_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    obs = [Sphere(np.array([0.03, 0.0, 0.05]), 0.02),
           Rectangle(np.array([0.05, 0.0, 0.1]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([0.1, 0.1])),
           Box(np.array([-0.05, 0.02, 0.05]), np.array([0.03, 0.04, 0.05]))]
    x = _walk(7)
    out = _fake_outcome(x, obs)
    with_kernel = bench.collision_details(out, ("sphere", "plate", "box"))
    dist = obstacle_clearances(out.result.rec, obs, out.result.plant.r)
    monkeypatch.setattr(distance_kernel, "library", lambda: None)
    assert distance_kernel.signed_distances(obs, x) is None
    a = np.random.default_rng(2).normal(size=(5, 17))
    assert np.array_equal(distance_kernel.row_min(a), a.min(axis=-1))
    assert bench.collision_details(out, ("sphere", "plate", "box")) == with_kernel
    numpy_dist = obstacle_clearances(out.result.rec, obs, out.result.plant.r)
    assert all(np.array_equal(a, b) for a, b in zip(dist, numpy_dist))


def test_other_classes_and_non_finite_points_are_left_to_numpy() -> None:
    class Wider(Sphere):
        def signed_distance(self, points):  # a subclass may compute otherwise
            return super().signed_distance(points) - 0.01

    x = _walk(2)
    assert distance_kernel.signed_distances([Wider(np.array([0.0, 0.0, 0.1]), 0.02)], x) is None
    s = Sphere(np.array([0.0, 0.0, 0.1]), 0.02)
    bad = x.copy()
    bad[1, 2] = math.nan
    assert distance_kernel.signed_distances([s], bad) is None
    d = np.array([s.signed_distance(x)])
    assert distance_kernel.path_segments([s], x[:1], d[:, :1], bench.TOUCH_M, bench.SEGMENT_SLACK) is None
    assert distance_kernel.path_segments([s], bad, d, bench.TOUCH_M, bench.SEGMENT_SLACK) is None
    # obstacle_clearances of the subclass: numpy's, with its own distance
    rec = _fake_outcome(x, [Wider(np.array([0.0, 0.0, 0.1]), 0.02)]).result.rec
    d_tip, _ = obstacle_clearances(rec, [Wider(np.array([0.0, 0.0, 0.1]), 0.02)], 0.015)
    assert np.array_equal(d_tip[0], s.signed_distance(x) - 0.01)


@pytest.mark.parametrize("shape", [(665, 17), (3, 665, 17), (4, 1), (1, 9), (7,)])
def test_row_minima_are_numpys(shape: tuple[int, ...]) -> None:
    a = np.random.default_rng(len(shape) * 100 + shape[-1]).normal(size=shape)
    got = distance_kernel.row_min(a)
    assert got.shape == shape[:-1] and np.array_equal(got, a.min(axis=-1))


def test_row_minima_with_a_nan_or_a_signed_zero_are_numpys() -> None:
    """numpy's reduction order decides the sign of a zero minimum: those rows are numpy's own."""
    a = np.abs(np.random.default_rng(5).normal(size=(6, 17))) + 0.5
    a[1, 4] = np.nan
    a[2, 3], a[2, 9] = 0.0, -0.0
    a[3, 0], a[3, 16] = -0.0, 0.0
    got, want = distance_kernel.row_min(a), a.min(axis=-1)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert distance_kernel.library().softarm_row_min(1, 17, np.ascontiguousarray(a[2]).ctypes.data,
                                                      np.empty(1).ctypes.data) == 1


def test_without_a_compiler_numpy_computes_and_says_why(no_compiler) -> None:
    x = _walk(4)
    obs = _obstacles(4)
    assert distance_kernel.library() is None
    assert "no C compiler found" in distance_kernel.status()
    assert distance_kernel.signed_distances(obs, x) is None
    rec = _fake_outcome(x, obs).result.rec
    d_tip, d_body = obstacle_clearances(rec, obs, 0.015)
    assert np.array_equal(d_tip, np.array([ob.signed_distance(x) for ob in obs]))


@pytest.mark.parametrize("seed", range(20))
def test_a_recordings_distances_and_minima_in_one_call_are_numpys(seed: int) -> None:
    """The tip's and the backbone's distances per obstacle, each sample's closest backbone point
    per obstacle and both clearances over all obstacles: numpy's reductions of numpy's distances."""
    obs = _obstacles(seed)
    x = _walk(seed)
    body = x[:, None, :] * np.linspace(0.2, 1.0, 11)[None, :, None]
    got = distance_kernel.recording_distances(obs, x, body, 0.015)
    d_tip = np.array([ob.signed_distance(x) for ob in obs])
    d_body = np.array([ob.signed_distance(body.reshape(-1, 3)) - 0.015 for ob in obs]).reshape(len(obs), *body.shape[:2])
    assert np.array_equal(got.d_tip, d_tip) and np.array_equal(got.d_body, d_body)
    assert np.array_equal(got.body_per_obstacle, d_body.min(axis=2))
    assert np.array_equal(got.tip, np.min(d_tip, axis=0))
    assert np.array_equal(got.body, np.min(d_body, axis=0).min(axis=1))


def test_a_recording_with_a_zero_or_a_nan_minimum_is_left_to_numpy() -> None:
    """A sample touching an obstacle exactly (a zero, whose sign numpy's order of reduction
    decides), a NaN point, no obstacles, mismatched shapes: ``None``, and the run's outcome then
    takes numpy's reductions (its metrics are those of the kernel-free path)."""
    sphere = Sphere(np.array([0.0, 0.0, 0.5]), 0.25)
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.25], [0.0, 0.0, 0.125]])  # the second touches the sphere
    body = x[:, None, :] * np.linspace(0.0, 1.0, 5)[None, :, None]
    assert sphere.signed_distance(x)[1] == 0.0
    assert distance_kernel.recording_distances([sphere], x, body, 0.015) is None
    assert distance_kernel.recording_distances([sphere], x + 0.001, body, 0.015) is not None
    bad = body.copy()
    bad[1, 2, 0] = math.nan
    assert distance_kernel.recording_distances([sphere], x + 0.001, bad, 0.015) is None
    bad_x = x + 0.001
    bad_x[2, 1] = math.inf
    assert distance_kernel.recording_distances([sphere], bad_x, body, 0.015) is None
    assert distance_kernel.recording_distances([], x + 0.001, body, 0.015) is None
    assert distance_kernel.recording_distances([sphere], x[:2] + 0.001, body, 0.015) is None

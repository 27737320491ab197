"""Arc / tube clearance kernels (softarm_fmu.world.clearance).

Checked against brute force (1e5 points along the arc with the obstacles' own
signed distances, its best point then refined by scipy's bounded minimiser),
against constructed cases with known answers (ends, interior, touching,
penetrating, straight and near-straight arcs), batch against a scalar loop,
and the arc parametrisation against the FMU's ``body`` output.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import minimize_scalar

from softarm_fmu.world.clearance import (_arc_xyz, arc_clearance, arc_clearances, arc_points, body_points,
                                         local_clearances, local_contacts, min_tube_clearance,
                                         tube_clearances, tube_closest)
from softarm_fmu.errors import ParameterError
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere

N_BRUTE = 100_001

OBSTACLES = {
    "sphere": Sphere([0.10, 0.05, 0.15], 0.03),
    "sphere_low": Sphere([0.0, -0.08, 0.05], 0.02),
    "plate_fig5": Rectangle([0.10, 0.0, 0.20], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.12, 0.40]),
    "plate_tilted": Rectangle([0.02, 0.12, 0.10], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.10, 0.10]),
    "box": Box([-0.05, 0.10, 0.10], [0.05, 0.06, 0.08]),
    "box_high": Box([0.05, -0.05, 0.30], [0.04, 0.04, 0.04]),
}

# (bx, by, kappa, phi, l): straight, near-straight, bent, bent past pi, past 2 pi
CONFIGS = {
    "straight": (0.0, 0.0, 0.0, 0.0, 0.12),
    "straight_off": (0.03, -0.02, 0.0, 1.0, 0.25),
    "near_straight_1e-12": (0.01, 0.02, 1e-12, 0.3, 0.2),
    "near_straight_1e-6": (0.01, 0.02, 1e-6, -2.0, 0.2),
    "bent": (0.0, 0.0, 5.0, 0.4, 0.2),
    "bent_toward_plate": (0.0, 0.0, 8.0, 0.0, 0.25),
    "bent_past_pi": (-0.02, 0.05, 16.0, 2.5, 0.3),
    "full_circle": (0.0, 0.0, 25.0, -0.7, 0.3),
}


def brute_force(cfg: tuple, ob, n: int = N_BRUTE) -> tuple[float, float, float]:
    """Dense minimum (value, s), and the dense minimum refined by scipy (value)."""
    bx, by, k, phi, l = cfg
    s = np.linspace(0.0, l, n)
    d = ob.signed_distance(arc_points(bx, by, k, phi, s))
    j = int(np.argmin(d))
    lo, hi = s[max(j - 1, 0)], s[min(j + 1, n - 1)]
    res = minimize_scalar(lambda t: float(ob.signed_distance(arc_points(bx, by, k, phi, t))),
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
    return float(d[j]), float(s[j]), min(float(res.fun), float(d[j]))


@pytest.mark.parametrize("ob_name", list(OBSTACLES))
@pytest.mark.parametrize("cfg_name", list(CONFIGS))
def test_against_brute_force(cfg_name: str, ob_name: str) -> None:
    cfg, ob = CONFIGS[cfg_name], OBSTACLES[ob_name]
    c = arc_clearance(*cfg, ob)
    d_dense, s_dense, d_ref = brute_force(cfg, ob)
    h = cfg[4] / (N_BRUTE - 1)
    # the kernel is an upper bound attained on the arc ...
    assert c.distance <= d_dense + 1e-12
    # ... and the dense minimum is within h/2 of the true one (1-Lipschitz)
    assert c.distance >= d_dense - 0.5 * h - 1e-15
    # refined brute force: the kernel is never worse, and agrees to 1e-9 (scipy's
    # bounded Brent reaches only a few 1e-10 at a kink such as a plate crossing)
    assert c.distance <= d_ref + 1e-12
    assert_allclose(c.distance, d_ref, rtol=0, atol=1e-9)
    # the stated bound holds and is <= h_kernel / 2
    assert d_ref >= c.distance - c.bound - 1e-12
    assert c.bound <= 0.5 * cfg[4] / 32 + 1e-15
    # consistency of the returned points
    assert 0.0 <= c.s <= cfg[4]
    assert_allclose(c.point, arc_points(*cfg[:4], c.s), rtol=0, atol=1e-15)
    assert_allclose(c.obstacle_point, ob.closest_point(c.point), rtol=0, atol=1e-15)
    assert_allclose(c.distance, ob.signed_distance(c.point), rtol=0, atol=1e-15)


@pytest.mark.parametrize("cfg_name", list(CONFIGS))
def test_sphere_closed_form_s(cfg_name: str) -> None:
    """The sphere's s* is the dense argmin (unique minimiser in these cases)."""
    cfg, ob = CONFIGS[cfg_name], OBSTACLES["sphere"]
    c = arc_clearance(*cfg, ob)
    _, s_dense, _ = brute_force(cfg, ob)
    assert c.bound == 0.0
    assert_allclose(c.s, s_dense, rtol=0, atol=2 * cfg[4] / (N_BRUTE - 1))


@pytest.mark.parametrize("kappa", [0.0, 1e-14, 1e-9, 1e-6])
@pytest.mark.parametrize("case, centre, s_expected", [
    ("beside the middle", (0.05, 0.0, 0.06), 0.06),
    ("above the tip", (0.0, 0.01, 0.30), 0.20),
    ("below the base", (0.02, 0.0, -0.05), 0.0),
])
def test_sphere_straight_and_near_straight(kappa: float, case: str, centre: tuple,
                                           s_expected: float) -> None:
    """Straight arm (0, 0) -> (0, 0, 0.2): end and interior cases, continuous as kappa -> 0."""
    ob = Sphere(centre, 0.01)
    c = arc_clearance(0.0, 0.0, kappa, 0.3, 0.2, ob)
    p = np.array([0.0, 0.0, s_expected])
    d_expected = np.linalg.norm(np.asarray(centre) - p) - 0.01
    # deviation of the near-straight arc from the segment: <= kappa l^2 / 2
    tol = 1e-15 + kappa * 0.2 ** 2
    assert_allclose(c.s, s_expected, rtol=0, atol=tol + 1e-15)
    assert_allclose(c.distance, d_expected, rtol=0, atol=tol)
    assert_allclose(c.point, p, rtol=0, atol=tol)


@pytest.mark.parametrize("s0", [0.0, 0.07, 0.2])
def test_sphere_bent_end_and_interior(s0: float) -> None:
    """Sphere centred on the circle's normal through p(s0), outside the circle: s* = s0."""
    bx, by, k, phi, l = 0.01, -0.02, 6.0, 0.8, 0.2
    p = arc_points(bx, by, k, phi, s0)
    centre_of_circle = np.array([bx + math.cos(phi) / k, by + math.sin(phi) / k, 0.0])
    out = (p - centre_of_circle) / np.linalg.norm(p - centre_of_circle)
    ob = Sphere(p + 0.05 * out, 0.02)
    c = arc_clearance(bx, by, k, phi, l, ob)
    assert_allclose(c.s, s0, rtol=0, atol=1e-12)
    assert_allclose(c.distance, 0.03, rtol=0, atol=1e-14)
    assert_allclose(c.vector, 0.03 * out, rtol=0, atol=1e-14)


@pytest.mark.parametrize("kappa", [0.0, 1e-8, 4.0])
def test_touching_and_penetrating(kappa: float) -> None:
    bx, by, phi, l = 0.0, 0.0, 0.0, 0.2
    s0 = 0.1
    p0 = arc_points(bx, by, kappa, phi, s0)
    # sphere centred on the arc: penetration = radius, at s0
    c = arc_clearance(bx, by, kappa, phi, l, Sphere(p0, 0.01))
    assert_allclose([c.distance, c.s], [-0.01, s0], rtol=0, atol=1e-14)
    # horizontal plate through p0 (the arc crosses it): distance 0 at s0
    plate = Rectangle(p0, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.2, 0.2])
    c = arc_clearance(bx, by, kappa, phi, l, plate)
    assert_allclose(c.distance, 0.0, rtol=0, atol=1e-10)
    assert_allclose(c.s, s0, rtol=0, atol=2e-10)
    # box around p0: deepest point is p0 when the arc crosses the box's centre
    box = Box(p0, [0.04, 0.04, 0.04])
    c = arc_clearance(bx, by, kappa, phi, l, box)
    d_ref = brute_force((bx, by, kappa, phi, l), box)[2]
    assert c.distance < -0.019
    assert c.distance <= d_ref + 1e-12
    assert_allclose(c.distance, d_ref, rtol=0, atol=1e-9)
    # plate tangent to the straight arm's tip from above: touches at s = l
    top = arc_points(bx, by, kappa, phi, l)
    c = arc_clearance(bx, by, kappa, phi, l, Sphere(top + [0.0, 0.0, 0.01], 0.01))
    assert_allclose([c.distance, c.s], [0.0, l], rtol=0, atol=1e-14)


def _recording(T: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    k = rng.uniform(0.0, 16.0, T)
    k[:5] = [0.0, 0.0, 1e-12, 1e-7, 1e-3]
    return (rng.uniform(-0.1, 0.1, T), rng.uniform(-0.1, 0.1, T), k,
            rng.uniform(-math.pi, math.pi, T), rng.uniform(0.08, 0.3, T))


def test_batch_equals_scalar_loop() -> None:
    cfg = _recording(60, 3)
    obs = list(OBSTACLES.values())
    c = arc_clearances(*cfg, obs)
    assert c.distance.shape == (60, len(obs)) and c.point.shape == (60, len(obs), 3)
    for i in range(60):
        for m, ob in enumerate(obs):
            ci = arc_clearance(*(a[i] for a in cfg), ob)
            assert_allclose(c.distance[i, m], ci.distance, rtol=0, atol=1e-12)
            assert_allclose(c.s[i, m], ci.s, rtol=0, atol=1e-12)
            assert_allclose(c.point[i, m], ci.point, rtol=0, atol=1e-12)
            assert_allclose(c.obstacle_point[i, m], ci.obstacle_point, rtol=0, atol=1e-12)


def test_batch_random_against_brute_force() -> None:
    cfg = _recording(25, 11)
    obs = list(OBSTACLES.values())
    c = arc_clearances(*cfg, obs)
    for i in range(25):
        for m, ob in enumerate(obs):
            d_ref = brute_force(tuple(a[i] for a in cfg), ob, n=20_001)[2]
            assert c.distance[i, m] <= d_ref + 1e-12
            assert_allclose(c.distance[i, m], d_ref, rtol=0, atol=1e-9)


def test_tube_and_minimum() -> None:
    cfg = _recording(40, 5)
    obs = list(OBSTACLES.values())
    arc = arc_clearances(*cfg, obs)
    tube = tube_clearances(*cfg, obs, 0.015)
    assert_allclose(tube.distance, arc.distance - 0.015, rtol=0, atol=1e-15)
    assert_allclose(tube.s, arc.s, rtol=0, atol=0)
    d, idx = min_tube_clearance(*cfg, obs, 0.015)
    assert_allclose(d, tube.distance.min(axis=1), rtol=0, atol=0)
    assert np.array_equal(idx, tube.distance.argmin(axis=1))


@pytest.mark.parametrize("kernel", ["numpy", "c"])
@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("kinds", ["all", "sampled", "one_box", "duplicate"])
def test_closest_is_the_minimum_of_the_full_computation(seed: int, kinds: str, kernel: str) -> None:
    """tube_closest refines only where the minimum can be: the same value, sample, obstacle
    and s as argmin over every sample of tube_clearances (bit for bit; duplicates: the first),
    with numpy and with the compiled kernel."""
    cfg = _recording(80, 100 + seed)
    obs = {"all": list(OBSTACLES.values()),
           "sampled": [OBSTACLES[k] for k in ("plate_fig5", "plate_tilted", "box", "box_high")],
           "one_box": [OBSTACLES["box"]],
           "duplicate": [OBSTACLES["plate_tilted"], OBSTACLES["box"], OBSTACLES["plate_tilted"]]}[kinds]
    r = 0.015
    full = tube_clearances(*cfg, obs, r)
    k, m = np.unravel_index(int(np.argmin(full.distance)), full.distance.shape)
    assert tube_closest(*cfg, obs, r, kernel=kernel) == (float(full.distance[k, m]), int(k), int(m), float(full.s[k, m]))
    # and far from every obstacle (no sampled lower bound below 0)
    far = [Rectangle([0.5, 0.0, 0.2], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.1, 0.1])]
    for n in (33, 20):
        part = tube_clearances(*cfg, far, r, n_samples=n)
        k, m = np.unravel_index(int(np.argmin(part.distance)), part.distance.shape)
        assert part.distance[k, m] > 0.1
        assert tube_closest(*cfg, far, r, n_samples=n, kernel=kernel) == (float(part.distance[k, m]), int(k), int(m),
                                                           float(part.s[k, m]))
    for n in (9, 20, 65):  # with a coarse pass of 3, none, 17 samples
        part = tube_clearances(*cfg, obs, r, n_samples=n)
        k, m = np.unravel_index(int(np.argmin(part.distance)), part.distance.shape)
        assert tube_closest(*cfg, obs, r, n_samples=n, kernel=kernel) == (float(part.distance[k, m]), int(k), int(m),
                                                           float(part.s[k, m]))


def test_closest_refuses_no_obstacle_and_bad_radius() -> None:
    cfg = _recording(5, 1)
    with pytest.raises(ParameterError, match="at least one obstacle"):
        tube_closest(*cfg, [], 0.015)
    with pytest.raises(ParameterError, match="r must be a number >= 0, got -1"):
        tube_closest(*cfg, [OBSTACLES["box"]], -1.0)


@pytest.mark.parametrize("r_l", [0.005, 0.04, 0.2])
def test_local_query(r_l: float) -> None:
    cfg = _recording(80, 9)
    obs = list(OBSTACLES.values())
    full = arc_clearances(*cfg, obs)
    loc, ok = local_clearances(*cfg, obs, r_l)
    assert np.array_equal(ok, full.distance < r_l)
    assert np.all(np.isnan(loc.distance[~ok])) and np.all(np.isnan(loc.point[~ok]))
    assert_allclose(loc.distance[ok], full.distance[ok], rtol=0, atol=1e-12)
    assert_allclose(loc.obstacle_point[ok], full.obstacle_point[ok], rtol=0, atol=1e-12)
    i = int(np.argmax(ok.sum(axis=1)))
    contacts = local_contacts(*(float(a[i]) for a in cfg), obs, r_l)
    assert [k.index for k in contacts] == sorted(np.flatnonzero(ok[i]),
                                                 key=lambda m: full.distance[i, m])


# -- the FMU's body ----------------------------------------------------------

@pytest.fixture(scope="module")
def fmu_sweep() -> dict[str, np.ndarray]:
    import softarm_fmu
    from fmu_harness import ideal_cs, near_straight_configurations, open_fmu, random_configurations
    from fmu_harness import straight_configurations, sweep_cs

    path = softarm_fmu.build_fmu(2)
    qs = np.concatenate([random_configurations(6, 1), straight_configurations(5, 2),
                         near_straight_configurations(6, 3)])
    inst = ideal_cs(open_fmu(path))
    try:
        return sweep_cs(inst, qs)
    finally:
        inst.free()


def test_arc_points_match_fmu_body(fmu_sweep: dict[str, np.ndarray]) -> None:
    q = fmu_sweep["q"]
    body = body_points(q[:, 0], q[:, 1], fmu_sweep["kappa"], fmu_sweep["phi"],
                       fmu_sweep["length"])
    assert body.shape == fmu_sweep["body"].shape == (len(q), 11, 3)
    assert_allclose(body, fmu_sweep["body"], rtol=0, atol=1e-12)
    # the tip, and single s values, through arc_points
    l = fmu_sweep["length"]
    tip = arc_points(q[:, 0], q[:, 1], fmu_sweep["kappa"], fmu_sweep["phi"], l)
    assert_allclose(tip, fmu_sweep["x_tip"], rtol=0, atol=1e-12)


def _random_configs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    return (rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.0, 12.0, n) * (rng.uniform(size=n) > 0.1),
            rng.uniform(-math.pi, math.pi, n), rng.uniform(0.05, 0.4, n))


@pytest.mark.parametrize("ob_name", ["plate_fig5", "plate_tilted", "box", "box_high"])
def test_gradient_kernel_is_the_derivative_of_the_distance(ob_name: str) -> None:
    """grad sd of the end-point proof against central differences of the obstacle's own signed distance."""
    from softarm_fmu.world.clearance import _grad_kernel

    ob = OBSTACLES[ob_name]
    rng = np.random.default_rng(4)
    p = ob.center + rng.uniform(-0.3, 0.3, (400, 3))
    p = p[np.asarray(ob.signed_distance(p)) > 1e-3]
    g = np.stack(_grad_kernel(ob)(p[:, 0], p[:, 1], p[:, 2]), axis=-1)
    eps = 1e-7
    fd = np.stack([(ob.signed_distance(p + eps * e) - ob.signed_distance(p - eps * e)) / (2 * eps)
                   for e in np.eye(3)], axis=-1)
    assert_allclose(g, fd, rtol=0, atol=1e-6)
    assert_allclose(np.linalg.norm(g, axis=1), 1.0, rtol=0, atol=1e-12)
    # on the surface / inside: no gradient, so no proof
    inside = np.asarray(ob.center, dtype=float)[None, :]
    assert np.isnan(_grad_kernel(ob)(inside[:, 0], inside[:, 1], inside[:, 2])[0]).all()


@pytest.mark.parametrize("ob_name", ["plate_fig5", "plate_tilted", "box", "box_high"])
def test_end_point_proof_is_sound(ob_name: str) -> None:
    """Every end bracket the tangent-plane proof accepts has no point below its end (dense sampling of the
    bracket with the obstacle's own signed distance, to rounding); and it accepts many."""
    from softarm_fmu.world.clearance import _end_is_minimum, _grad_kernel

    ob = OBSTACLES[ob_name]
    rng = np.random.default_rng(9)
    bx, by, k, phi, l = _random_configs(rng, 3000)
    h = l / 32
    accepted = 0
    for at_start in (True, False):
        s = np.zeros_like(l) if at_start else l
        ok = _end_is_minimum(_grad_kernel(ob), bx, by, k, np.cos(phi), np.sin(phi), s, h,
                             np.full(l.shape, at_start))
        idx = np.flatnonzero(ok)
        accepted += idx.size
        t = np.linspace(0.0, 1.0, 2001)
        for i in idx[:300]:
            ss = (t * h[i]) if at_start else (l[i] - t * h[i])
            d = ob.signed_distance(arc_points(bx[i], by[i], k[i], phi[i], ss))
            assert np.min(d) >= d[0] - 1e-15, (i, at_start, float(d[0] - np.min(d)))
    assert accepted > 200  # of 6000 (random arcs; in the bench most end brackets are proven)


def test_obstacle_clearances_are_clearances_per_obstacle() -> None:
    """The per-obstacle distances the bench and the metrics share: their minimum over the obstacles is
    clearances() with min_signed_distance, bit for bit."""
    from types import SimpleNamespace

    from softarm_fmu.evaluation.metrics import clearances, obstacle_clearances
    from softarm_fmu.world.obstacles import min_signed_distance

    rng = np.random.default_rng(2)
    x = rng.uniform(-0.2, 0.3, (300, 3))
    body = rng.uniform(-0.2, 0.3, (300, 11, 3))
    rec = SimpleNamespace(x_tip=x, body=body)
    obs = list(OBSTACLES.values())
    d_tip, d_body = obstacle_clearances(rec, obs, 0.015)
    ref_tip, ref_body = clearances(rec, lambda p: min_signed_distance(obs, p), 0.015)
    assert d_tip.shape == (len(obs), 300) and d_body.shape == (len(obs), 300, 11)
    np.testing.assert_array_equal(np.min(d_tip, axis=0), ref_tip)
    np.testing.assert_array_equal(np.min(d_body, axis=0), ref_body)


def test_pruned_search_keeps_the_smallest_result_bit_for_bit() -> None:
    """_refine_triples(prune=True): the smallest result and its arc length are those of the full search;
    the triples it stopped are inf, and only ones whose full result is larger."""
    from softarm_fmu.world.clearance import _refine_triples, _sd_kernel

    rng = np.random.default_rng(12)
    n_stopped = 0
    for ob_name in ("plate_fig5", "plate_tilted", "box", "box_high"):
        f = _sd_kernel(OBSTACLES[ob_name])
        n = 300
        bx, by, k, phi, l = _random_configs(rng, n)
        cphi, sphi = np.cos(phi), np.sin(phi)
        h = l / 32
        j = rng.integers(1, 31, n).astype(float)
        a, x, b = (j - 1) * h, j * h, (j + 1) * h
        pts = [f(*_arc_xyz(bx, by, k, cphi, sphi, s)) for s in (a, x, b)]
        # keep the bracketing triples only (f(x) <= f(a), f(b))
        ok = (pts[1] <= pts[0]) & (pts[1] <= pts[2])
        args = [v[ok] for v in (bx, by, k, cphi, sphi, a, x, b, pts[0], pts[1], pts[2])]
        xs, fs = _refine_triples(f, *args, 1e-10)
        xp, fp = _refine_triples(f, *args, 1e-10, prune=True)
        i = int(np.argmin(fs))
        assert int(np.argmin(fp)) == i and fp[i] == fs[i] and xp[i] == xs[i], ob_name
        stopped = ~np.isfinite(fp)
        np.testing.assert_array_equal(fp[~stopped], fs[~stopped])
        assert np.all(fs[stopped] > fs[i])
        n_stopped += int(np.count_nonzero(stopped))
    assert n_stopped > 20  # 73 of about 4 x 150 triples here

"""The compiled kernel of the tube's closest approach (softarm_fmu.world.tube_kernel).

Its answer is checked against numpy's ``tube_closest`` (which ``tests/test_clearance.py`` checks
against the full computation and brute force) on smooth recordings like the bench's and on
random configurations, with spheres, plates and boxes, collisions, straight arcs and every
sampling option: bit for bit where numpy's ``sin``/``cos``/``arctan2`` are the C library's (they are on
the project's machines; elsewhere to 1e-12).  Also: a machine without a compiler falls back to
numpy with the reason stated, and bad options are refused by name.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from softarm_fmu.errors import BuildError, ParameterError
from softarm_fmu import kernel_build
from softarm_fmu.world import tube_kernel
from softarm_fmu.world.clearance import tube_closest
from softarm_fmu.world.obstacles import Box, Obstacle, Rectangle, Sphere
from test_clearance import _recording as _scattered  # random configurations, straight ones first


def _trig_is_libm() -> bool:
    x = np.random.default_rng(0).uniform(-4.0, 4.0, 20_000)
    y = np.random.default_rng(1).uniform(-4.0, 4.0, 20_000)
    return bool(np.array_equal(np.sin(x), [math.sin(v) for v in x])
                and np.array_equal(np.cos(x), [math.cos(v) for v in x])
                and np.array_equal(np.arctan2(y, x), [math.atan2(a, b) for a, b in zip(y, x)]))


SAME_TRIG = _trig_is_libm()


def _same(a: tuple, b: tuple) -> None:
    if SAME_TRIG:
        assert a == b
    else:  # another numpy build: the values to rounding, the closest point where it is well defined
        assert a[0] == pytest.approx(b[0], abs=1e-12)


def _smooth(T: int, seed: int) -> tuple[np.ndarray, ...]:
    """A recording-like path of configurations: slow drifts of base, curvature, plane and length."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)

    def drift(lo: float, hi: float) -> np.ndarray:
        a, b, w = rng.uniform(lo, hi), rng.uniform(lo, hi), rng.uniform(1.0, 6.0)
        return a + (b - a) * t + 0.1 * (hi - lo) * np.sin(w * t + rng.uniform(0, 6.3))

    kappa = np.abs(drift(0.0, 9.0))
    kappa[: T // 10] = 0.0  # starts straight, as the bench's runs do
    return drift(-0.1, 0.1), drift(-0.1, 0.1), kappa, drift(-math.pi, math.pi), np.abs(drift(0.15, 0.35))


def random_plate(rng: np.random.Generator, c: np.ndarray, lo: float, hi: float) -> Rectangle:
    """A plate at ``c`` in a random orientation, its sides uniform in [lo, hi]."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    v = np.cross(u, rng.normal(size=3))
    v /= np.linalg.norm(v)
    return Rectangle(c, u, v, rng.uniform(lo, hi, 2))


def _obstacles(seed: int, spheres: bool) -> list[Obstacle]:
    """Plates and boxes (some crossing the arm's reach, so collisions occur), spheres if asked."""
    rng = np.random.default_rng(1000 + seed)
    obs: list[Obstacle] = []
    for _ in range(int(rng.integers(1, 5))):
        c = rng.uniform([-0.15, -0.15, 0.02], [0.15, 0.15, 0.3])
        kind = rng.integers(0, 3 if spheres else 2)
        if kind == 0:
            obs.append(random_plate(rng, c, 0.02, 0.3))
        elif kind == 1:
            obs.append(Box(c, rng.uniform(0.01, 0.12, 3)))
        else:
            obs.append(Sphere(c, float(rng.uniform(0.01, 0.06))))
    return obs


@pytest.fixture(scope="module", autouse=True)
def _kernel_loaded() -> None:
    if tube_kernel.library() is None:  # the CI machine has a compiler: this is a failure, not a skip
        pytest.fail(f"the tube kernel did not load: {tube_kernel.status()}")


@pytest.mark.parametrize("spheres", [False, True])
@pytest.mark.parametrize("path", ["smooth", "scattered"])
@pytest.mark.parametrize("seed", range(15))
def test_kernel_gives_numpys_closest_approach(seed: int, path: str, spheres: bool) -> None:
    cfg = (_smooth if path == "smooth" else _scattered)(300, seed)
    obs = _obstacles(seed, spheres)
    for r in (0.0, 0.015):
        got = tube_closest(*cfg, obs, r, kernel="c")
        _same(got, tube_closest(*cfg, obs, r, kernel="numpy"))
    assert tube_closest(*cfg, obs, 0.015) == tube_closest(*cfg, obs, 0.015, kernel="c")  # auto: the kernel


@pytest.mark.parametrize("n_samples, n_brackets", [(33, 1), (33, 3), (20, 2), (9, 2), (65, 2), (2, 1), (3, 2)])
def test_kernel_with_every_sampling_option(n_samples: int, n_brackets: int) -> None:
    """Coarse passes of 9, 3, none and 17 samples; one to three brackets; the smallest grids."""
    for seed in range(6):
        cfg = _smooth(120, 50 + seed)
        obs = _obstacles(50 + seed, True)
        opts = {"n_samples": n_samples, "n_brackets": n_brackets}
        _same(tube_closest(*cfg, obs, 0.015, kernel="c", **opts),
              tube_closest(*cfg, obs, 0.015, kernel="numpy", **opts))


@pytest.mark.parametrize("offset, scale", [(100.0, 1.0), (0.0, 20.0), (-3e3, 5.0)])
def test_kernel_far_from_the_origin_and_on_long_arcs(offset: float, scale: float) -> None:
    """The coarse pass's points (a rotation recurrence, not a sine per point) are off by rounding
    that grows with the coordinates; its slack grows with them, so the answer is still numpy's."""
    for seed in range(4):
        bx, by, kappa, phi, l = _smooth(150, 70 + seed)
        cfg = (bx * scale + offset, by * scale - offset, kappa / scale, phi, l * scale)
        obs = []
        for ob in _obstacles(70 + seed, True):
            c = ob.center * scale + np.array([offset, -offset, 0.0])
            if isinstance(ob, Rectangle):
                obs.append(Rectangle(c, ob.u, ob.v, ob.size * scale))
            elif isinstance(ob, Box):
                obs.append(Box(c, ob.size * scale))
            else:
                obs.append(Sphere(c, ob.radius * scale))
        _same(tube_closest(*cfg, obs, 0.015 * scale, kernel="c"), tube_closest(*cfg, obs, 0.015 * scale, kernel="numpy"))


def test_kernel_on_a_collision_and_a_tie() -> None:
    """A plate crossed by the arm (distance 0 at many samples: the first one wins) and the same
    plate twice (the first obstacle wins)."""
    cfg = _smooth(200, 7)
    bx, by = float(np.mean(cfg[0])), float(np.mean(cfg[1]))
    plate = Rectangle([bx, by, 0.1], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5])  # horizontal, at 10 cm
    for obs in ([plate], [Box([2.0, 2.0, 0.1], [0.1, 0.1, 0.1]), plate, plate]):
        got = tube_closest(*cfg, obs, 0.015, kernel="c")
        _same(got, tube_closest(*cfg, obs, 0.015, kernel="numpy"))
        assert got[0] < 0.0 and got[2] == len(obs) - (2 if len(obs) > 1 else 1)


def test_without_a_compiler_numpy_computes_and_says_why(no_compiler) -> None:
    cfg = _smooth(80, 3)
    obs = _obstacles(3, True)
    want = tube_closest(*cfg, obs, 0.015, kernel="numpy")
    assert tube_kernel.library() is None
    assert "no C compiler found" in tube_kernel.status() and "no-such-cc" in tube_kernel.status()
    assert tube_closest(*cfg, obs, 0.015) == want  # auto: numpy, same answer
    with pytest.raises(BuildError, match="tube kernel is not available: BuildError: no C compiler"):
        tube_closest(*cfg, obs, 0.015, kernel="c")
    assert not (no_compiler / "kernels").exists() or not any((no_compiler / "kernels").iterdir())


def test_the_library_is_built_once_per_source(tmp_path) -> None:
    (tmp_path / "tube_closest-0123456789abcdef.so").write_bytes(b"a build of another source")
    first = kernel_build.build(tube_kernel.NAME, out_dir=tmp_path)
    stamp = first.stat().st_mtime_ns
    assert kernel_build.build(tube_kernel.NAME, out_dir=tmp_path) == first
    assert first.stat().st_mtime_ns == stamp
    assert [p.name for p in tmp_path.iterdir()] == [first.name]  # no temporary file, no older build left


def test_a_kernel_lacking_a_symbol_is_not_loaded_and_says_which(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("SOFTARM_BUILD_DIR", str(tmp_path))
    lib, why = kernel_build.load(tube_kernel.NAME, ("softarm_tube_closest", "softarm_no_such_function"))
    assert lib is None and why.startswith("AttributeError: ") and "softarm_no_such_function" in why
    lib, why = kernel_build.load(tube_kernel.NAME, ("softarm_tube_closest",))
    assert lib is not None and why == f"loaded {next(tmp_path.glob('kernels/tube_closest-*.so'))}"


def test_bad_kernel_options_are_refused() -> None:
    cfg = _smooth(10, 1)

    class Ball(Obstacle):  # an obstacle the kernel does not know
        def __init__(self) -> None:
            self.center = np.zeros(3)

        def signed_distance(self, points):
            return np.linalg.norm(np.asarray(points, dtype=float), axis=-1) - 0.02

    with pytest.raises(ParameterError, match="kernel must be 'auto', 'c' or 'numpy', got 'fortran'"):
        tube_closest(*cfg, [Box([0, 0, 0.1], [0.1, 0.1, 0.1])], 0.015, kernel="fortran")
    with pytest.raises(ParameterError, match="kernel='c' computes spheres, rectangles and boxes, not Ball"):
        tube_closest(*cfg, [Ball()], 0.015, kernel="c")
    with pytest.raises(TypeError, match="rectangles and boxes, not Sphere"):
        tube_kernel.obstacle_parameters([Sphere([0, 0, 0], 0.1)])


@pytest.mark.parametrize("path", ["smooth", "scattered"])
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("n", [9, 33])
def test_the_kernels_lower_bounds_are_sound_and_tighter_than_lipschitz(seed: int, path: str, n: int) -> None:
    """What the kernel excludes configurations with: never above the arc's true distance (its minimum
    over 4001 points of the arc, numpy's, and the refined one), never below the 1-Lipschitz bound of
    the same n samples, and on the smooth recordings clearly above it where the arm is outside (the
    convexity bound is what makes the fine pre-check exclude most configurations)."""
    from softarm_fmu.world.clearance import _arc_xyz, arc_clearances

    cfg = (_smooth if path == "smooth" else _scattered)(300, seed)
    bx, by, kappa, phi, l = (np.asarray(a, dtype=float) for a in cfg)
    obs = [ob for ob in _obstacles(seed, spheres=False)]
    s_dense = l[:, None] * np.linspace(0.0, 1.0, 4001)[None, :]
    s_n = l[:, None] * np.linspace(0.0, 1.0, n)[None, :]
    args = (bx[:, None], by[:, None], kappa[:, None], np.cos(phi)[:, None], np.sin(phi)[:, None])
    gains = []
    for ob in obs:
        lb = tube_kernel.lower_bounds(bx, by, kappa, phi, l, ob, n)
        dense = ob.signed_distance(np.stack(_arc_xyz(*args, s_dense), axis=-1)).min(axis=1)
        refined = arc_clearances(bx, by, kappa, phi, l, [ob]).distance[:, 0]
        assert np.all(lb <= np.minimum(dense, refined) + 1e-12), (lb - np.minimum(dense, refined)).max()
        f = ob.signed_distance(np.stack(_arc_xyz(*args, s_n), axis=-1))
        lip = (0.5 * (f[:, :-1] + f[:, 1:] - (l / (n - 1))[:, None])).min(axis=1)
        assert np.all(lb >= lip - 1e-12)
        outside = f.min(axis=1) > 0.0
        gains.append((lb - lip)[outside])
    if path == "smooth" and n == 33:
        g = np.concatenate(gains)
        assert g.size and np.median(g) > 1e-3  # a millimetre or more tighter in the typical case


def _arc_points(c: tuple, n: int) -> np.ndarray:
    """n points of the arc of configuration c = (bx, by, kappa, phi, l), written out independently:
    p(s) = base + (1 - cos ks) / k (cos phi, sin phi, 0) + (0, 0, sin ks / k), straight for k = 0."""
    bx, by, k, phi, l = c
    s = np.linspace(0.0, l, n)
    if k == 0.0:
        rho, z = np.zeros(n), s
    else:
        rho, z = (1.0 - np.cos(k * s)) / k, np.sin(k * s) / k
    return np.column_stack([bx + rho * math.cos(phi), by + rho * math.sin(phi), z])


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 1.0])
def test_the_drift_bound_holds_between_any_two_arcs(scale: float) -> None:
    """Every point of b's arc is within drift(a, b) of a's arc (a's arc sampled densely: within the
    bound plus half its sample spacing), for small steps like a recording's and for large jumps;
    and the bound is not vacuous for the small steps."""
    rng = np.random.default_rng(int(1 / scale))
    for _ in range(150):
        a = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), abs(rng.normal(0.0, 5.0)) * (rng.random() < 0.8),
             rng.uniform(-math.pi, math.pi), rng.uniform(0.06, 0.32))
        step = rng.normal(0.0, scale, 5) * np.array([0.1, 0.1, 10.0, 1.0, 0.1])
        b = (a[0] + step[0], a[1] + step[1], max(0.0, a[2] + step[2]), a[3] + step[3], max(0.01, a[4] + step[4]))
        d = tube_kernel.drift(a, b)
        pa, pb = _arc_points(a, 20_001), _arc_points(b, 401)
        h = a[4] / 20_000
        gap = float(np.max(cKDTree(pa).query(pb)[0]))  # the farthest point of b from a's points
        assert gap <= d + 0.5 * h + 1e-12, (a, b, gap, d)
        if scale == 1e-4:
            assert d < 0.01  # a recording's step: a bound of millimetres, not of the arm's length


@pytest.mark.parametrize("seed", range(6))
def test_any_hint_gives_the_same_closest_approach(seed: int) -> None:
    cfg = _smooth(300, seed)
    obs = _obstacles(seed, True)
    want = tube_closest(*cfg, obs, 0.015, kernel="numpy")
    for hint in (None, -1, 0, want[1], 299, 10_000):
        assert tube_closest(*cfg, obs, 0.015, kernel="c", hint=hint) == want, hint


def _recorded(T: int, seed: int, K: int = 11) -> tuple[np.ndarray, ...]:
    """A recording's arrays: q (T, 6) holding the base, kappa, length and the backbone (T, K, 3)
    on the arc, whose bending plane is that of the configurations."""
    from softarm_fmu.world.clearance import arc_points

    bx, by, kappa, phi, l = _smooth(T, seed)
    q = np.random.default_rng(seed).uniform(-1.0, 1.0, (T, 6))
    q[:, 0], q[:, 1] = bx, by
    s = l[:, None] * np.linspace(0.0, 1.0, K)[None, :]
    body = arc_points(bx[:, None], by[:, None], kappa[:, None], phi[:, None], s)
    return q, kappa, l, phi, np.ascontiguousarray(body)


def _recording_closest(q, kappa, l, phi, body, obs, r, hint=None):
    from softarm_fmu.world import clearance

    return tube_kernel.recording(q, kappa, l, phi, body, obs, r, hint, 33, clearance._coarse_samples(33), 2, 1e-10,
                                 clearance._CLOSEST_MARGIN)


@pytest.mark.parametrize("only_spheres", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_a_recording_in_one_call_is_numpys_closest_approach(seed: int, only_spheres: bool) -> None:
    """The configurations taken from the recording's arrays (the bending plane from the backbone, as
    metrics.recorded_phi takes it, or the recorded one), the spheres in closed form, the rest searched:
    numpy's tube_closest of the same configurations, with any hint."""
    q, kappa, l, phi, body = _recorded(250, 200 + seed)
    obs = [ob for ob in _obstacles(200 + seed, True) if isinstance(ob, Sphere) or not only_spheres]
    if not obs:
        obs = [Sphere([0.05, -0.02, 0.2], 0.03)]
    if not only_spheres:
        obs.append(Sphere([0.0, 0.0, 0.15], 0.02))  # the spheres' bound and the search's results together
    from_body = np.arctan2(body[:, -1, 1] - body[:, 0, 1], body[:, -1, 0] - body[:, 0, 0])
    for r in (0.0, 0.015):
        want = tube_closest(q[:, 0], q[:, 1], kappa, from_body, l, obs, r, kernel="numpy")
        for hint in (None, 0, want[1]):
            _same(_recording_closest(q, kappa, l, None, body, obs, r, hint), want)
        _same(_recording_closest(q, kappa, l, phi, None, obs, r),
              tube_closest(q[:, 0], q[:, 1], kappa, phi, l, obs, r, kernel="numpy"))


def test_a_recording_the_search_refuses_is_left_to_it() -> None:
    """A NaN, a negative curvature or length, another obstacle class, mismatched shapes: ``None``, so
    that tube_closest computes or names the value; the run's metrics then say what was wrong."""
    from softarm_fmu.evaluation.metrics import tube_contact
    from softarm_fmu.sim.cosim import Recording

    q, kappa, l, phi, body = _recorded(60, 3)
    obs = _obstacles(3, True)
    assert _recording_closest(q, kappa, l, phi, None, obs, 0.01) is not None
    for name, at in (("kappa", 7), ("l", 7), ("q", (7, 0)), ("q", (7, 1)), ("body", (7, -1, 1))):
        arrays = {"q": q.copy(), "kappa": kappa.copy(), "l": l.copy(), "body": body.copy()}
        arrays[name][at] = math.nan  # the base, the curvature, the length, the backbone's end (its plane)
        assert _recording_closest(arrays["q"], arrays["kappa"], arrays["l"], None, arrays["body"], obs, 0.01) is None
    assert _recording_closest(q, -kappa, l, phi, None, obs, 0.01) is None
    assert _recording_closest(q, kappa, -l, phi, None, obs, 0.01) is None
    assert _recording_closest(q, kappa[:-1], l, phi, None, obs, 0.01) is None

    class Odd(Sphere):
        pass

    odd = [Odd([0.0, 0.0, 0.1], 0.02), *obs]  # a subclass: computed as its class, as tube_closest does
    _same(_recording_closest(q, kappa, l, phi, None, odd, 0.01),
          tube_closest(q[:, 0], q[:, 1], kappa, phi, l, odd, 0.01, kernel="numpy"))
    assert _recording_closest(q, kappa, l, phi, None, [object(), *obs], 0.01) is None
    bad = kappa.copy()
    bad[5] = -1.0
    n = len(kappa)
    rec = Recording(np.arange(n) * 0.01, {"q": q, "kappa": bad, "length": l, "body": body,
                                          "x_tip": body[:, -1, :].copy()}, n)
    with pytest.raises(ParameterError, match="kappa must be >= 0"):
        tube_contact(rec, obs, 0.01, 0.01)


def test_an_arrays_address_is_its_data_pointer_writable_or_not() -> None:
    """kernel_build.address: the pointer ndarray.ctypes.data gives, for writable, read-only, empty
    and sliced arrays (a view's own start, strided or not), so every kernel reads the numbers it is given."""
    a = np.arange(12.0).reshape(4, 3)
    ro = a.copy()
    ro.flags.writeable = False
    for arr in (a, a[1:], a[:, 1], ro, np.empty(0), np.zeros(3, dtype=np.int32)):
        assert kernel_build.address(arr) == arr.ctypes.data


def test_the_runs_tube_search_has_tube_closests_options() -> None:
    """metrics.tube_contact searches with tube_closest's default options, in the kernel and without."""
    import inspect

    from softarm_fmu.evaluation.metrics import TUBE_SEARCH

    defaults = {k: p.default for k, p in inspect.signature(tube_closest).parameters.items() if k in TUBE_SEARCH}
    assert defaults == TUBE_SEARCH

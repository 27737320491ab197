"""The compiled per-sample metrics of a recording (softarm_fmu.evaluation.metrics_kernel).

``compute_metrics`` must give the same metrics, bit for bit, with the kernel and with numpy,
on random recordings made to hit every rule (stalls far from and near the goal, several goals,
set-points not sent, out of range and on a limit, 1 to 5 samples) and on the bench's own runs;
and the kernel's parts must be the public numpy functions' (stall_intervals, saturation_time,
jerk_integral, path_length).  A non-finite sample, or a machine without a compiler, leaves the
metrics to numpy.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from softarm_fmu.evaluation import metrics as M
from softarm_fmu.evaluation import metrics_kernel

Q_MIN = np.array([-1.0, -1.0, 0.0, 0.0, 0.0, 1e5])
Q_MAX = np.array([1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5])


@pytest.fixture(scope="module", autouse=True)
def _kernel_loaded() -> None:
    if metrics_kernel.library() is None:  # the CI machine has a compiler: this is a failure, not a skip
        pytest.fail(f"the metrics kernel did not load: {metrics_kernel.status()}")


def _recording(seed: int, n: int) -> SimpleNamespace:
    """A tip that moves, pauses (stalls) and wanders; actuators in, out of and on their ranges."""
    rng = np.random.default_rng(seed)
    v = rng.normal(0.0, 0.004, (n, 3))
    v[rng.random(n) < 0.3] = 0.0  # stops: slower than 1 mm/s
    if n > 20:
        v[n // 3: n // 3 + int(rng.integers(5, 150))] *= 1e-3  # a long, slow stretch
    x = np.array([0.0, 0.0, 0.12]) + np.cumsum(v, axis=0)
    q = rng.uniform(Q_MIN - 0.1 * (Q_MAX - Q_MIN), Q_MAX + 0.1 * (Q_MAX - Q_MIN), (n, 6))
    on = rng.random((n, 6)) < 0.1
    q[on] = np.where(rng.random(np.count_nonzero(on)) < 0.5, Q_MIN[np.nonzero(on)[1]], Q_MAX[np.nonzero(on)[1]])
    q[rng.random((n, 6)) < 0.05] += 1e-13  # within the tolerance of a limit, or not
    q_cmd = q + rng.normal(0.0, 0.05, (n, 6)) * (Q_MAX - Q_MIN)
    q_cmd[rng.random(n) < 0.1] = np.nan  # not sent
    if n > 2:
        q_cmd[1, 2] = np.nan  # one entry missing: the row was not sent
    G = int(rng.integers(1, 4))
    gi = np.sort(rng.integers(0, G + 1, n))  # goals in order, all done at the end for some
    if seed % 5 == 0:
        gi[:] = 0
    return SimpleNamespace(x_tip=x, q=q, q_cmd=q_cmd, length=rng.uniform(0.06, 0.3, n),
                           kappa=np.abs(rng.normal(0.0, 4.0, n)), goal_index=gi,
                           goals=x[rng.integers(0, n, G)] + rng.normal(0.0, 0.01, (G, 3)), n=n,
                           body=np.repeat(x[:, None, :], 11, axis=1))


def _metrics(rec: SimpleNamespace, reached: list) -> dict:
    return M.compute_metrics(rec, 0.02, rec.goals, np.full(len(rec.goals), 0.002), scenario="s", controller="c",
                             r=0.015, l0=0.09, q_min=Q_MIN, q_max=Q_MAX, r_gl=0.005, goals_reached_at=reached,
                             steps=rec.n - 1, wall_time_s=1.0)


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:  # bit for bit: repr distinguishes -0.0 and every last digit
        assert repr(a[k]) == repr(b[k]), k


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 80, 1200])
@pytest.mark.parametrize("seed", range(8))
def test_compute_metrics_is_the_same_with_and_without_the_kernel(n: int, seed: int, monkeypatch) -> None:
    rec = _recording(seed, n)
    reached = [0.02 * (n // 2) if seed % 2 else None] + [None] * (len(rec.goals) - 1)
    got = _metrics(rec, reached)
    monkeypatch.setattr(metrics_kernel, "library", lambda: None)
    want = _metrics(rec, reached)
    _same(got, want)
    if n > 20:  # the rules were hit
        assert got["longest_stall_s"] > 0.0 and got["actuator_saturation_s"] > 0.0 and got["state_at_limit_s"] > 0.0


@pytest.mark.parametrize("seed", range(10))
def test_the_kernels_parts_are_the_public_functions(seed: int) -> None:
    rec = _recording(seed, 400)
    x, dt = rec.x_tip, 0.02
    atol = 1e-9 * np.abs(Q_MAX - Q_MIN)
    tr = metrics_kernel.trajectory(x, dt, rec.goals, rec.goal_index, 0.02, M.STALL_SPEED_M_S, rec.q, rec.q_cmd,
                                   Q_MIN, Q_MAX, atol, rec.length, rec.kappa)
    assert tr.stalls == M.stall_intervals(x, dt, rec.goals, rec.goal_index, 0.02)
    assert (tr.saturation_s, tr.saturation_per_actuator_s) == M.saturation_time(rec.q_cmd, dt, Q_MIN, Q_MAX)
    assert tr.jerk_integral == M.jerk_integral(x, dt)
    assert float(np.sum(tr.steps_m)) == M.path_length(x)
    assert np.array_equal(tr.steps_m / dt, M.tip_speed(x, dt))
    # written out independently: the closest approach to each goal, the ranges, a state on a limit
    assert tr.goal_min_m == [float(np.min(np.linalg.norm(x - g, axis=1))) for g in rec.goals]
    assert (tr.length_min_m, tr.length_max_m) == (float(rec.length.min()), float(rec.length.max()))
    assert tr.max_kappa_1_m == float(rec.kappa.max())
    on = np.isclose(rec.q, Q_MIN, rtol=0.0, atol=atol) | np.isclose(rec.q, Q_MAX, rtol=0.0, atol=atol)
    assert tr.at_limit_samples == int(np.count_nonzero(on.any(axis=1)[:-1]))


def test_a_non_finite_sample_is_left_to_numpy(monkeypatch) -> None:
    rec = _recording(3, 50)
    rec.x_tip[7, 1] = math.nan
    atol = 1e-9 * np.abs(Q_MAX - Q_MIN)
    assert metrics_kernel.trajectory(rec.x_tip, 0.02, rec.goals, rec.goal_index, 0.02, 1e-3, rec.q, rec.q_cmd,
                                     Q_MIN, Q_MAX, atol, rec.length, rec.kappa) is None
    got = _metrics(rec, [None] * len(rec.goals))
    monkeypatch.setattr(metrics_kernel, "library", lambda: None)
    _same(got, _metrics(rec, [None] * len(rec.goals)))


@pytest.mark.slow
def test_bench_rows_are_the_same_without_the_kernels(monkeypatch) -> None:
    """The bench's runs (both controllers and the reference, tip and body avoidance): every column
    of their rows but the timings, with all the compiled metrics and with numpy alone."""
    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.studies import bench
    from softarm_fmu.world import distance_kernel, tube_kernel

    bench._init_worker(str(build_fmu(2)), [])
    tasks = [(s, c, None, d, a) for s, d, a in ((0, "paper", "tip"), (1, "mixed", "body"), (2, "body", "body"),
                                                              (3, "clutter", "tip"))
             for c in (*bench.CONTROLLERS, bench.REFERENCE)]

    def rows() -> list:
        return [{k: v for k, v in bench.run_one(t).items() if k not in ("wall_time_s", "steps_per_s")}
                for t in tasks]

    compiled = rows()
    for mod in (metrics_kernel, distance_kernel, tube_kernel):
        monkeypatch.setattr(mod, "library", lambda: None)
    assert rows() == compiled


def test_without_a_compiler_numpy_computes_and_says_why(no_compiler) -> None:
    rec = _recording(1, 60)
    assert metrics_kernel.library() is None and "no C compiler found" in metrics_kernel.status()
    m = _metrics(rec, [None] * len(rec.goals))
    assert m["path_length_m"] == M.path_length(rec.x_tip) and m["jerk_integral"] == M.jerk_integral(rec.x_tip, 0.02)

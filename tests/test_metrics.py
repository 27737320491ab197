"""Metrics against independent hand computations (no FMU involved)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from softarm_fmu.evaluation import metrics as M


# ----------------------------------------------------------------------------- jerk


def test_jerk_integral_of_a_cubic_path_is_exact() -> None:
    # x(t) = a t^3 per axis: d3x/dt3 = 6 a exactly, and the third forward
    # difference of a cubic is exact, so the sum is 36 |a|^2 dt (N - 3).
    dt, n = 0.02, 201
    t = np.arange(n) * dt
    a = np.array([0.3, -0.2, 0.05])
    x = t[:, None] ** 3 * a[None, :]
    expected = 36.0 * float(a @ a) * dt * (n - 3)
    assert M.jerk_integral(x, dt) == pytest.approx(expected, rel=1e-9)


def test_jerk_integral_of_a_quartic_converges_to_the_integral() -> None:
    # x(t) = t^4: x''' = 24 t, integral over [0, T] of (24 t)^2 = 192 T^3.
    T = 2.0
    for n, tol in ((2001, 5e-3), (20001, 5e-4)):
        dt = T / (n - 1)
        t = np.arange(n) * dt
        assert M.jerk_integral(t[:, None] ** 4, dt) == pytest.approx(192.0 * T**3, rel=tol)


def test_jerk_integral_of_a_straight_line_at_constant_speed_is_zero() -> None:
    t = np.arange(100) * 0.02
    x = np.column_stack([0.025 * t, -0.01 * t, 0.1 + 0 * t])
    assert M.jerk_integral(x, 0.02) == pytest.approx(0.0, abs=1e-12)
    assert M.jerk_integral(x[:3], 0.02) == 0.0


# ----------------------------------------------------------------------------- path length


def test_path_length_of_a_polyline_and_an_inscribed_polygon() -> None:
    x = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 12]], dtype=float)
    assert M.path_length(x) == pytest.approx(5.0 + 12.0, rel=1e-15)
    N, R = 360, 0.2
    a = np.linspace(0, 2 * np.pi, N + 1)
    circle = np.column_stack([R * np.cos(a), R * np.sin(a), np.zeros_like(a)])
    assert M.path_length(circle) == pytest.approx(2 * N * R * math.sin(math.pi / N), rel=1e-12)


# ----------------------------------------------------------------------------- stall


def _piecewise_path(segments: list[tuple[float, float]], dt: float = 0.02) -> np.ndarray:
    """Tip moving along +x: each segment is (duration [s], speed [m/s])."""
    xs = [0.0]
    for dur, v in segments:
        for _ in range(int(round(dur / dt))):
            xs.append(xs[-1] + v * dt)
    x = np.zeros((len(xs), 3))
    x[:, 0] = xs
    x[:, 2] = 0.1
    return x


def test_stall_detected_when_stopped_2_5_s_far_from_the_goal() -> None:
    dt = 0.02
    x = _piecewise_path([(1.0, 0.01), (2.5, 0.0), (1.0, 0.01)], dt)
    goals = np.array([[1.0, 0.0, 0.1]])  # far away
    gi = np.zeros(len(x), dtype=int)
    iv = M.stall_intervals(x, dt, goals, gi, r_gl=0.05)
    assert len(iv) == 1
    assert iv[0][0] == pytest.approx(1.0, abs=1e-9) and iv[0][1] == pytest.approx(3.5, abs=1e-9)


def test_no_stall_for_a_short_stop_a_stop_near_the_goal_or_after_the_last_goal() -> None:
    dt = 0.02
    short = _piecewise_path([(1.0, 0.01), (1.5, 0.0), (1.0, 0.01)], dt)
    goals = np.array([[1.0, 0.0, 0.1]])
    gi = np.zeros(len(short), dtype=int)
    iv = M.stall_intervals(short, dt, goals, gi, r_gl=0.05)
    assert all(b - a < M.STALL_TIME_S for a, b in iv)

    near = _piecewise_path([(1.0, 0.01), (3.0, 0.0)], dt)  # stops at x = 0.01, goal 2 cm away
    assert M.stall_intervals(near, dt, np.array([[0.03, 0.0, 0.1]]), np.zeros(len(near), int), 0.05) == []

    done = np.full(len(near), 1)  # goal index past the last goal: nothing to stall on
    assert M.stall_intervals(near, dt, goals, done, 0.05) == []


def test_creeping_below_1_mm_per_s_counts_as_stalled_and_above_does_not() -> None:
    dt = 0.02
    goals = np.array([[1.0, 0.0, 0.1]])
    slow = _piecewise_path([(3.0, 0.0009)], dt)
    fast = _piecewise_path([(3.0, 0.0011)], dt)
    iv = M.stall_intervals(slow, dt, goals, np.zeros(len(slow), int), 0.05)
    assert iv and iv[0][1] - iv[0][0] == pytest.approx(3.0, abs=1e-9)
    assert M.stall_intervals(fast, dt, goals, np.zeros(len(fast), int), 0.05) == []


@pytest.mark.parametrize("n_goals", [1, 2])
@pytest.mark.parametrize("seed", range(8))
def test_stall_intervals_are_the_runs_of_slow_far_samples(seed: int, n_goals: int) -> None:
    """Against the definition written as a loop: each maximal run of intervals that are slow
    (speed < v_min) and far (> r_gl from the current goal, while there is one); runs at the
    start and at the end included.  The same with the caller's speeds passed in."""
    rng = np.random.default_rng(seed)
    dt, n = 0.02, 400
    steps = np.where(rng.random(n - 1) < 0.5, 0.0, 0.001) * rng.random(n - 1)  # stops and moves
    x = np.zeros((n, 3))
    x[1:, 0] = np.cumsum(steps)
    goals = np.array([[0.05, 0.0, 0.0], [0.1, 0.0, 0.0]])[:n_goals]
    # the second goal (if any) from sample 150, all done from 150 n_goals
    gi = np.minimum(np.arange(n) // 150, n_goals)
    speed = np.linalg.norm(np.diff(x, axis=0), axis=1) / dt
    want, k = [], 0
    flag = [bool(speed[i] < M.STALL_SPEED_M_S and gi[i] < n_goals
                 and np.linalg.norm(x[i] - goals[min(gi[i], n_goals - 1)]) > 0.01) for i in range(n - 1)]
    while k < n - 1:
        if flag[k]:
            j = k
            while j < n - 1 and flag[j]:
                j += 1
            want.append((k * dt, j * dt))
            k = j
        else:
            k += 1
    assert want  # the case has stalls to find
    assert M.stall_intervals(x, dt, goals, gi, 0.01) == want
    assert M.stall_intervals(x, dt, goals, gi, 0.01, speed=M.tip_speed(x, dt)) == want


def test_current_goal_index_from_reach_times() -> None:
    gi = M.current_goal_index(6, 1.0, [2.0, None, None])
    assert gi.tolist() == [0, 0, 1, 1, 1, 1]
    gi = M.current_goal_index(5, 1.0, [1.0, 3.0])
    assert gi.tolist() == [0, 1, 1, 2, 2]


# ----------------------------------------------------------------------------- saturation


def test_saturation_time_counts_rows_outside_the_range() -> None:
    lo = np.array([-1.0, -1.0, 0.0, 0.0, 0.0, 1e5])
    hi = np.array([1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5])
    u = np.tile((lo + hi) / 2, (10, 1))
    u[1, 2] = -0.1           # tendon below 0
    u[2, 5] = 2.6e5          # pressure above
    u[2, 0] = 1.5            # same row, second actuator
    u[3] = lo                # exactly on the limits: inside
    u[4] = hi
    u[9] = np.nan            # not sent
    total, per = M.saturation_time(u, 0.02, lo, hi)
    assert total == pytest.approx(2 * 0.02)
    assert per == pytest.approx([0.02, 0.0, 0.02, 0.0, 0.0, 0.02])


# ----------------------------------------------------------------------------- goals


def test_geometric_goals_reached_in_order() -> None:
    x = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 0, 0], [0, 0, 0]], dtype=float)
    goals = np.array([[0, 0, 0.0], [2, 0, 0], [0.0, 0, 0]])
    # goal 0 at sample 0, goal 1 at sample 2, goal 2 (same as goal 0) only after that: sample 4
    assert M.geometric_goals_reached(x, 1.0, goals, np.full(3, 1e-9)) == [0.0, 2.0, 4.0]
    far = np.array([[5, 0, 0.0], [0, 0, 0]])
    assert M.geometric_goals_reached(x, 1.0, far, np.full(2, 0.1)) == [None, None]


# ----------------------------------------------------------------------------- Wilson


def _wilson_by_hand(k: int, n: int) -> tuple[float, float]:
    z = 1.959963984540054
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return c - h, c + h


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (50, 100), (97, 100), (100, 100), (1, 1)])
def test_wilson_interval_matches_the_formula_and_scipy(k: int, n: int) -> None:
    from scipy.stats import binomtest

    lo, hi = M.wilson_interval(k, n)
    elo, ehi = _wilson_by_hand(k, n)
    assert lo == pytest.approx(max(elo, 0.0), abs=1e-12) and hi == pytest.approx(min(ehi, 1.0), abs=1e-12)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lo == pytest.approx(ci.low, abs=1e-9) and hi == pytest.approx(ci.high, abs=1e-9)


def test_wilson_interval_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes"):
        M.wilson_interval(5, 3)
    assert M.wilson_interval(0, 0) == (0.0, 1.0)


# ----------------------------------------------------------------------------- assembled


def _sphere_sd(center: np.ndarray, radius: float):
    return lambda p: np.linalg.norm(np.asarray(p) - center, axis=-1) - radius


def _rec_straight(n: int, dt: float, y_offset: float) -> SimpleNamespace:
    """Arm translating along x at 0.01 m/s, straight up (length 0.1), offset in y."""
    t = np.arange(n) * dt
    base = np.column_stack([0.01 * t, np.full(n, y_offset), np.zeros(n)])
    s = np.linspace(0.0, 0.1, 11)
    body = base[:, None, :] + s[None, :, None] * np.array([0.0, 0.0, 1.0])
    q_cmd = np.tile([0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5], (n, 1)).astype(float)
    q_cmd[-1] = np.nan
    return SimpleNamespace(t=t, x_tip=body[:, -1, :].copy(), body=body, q=q_cmd.copy(), q_cmd=q_cmd,
                           length=np.full(n, 0.1), kappa=np.zeros(n), goal_index=np.full(n, -1))


def test_compute_metrics_on_a_synthetic_run_past_a_sphere() -> None:
    dt, n = 0.02, 501  # 10 s, tip from (0, y, 0.1) to (0.1, y, 0.1)
    center, R, r = np.array([0.05, 0.0, 0.05]), 0.02, 0.015
    lo = np.array([-1.0, -1.0, 0.0, 0.0, 0.0, 1e5])
    hi = np.array([1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5])
    goal = np.array([[0.1, 0.05, 0.1]])  # where the tip ends in the first run
    kw = dict(scenario="synthetic", controller="none", r=r, l0=0.09, q_min=lo, q_max=hi, r_gl=0.05, r_l=0.04,
              signed_distance=_sphere_sd(center, R), steps=n - 1, wall_time_s=2.0)

    rec = _rec_straight(n, dt, y_offset=0.05)
    m = M.compute_metrics(rec, dt, goal, np.array([1e-6]), **kw)  # reached at the last sample only
    assert set(M.METRIC_KEYS) <= set(m)
    # closest backbone point: (0.05, 0.05, 0.05), 0.05 from the centre; tip (0.05, 0.05, 0.1): sqrt(0.05^2+0.05^2)
    assert m["min_body_clearance_m"] == pytest.approx(0.05 - R - r, abs=1e-12)
    assert m["min_tip_clearance_m"] == pytest.approx(math.hypot(0.05, 0.05) - R, abs=1e-12)
    assert m["collision"] is False
    assert m["goals_reached"] == 1 and m["time_to_goals_s"] == [pytest.approx(10.0)]
    assert m["success"] is True and m["stalled"] is False
    assert m["final_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["path_length_m"] == pytest.approx(0.1, rel=1e-12)
    assert m["length_min_m"] == m["length_max_m"] == 0.1 and m["length_band_m"] == 0.0
    assert m["actuator_saturation_s"] == 0.0
    assert m["steps"] == 500 and m["sim_time_s"] == pytest.approx(10.0) and m["steps_per_s"] == 250.0
    assert m["jerk_integral"] == pytest.approx(0.0, abs=1e-12)

    # 3 cm closer to the sphere: the body (radius r) cuts it, the tip does not
    rec = _rec_straight(n, dt, y_offset=0.02)
    m = M.compute_metrics(rec, dt, goal, np.array([0.002]), **kw)
    assert m["min_body_clearance_m"] == pytest.approx(0.02 - R - r, abs=1e-12) and m["collision"] is True
    assert m["min_tip_clearance_m"] > 0
    assert m["success"] is False  # the goal is not reached either (it is 3 cm off)
    assert m["final_error_m"] == pytest.approx(0.03, abs=1e-12)


def test_compute_metrics_without_obstacles_reports_no_clearance() -> None:
    rec = _rec_straight(11, 0.02, 0.0)
    m = M.compute_metrics(rec, 0.02, np.array([[1.0, 0.0, 0.1]]), np.array([0.002]), scenario="s",
                          controller="c", r=0.015, l0=0.09, q_min=np.full(6, -1e9), q_max=np.full(6, 1e9),
                          r_gl=0.05, signed_distance=None, goals_reached_at=[None])
    assert m["min_tip_clearance_m"] is None and m["min_body_clearance_m"] is None
    assert m["collision"] is False and m["goals_reached"] == 0 and m["success"] is False
    assert m["time_to_goals_s"] == [None]

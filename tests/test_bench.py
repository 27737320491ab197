"""``softarm bench`` and :mod:`softarm_fmu.evaluation.environments`: reproducible random environments of both distributions, failure causes, summaries, workers."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from softarm_fmu.studies import bench
from softarm_fmu.evaluation import environments
from softarm_fmu.errors import ParameterError
from softarm_fmu.evaluation.metrics import wilson_interval
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere, min_signed_distance
from softarm_fmu.world.scenario import parse_scenario
from softarm_fmu.variables import Q_START_DEFAULT, TABLE1

R = TABLE1["r"]


def _start_tip() -> np.ndarray:
    q = np.array(Q_START_DEFAULT)
    A = np.pi * R * R
    l = TABLE1["l0"] * (1 + ((q[5] - TABLE1["p0"]) * A - q[2:5].sum()) / (TABLE1["E"] * A))
    return np.array([0.0, 0.0, l])


@pytest.mark.parametrize("dist", ["paper", "clutter"])
def test_environments_are_reproducible_and_differ_between_seeds(dist: str) -> None:
    a = environments.environment_dict(environments.make_environment(7, dist))
    b = environments.environment_dict(environments.make_environment(7, dist))
    c = environments.environment_dict(environments.make_environment(8, dist))
    assert a == b
    assert a != c


def test_unknown_distribution_is_refused() -> None:
    with pytest.raises(ParameterError, match="'forest'"):
        environments.generate(0, "forest")


def _path_point(tip0: np.ndarray, goal: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
    """Fraction along the horizontal start-goal line of ``p``'s foot, and the straight tip path point there."""
    d = goal[:2] - tip0[:2]
    s = float((p[:2] - tip0[:2]) @ d / (d @ d))
    return s, tip0 + s * (goal - tip0)


@pytest.mark.parametrize("seed", range(40))
def test_paper_environment_is_valid(seed: int) -> None:
    env = environments.generate(seed, "paper")
    sc = env.scenario
    spec = environments.PaperSpec()
    goal = sc.goals[0].position
    tip0 = _start_tip()
    obs = sc.obstacles
    assert 1 <= len(obs) <= 3 and len(env.kinds) == len(obs) and env.kinds.count("wall") <= 1
    horiz = float(np.linalg.norm(goal[:2] - tip0[:2]))
    assert 0.12 <= horiz <= 0.30 and 0.08 <= goal[2] <= 0.15
    # goal, the column under it and the start body keep r + 10 mm; the start tip senses nothing
    column = np.column_stack([np.full(50, goal[0]), np.full(50, goal[1]), np.linspace(0, goal[2], 50)])
    body0 = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(0, tip0[2], 50)])
    for pts in (goal[None, :], column, body0):
        assert float(np.min(min_signed_distance(obs, pts))) >= R + environments.GOAL_MARGIN - 1e-9
    assert float(min_signed_distance(obs, tip0[None, :])[0]) >= environments.SENSOR_RANGE + environments.GOAL_MARGIN - 1e-12
    # every pair leaves room for the arm (checked by dense sampling, independent of obstacle_gap)
    for i in range(len(obs)):
        for j in range(i + 1, len(obs)):
            assert _sampled_gap(obs[i], obs[j]) >= spec.min_gap - 1e-9
    for ob, kind in zip(obs, env.kinds):
        if kind == "sphere":
            assert isinstance(ob, Sphere) and 0.015 <= ob.radius <= 0.030
            s, p = _path_point(tip0, goal, ob.center)
            assert 0.25 - 1e-9 <= s <= 0.75 + 1e-9
            assert 0.0 <= ob.center[2] - p[2] <= ob.radius + 1e-12  # at or above the tip path
        else:
            assert isinstance(ob, Rectangle)
            np.testing.assert_allclose(ob.v, [0, 0, 1], atol=1e-12)  # vertical
            n = ob.normal
            d = (goal - tip0)[:2] / horiz
            yaw = math.degrees(math.acos(min(1.0, abs(float(n[:2] @ d)))))
            assert yaw <= 30.0 + 1e-9  # facing the start
            s, p = _path_point(tip0, goal, ob.center)
            assert 0.25 - 1e-9 <= s <= 0.75 + 1e-9
            lower = ob.center[2] - ob.size[1] / 2
            if kind == "wall":
                assert lower == pytest.approx(0.0, abs=1e-12) and ob.size[1] == pytest.approx(0.40)
                assert 0.06 <= ob.size[0] <= 0.16
            else:
                assert kind == "plate" and 0.06 <= ob.size[0] <= 0.12 and 0.06 <= ob.size[1] <= 0.10
                assert 0.005 - 1e-12 <= p[2] - lower <= 0.020 + 1e-12  # lower edge below the tip path
    # the schema accepts it (parse_scenario also refuses goals inside obstacles)
    again = parse_scenario(environments.environment_dict(sc), "<bench>")
    np.testing.assert_array_equal(again.goals[0].position, goal)
    assert len(again.obstacles) == len(obs)


@pytest.mark.parametrize("seed", range(20))
def test_clutter_environment_is_valid(seed: int) -> None:
    env = environments.generate(seed, "clutter")
    sc = env.scenario
    goal = sc.goals[0].position
    tip0 = _start_tip()
    assert 1 <= len(sc.obstacles) <= 3
    assert float(min_signed_distance(sc.obstacles, goal[None, :])[0]) >= R + environments.GOAL_MARGIN - 1e-12
    d = goal - tip0
    for ob in sc.obstacles:
        s = float((ob.center - tip0) @ d / (d @ d))
        assert 0.3 < s < 0.7
        _, p = _path_point(tip0, goal, ob.center)
        assert abs(ob.center[2] - p[2]) <= 0.0101 + 0.01  # tip height, +-1 cm (plus the along offset's share)


def test_paper_distribution_draws_every_class() -> None:
    kinds = [k for s in range(60) for k in environments.generate(s).kinds]
    counts = {k: kinds.count(k) for k in ("wall", "plate", "sphere")}
    assert all(c >= 10 for c in counts.values()), counts


def _sampled_gap(a, b, n: int = 41) -> float:
    """Upper bound of the gap: distance from a dense sample of ``a``'s surface to ``b``."""
    if isinstance(a, Sphere):
        k = np.arange(4000) + 0.5
        phi = np.arccos(1 - 2 * k / 4000)
        th = np.pi * (1 + 5 ** 0.5) * k
        pts = a.center + a.radius * np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    else:
        s = np.linspace(-0.5, 0.5, n)
        A, B = np.meshgrid(s * a.size[0], s * a.size[1])
        pts = a.center + A.reshape(-1, 1) * a.u + B.reshape(-1, 1) * a.v
    return float(np.min(np.asarray(b.signed_distance(pts))))


def _random_obstacle(rng: np.random.Generator, spread: float, p_sphere: float, p_box: float,
                     plate_max: float) -> Sphere | Box | Rectangle:
    """A sphere, box or plate (with these chances) centred within ``spread`` of the origin."""
    c = rng.uniform(-spread, spread, 3)
    x = rng.uniform()
    if x < p_sphere:
        return Sphere(c, float(rng.uniform(0.01, 0.04)))
    if x < p_sphere + p_box:
        return Box(c, rng.uniform(0.02, 0.08, 3))
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    v = np.cross(u, rng.normal(size=3))
    v /= np.linalg.norm(v)
    return Rectangle(c, u, v, rng.uniform(0.02, plate_max, 2))


def test_obstacle_gap_against_dense_sampling() -> None:
    rng = np.random.default_rng(3)
    for _ in range(60):
        obs = [_random_obstacle(rng, 0.1, p_sphere=0.4, p_box=0.0, plate_max=0.12) for _k in range(2)]
        g = environments.obstacle_gap(obs[0], obs[1])
        assert g == pytest.approx(environments.obstacle_gap(obs[1], obs[0]), abs=1e-9)
        upper = min(_sampled_gap(obs[0], obs[1], 121), _sampled_gap(obs[1], obs[0], 121))
        if g > 0:
            assert g <= upper + 1e-9 and upper - g < 2e-3  # the sampled grid is 1 mm at most
        else:
            assert upper < 2e-3  # touching or crossing


def test_polytope_gap_bounds_hold_and_are_tight() -> None:
    """lower <= obstacle_gap <= upper for random plates and boxes, apart, touching and crossing,
    and both within 1 cm of the gap for most separated pairs (they decide gap_at_least there)."""
    rng = np.random.default_rng(5)
    tight = n_sep = 0
    for _ in range(400):
        obs = [_random_obstacle(rng, 0.1, p_sphere=0.0, p_box=0.4, plate_max=0.3) for _k in range(2)]
        g = environments.obstacle_gap(obs[0], obs[1])
        lo, hi = environments._polytope_gap_bounds(obs[0], obs[1])
        assert lo <= g + 1e-12 and g <= hi + 1e-12, (obs, lo, g, hi)
        if g > 1e-3:
            n_sep += 1
            tight += (hi - g < 0.01) and (g - lo < 0.01)
    assert n_sep > 100 and tight > 0.8 * n_sep, (tight, n_sep)


def test_gap_at_least_decides_as_obstacle_gap() -> None:
    """The staged test (bounding spheres, a shortened search, then the full one) gives the decision
    ``obstacle_gap >= min_gap`` in every case, also for thresholds a rounding error away from the gap."""
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(150):
        obs = [_random_obstacle(rng, 0.08, p_sphere=0.2, p_box=0.3, plate_max=0.4) for _k in range(2)]
        g = environments.obstacle_gap(obs[0], obs[1])
        for m in (0.04, 0.001, g, np.nextafter(g, np.inf), np.nextafter(g, -np.inf), g + 1e-10, g - 1e-10,
                  g + 1e-4, g - 1e-4):
            if m > 0:
                assert environments.gap_at_least(obs[0], obs[1], float(m)) == (g >= m), (obs, m, g)
                checked += 1
    assert checked > 1000


@pytest.mark.parametrize("dist", ["paper", "body", "mixed"])
def test_a_crowded_draw_is_one_fits_rejects(dist: str) -> None:
    """The samplers skip building a draw the placed obstacles' centres reject: each such draw,
    built, is rejected by _fits (so skipping it changes no scene), and a good share of the draws
    is skipped (the check is not vacuous)."""
    from softarm_fmu.evaluation.environments import (SPECS, _body_draw, _build, _crowded, _draw_goal, _fits,
                                                     _paper_draw, _start_body)
    from softarm_fmu.variables import Q_START_DEFAULT, TABLE1

    spec = SPECS[dist]
    r = TABLE1["r"]
    body0 = _start_body(np.array(Q_START_DEFAULT, dtype=float), r, TABLE1["l0"], TABLE1["E"], TABLE1["p0"])
    tip0 = body0[-1]
    crowded = fitting = 0
    kinds = set()
    for seed in range(40):
        placed = list(environments.generate(seed, dist).scenario.obstacles)
        rng = np.random.default_rng(1000 + seed)
        psi, goal, keep_out = _draw_goal(rng, spec, tip0, body0)
        for _ in range(40):
            draw = (_paper_draw(rng, spec, tip0, goal, psi) if dist == "paper"
                    else _body_draw(rng, spec, tip0, goal, psi, r))
            if draw is None:
                continue
            ob, kind = _build(draw)
            kinds.add(kind)
            assert kind == draw[0] and ob.bounding_radius == draw[3]
            fits = _fits(ob, placed, keep_out, tip0, r, spec.min_gap)
            if _crowded(draw, placed, spec.min_gap):
                crowded += 1
                assert not fits, (seed, draw)
            fitting += fits
    assert crowded > 50 and fitting > 0, (crowded, fitting)
    assert kinds == set(spec.kinds), kinds  # every kind drawn


def test_obstacle_gap_of_crossing_plates_is_zero() -> None:
    a = Rectangle(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0.1, 0.1]))
    b = Rectangle(np.zeros(3), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([0.1, 0.1]))
    assert environments.obstacle_gap(a, b) == pytest.approx(0.0, abs=1e-12)
    c = Rectangle(np.array([0.0, 0.05, 0.0]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0.1, 0.1]))
    assert environments.obstacle_gap(a, c) == pytest.approx(0.05, abs=1e-12)


def _fake_outcome(x_tip: np.ndarray, obstacles, dt: float = 0.02, r: float = R):
    n = len(x_tip)
    base = np.column_stack([x_tip[:, 0], x_tip[:, 1], np.zeros(n)])
    body = base[:, None, :] + (x_tip - base)[:, None, :] * np.linspace(0, 1, 11)[None, :, None]
    rec = SimpleNamespace(x_tip=x_tip, body=body, n=n)
    res = SimpleNamespace(rec=rec, dt=dt, plant=SimpleNamespace(r=r))
    return SimpleNamespace(scenario=SimpleNamespace(obstacles=obstacles), result=res)


def test_collision_details_sees_a_plate_crossed_between_samples() -> None:
    plate = Rectangle(np.array([0.05, 0.0, 0.3]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]),
                      np.array([0.1, 0.1]))
    # samples straddle the plate (x = 0.049 then 0.051 at z = 0.3): sampled distances 1 mm, the path crosses it
    # (a thin arm, r = 0.1 mm, so that only the tip's crossing counts)
    x = np.array([[0.047, 0, 0.3], [0.049, 0, 0.3], [0.051, 0, 0.3], [0.053, 0, 0.3]])
    d = bench.collision_details(_fake_outcome(x, [plate], r=1e-4), ("plate",))
    assert float(np.min(plate.signed_distance(x))) == pytest.approx(1e-3)
    assert d["tip_collision"] and d["tip_path_min_clearance_m"] == pytest.approx(0.0, abs=1e-12)
    assert d["collided_with"] == "plate" and d["first_collision_s"] == pytest.approx(0.02)
    assert not d["body_collision"]
    # the same path 30 mm beside the plate's edge: clear
    far = x + np.array([0.0, 0.08, 0.0])
    d2 = bench.collision_details(_fake_outcome(far, [plate], r=1e-4), ("plate",))
    assert not d2["tip_collision"] and not d2["body_collision"]
    assert d2["tip_path_min_clearance_m"] == pytest.approx(0.03, abs=1e-9)


def test_path_segment_distance_equals_the_search_over_every_segment() -> None:
    """Bit for bit: the minimum and the touch flags of the pruned search are those of
    ``segment_distance`` over all segments (random walks past, into and through obstacles)."""
    rng = np.random.default_rng(5)
    obs = [Sphere(np.array([0.05, 0.0, 0.1]), 0.02), Box(np.array([0.05, 0.02, 0.05]), np.array([0.03, 0.04, 0.05])),
           Rectangle(np.array([0.05, 0.0, 0.1]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([0.1, 0.1]))]
    for trial in range(60):
        n = int(rng.integers(2, 900))
        x = np.array([0.0, 0.0, 0.1]) + np.cumsum(rng.normal(0.0, 0.001, (n, 3)), axis=0) \
            + np.linspace(0.0, 1.0, n)[:, None] * rng.uniform(-0.1, 0.15, 3)
        for ob in obs:
            seg = np.asarray(ob.segment_distance(x[:-1], x[1:])).reshape(n - 1)
            m, touch = bench.path_segment_distance(ob, x)
            assert m == float(np.min(seg)) and np.array_equal(touch, seg <= bench.TOUCH_M), (trial, ob)


def test_collision_details_locates_body_collisions() -> None:
    # a sphere beside the shaft (z = 0.05), 10 mm from the backbone (< r); the tip end well clear
    sphere = Sphere(np.array([0.03, 0.0, 0.05]), 0.02)
    x = np.array([[0.0, 0.0, 0.12]] * 5)
    d = bench.collision_details(_fake_outcome(x, [sphere]), ("sphere",))
    assert not d["tip_collision"] and d["body_collision"] and d["body_collision_at"] == "shaft"
    # a sphere 10 mm above the tip: the tip end collides (the arm has radius r)
    sphere2 = Sphere(np.array([0.0, 0.0, 0.15]), 0.02)
    d = bench.collision_details(_fake_outcome(x, [sphere2]), ("sphere",))
    assert not d["tip_collision"] and d["body_collision"] and d["body_collision_at"] == "tip_end"
    assert d["worst_time_s"] == 0.0 and d["worst_obstacle"] == "0:sphere"


@pytest.mark.parametrize("row, cause", [
    ({"goals_reached": 1, "goals_total": 1, "min_tip_clearance_m": 0.02, "min_body_clearance_m": 0.004}, None),
    ({"error": "FMUError: x", "goals_reached": 0, "goals_total": 1}, "error"),
    ({"goals_reached": 1, "goals_total": 1, "min_tip_clearance_m": -1e-4, "min_body_clearance_m": -0.01},
     "tip_collision"),
    ({"goals_reached": 1, "goals_total": 1, "tip_collision": True, "min_tip_clearance_m": 1e-4}, "tip_collision"),
    ({"goals_reached": 1, "goals_total": 1, "min_tip_clearance_m": 0.01, "min_body_clearance_m": -0.005},
     "body_collision"),
    ({"goals_reached": 0, "goals_total": 1, "stalled": True, "final_speed_m_s": 0.0, "final_error_m": 0.2}, "stall"),
    ({"goals_reached": 0, "goals_total": 1, "stalled": False, "final_speed_m_s": 1e-4, "final_error_m": 0.008},
     "stopped_short"),
    ({"goals_reached": 0, "goals_total": 1, "stalled": False, "final_speed_m_s": 0.02, "final_error_m": 0.008},
     "timeout"),
    ({"goals_reached": 0, "goals_total": 1, "stalled": False, "final_speed_m_s": 1e-4, "final_error_m": 0.09},
     "timeout"),
])
def test_failure_cause(row: dict, cause: str | None) -> None:
    assert bench.failure_cause(row) == cause


def test_summary_counts_causes_and_wilson_intervals() -> None:
    rows = []
    for seed in range(10):
        m = {"seed": seed, "controller": "mfi", "success": seed < 8, "reached_all": seed < 9,
             "collision": seed == 8, "stalled": False, "time_to_goals_s": [10.0 + seed],
             "jerk_integral": 1.0, "n_wall": int(seed % 2 == 0), "n_plate": 1, "n_sphere": 0,
             "failure": None if seed < 8 else ("body_collision" if seed == 8 else "timeout"),
             "body_collision_at": "shaft" if seed == 8 else None}
        rows.append(m)
        rows.append({"seed": seed, "controller": "efp", "success": seed < 3, "reached_all": seed < 3,
                     "collision": False, "stalled": seed >= 3, "time_to_goals_s": [20.0 if seed < 3 else None],
                     "jerk_integral": 2.0, "n_wall": int(seed % 2 == 0), "n_plate": 1, "n_sphere": 0,
                     "failure": None if seed < 3 else "stall"})
    s = bench.summarise(rows)
    assert s["mfi"]["successes"] == 8 and s["mfi"]["runs"] == 10
    assert s["mfi"]["wilson95"] == list(wilson_interval(8, 10))
    assert s["mfi"]["failures"] == {"error": 0, "tip_collision": 0, "body_collision": 1, "stall": 0,
                                    "stopped_short": 0, "timeout": 1}
    assert s["mfi"]["reached_but_collided"] == 1 and s["mfi"]["body_collision_shaft"] == 1
    assert s["efp"]["failures"]["stall"] == 7 and s["efp"]["success_rate"] == pytest.approx(0.3)
    assert s["paired"] == {"both": 3, "mfi_only": 5, "efp_only": 0, "neither": 2}
    assert s["mfi"]["by_kind"]["wall"] == {"runs": 5, "successes": 4, "success_rate": 0.8,
                                           "wilson95": list(wilson_interval(4, 5))}
    assert "sphere" not in s["mfi"]["by_kind"]
    assert s["mfi"]["median_time_to_goal_s"] == pytest.approx(13.5)
    text = bench.format_summary(s)
    assert "MFI: success 8/10" in text and "EFP: success 3/10" in text and "stall 7" in text


def test_rows_do_not_depend_on_the_number_of_workers(fmu_paths) -> None:
    seeds = [0, 1]
    one = bench.run_bench(seeds, fmu_paths[2], workers=1, progress=False, duration=2.0, reference=True)
    two = bench.run_bench(seeds, fmu_paths[2], workers=2, progress=False, duration=2.0, reference=True)
    assert [(r["seed"], r["controller"]) for r in one] == [
        (0, "mfi"), (0, "efp"), (0, bench.REFERENCE), (1, "mfi"), (1, "efp"), (1, bench.REFERENCE)]
    volatile = {"wall_time_s", "steps_per_s"}
    for a, b in zip(one, two):
        assert {k: v for k, v in a.items() if k not in volatile} == {k: v for k, v in b.items() if k not in volatile}
        assert a["steps"] == 100 and a.get("error") is None
        assert a["failure"] == "timeout"  # 2 s is too short to reach any goal
    ref = one[2]
    assert ref["n_obstacles"] >= 1 and ref["min_tip_clearance_m"] is None  # run without the obstacles


def test_bench_reference_runs_reach_every_goal(fmu_paths) -> None:
    """Reachability of the paper distribution's goals: MFI without the obstacles reaches them."""
    rows = bench.run_bench(range(10), fmu_paths[2], progress=False, controllers=(), reference=True)
    assert len(rows) == 10
    for r in rows:
        assert r["success"] and r["failure"] is None, (r["seed"], r["final_error_m"])
        assert r["final_error_m"] <= 0.002


def test_cli_bench_writes_csv_and_summary(tmp_path: Path, fmu_paths, capsys, monkeypatch) -> None:
    from softarm_fmu.cli import main

    # keep it short: 2 s per environment
    orig = bench.generate
    monkeypatch.setattr(bench, "generate", lambda seed, spec="paper", duration=None: orig(seed, spec, duration=2.0))
    out = tmp_path / "bench"
    rc = main(["bench", "--seeds", "2", "--workers", "1", "--env", "paper", "--avoidance", "tip", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "MFI: success" in text and "Wilson 95 %" in text and "timeout 2" in text
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    assert {"seed", "controller", "success", "collision", "jerk_integral", "failure", "kinds"} <= set(rows[0])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == 2 and summary["mfi"]["runs"] == 2 and summary["efp"]["runs"] == 2
    assert summary["distribution"] == "paper" and summary[bench.REFERENCE]["runs"] == 2
    lo, hi = summary["mfi"]["wilson95"]
    assert 0.0 <= lo <= hi <= 1.0
    envs = json.loads((out / "environments.json").read_text())
    assert [e["scenario"]["name"] for e in envs] == ["bench-paper-0", "bench-paper-1"]
    assert [e["kinds"] for e in envs] == [list(bench.generate(s).kinds) for s in (0, 1)]


def test_a_run_that_raises_is_its_error_row_and_ctrl_c_stops_the_bench(fmu_paths, monkeypatch) -> None:
    """The serial bench runs its tasks as the pool and Dask do (executors.run_tasks): a run that
    raises is a row with its error, the other seeds' rows are whole; Ctrl-C is not a failed run."""
    from softarm_fmu.errors import RunInterrupted

    orig = bench.generate

    def cursed(seed, spec="paper", duration=None):
        if seed == 1:
            raise ZeroDivisionError("seed 1 is cursed")
        return orig(seed, spec, duration=1.0)

    monkeypatch.setattr(bench, "generate", cursed)
    rows = bench.run_bench(range(3), fmu_paths[2], workers=1, progress=False)
    assert [(r["seed"], r["controller"]) for r in rows] == [(s, c) for s in range(3) for c in bench.CONTROLLERS]
    for r in rows:
        if r["seed"] == 1:
            assert r["error"] == "ZeroDivisionError: seed 1 is cursed", r
            assert r["failure"] == "error" and r["success"] is False and r["avoidance"] == "tip"
        else:
            assert r.get("error") is None and r["steps"] > 0 and r["failure"] != "error"

    def interrupted(seed, spec="paper", duration=None):
        if seed == 1:
            raise RunInterrupted("interrupted after 3 steps", None)
        return orig(seed, spec, duration=1.0)

    monkeypatch.setattr(bench, "generate", interrupted)
    with pytest.raises(RunInterrupted, match="after 3 steps"):
        bench.run_bench(range(3), fmu_paths[2], workers=1, progress=False)


def test_cli_bench_defaults_to_the_mixed_scenes_in_body_mode(tmp_path: Path, fmu_paths, capsys, monkeypatch) -> None:
    from softarm_fmu.cli import main

    orig = bench.generate
    monkeypatch.setattr(bench, "generate", lambda seed, spec="paper", duration=None: orig(seed, spec, duration=1.0))
    out = tmp_path / "bench"
    assert main(["bench", "--seeds", "1", "--workers", "1", "--controller", "mfi", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mixed distribution" in text and "avoidance: body" in text and "MFI (body avoidance): success" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "body" and summary["distribution"] == "mixed" and summary["modes"] == ["body"]
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["avoidance"] for r in rows] == ["body", "tip"]  # the obstacle-free reference runs tip mode
    assert {"collision_part", "closest_approach_s"} <= set(rows[0])


# --------------------------------------------------------------------------- --engine c

@pytest.fixture(scope="module")
def nav2() -> Path:
    import os

    from softarm_fmu.fmu.nav_build import build_nav_fmu

    return build_nav_fmu(2, os.environ.get("SOFTARM_TEST_FMU_DIR") or None)


def test_engine_c_rows_equal_the_python_rows(fmu_paths, nav2) -> None:
    """The controller FMU SoftArmNav in place of the Python controller (tip mode): the same rows,
    every column but the timings (the C code repeats the Python arithmetic), serial and in a pool."""
    seeds = [3, 4]
    py = bench.run_bench(seeds, fmu_paths[2], progress=False, reference=True, distribution="mixed")
    c = bench.run_bench(seeds, fmu_paths[2], progress=False, reference=True, distribution="mixed",
                        engine="c", nav_fmu=nav2)
    c2 = bench.run_bench(seeds, fmu_paths[2], workers=2, progress=False, reference=True, distribution="mixed",
                         engine="c", nav_fmu=nav2, controllers=("mfi",))
    volatile = {"wall_time_s", "steps_per_s"}
    assert len(py) == len(c) == 6
    for a, b in zip(py, c):
        assert a.get("error") is None and b.get("error") is None
        assert {k: v for k, v in a.items() if k not in volatile} == {k: v for k, v in b.items() if k not in volatile}
    mfi = [r for r in py if r["controller"] in ("mfi", bench.REFERENCE)]
    assert [{k: v for k, v in r.items() if k not in volatile} for r in c2] == \
        [{k: v for k, v in r.items() if k not in volatile} for r in mfi]


def test_engine_c_refuses_a_mode_softarmnav_lacks(fmu_paths, monkeypatch) -> None:
    """Until pair.nav_parameters takes ``avoidance``, ``--engine c`` in body mode is a ParameterError
    naming the combination (before any run); unknown engines too."""
    import softarm_fmu.sim.pair as pair

    with pytest.raises(ParameterError, match="engine 'rust'"):
        bench.check_engine("rust")

    def old_nav_parameters(gains, plant, goals, obstacles, q0, kind="mfi", clearance_radius=None):
        raise AssertionError("not called")

    monkeypatch.setattr(pair, "nav_parameters", old_nav_parameters)
    assert bench.nav_supports("tip") and not bench.nav_supports("body")
    with pytest.raises(ParameterError, match="--engine c with --avoidance body"):
        bench.run_bench([0], fmu_paths[2], progress=False, modes=("body",), engine="c")
    bench.check_engine("c", ("tip",))  # tip mode needs nothing new


def test_cli_bench_engine_c(tmp_path: Path, fmu_paths, capsys, monkeypatch) -> None:
    """``softarm bench --engine c`` writes the python engine's runs.csv (timings aside); body mode is
    refused with one line while SoftArmNav lacks it (exit 2, nothing written)."""
    from softarm_fmu.cli import main
    import softarm_fmu.sim.pair as pair

    orig = bench.generate
    monkeypatch.setattr(bench, "generate", lambda seed, spec="paper", duration=None: orig(seed, spec, duration=1.0))
    args = ["bench", "--seeds", "2", "--env", "mixed", "--avoidance", "tip"]
    assert main([*args, "--out", str(tmp_path / "py")]) == 0
    assert main([*args, "--engine", "c", "--out", str(tmp_path / "c")]) == 0
    text = capsys.readouterr().out
    assert "the SoftArmNav FMU (--engine c)" in text
    volatile = {"wall_time_s", "steps_per_s"}
    tables = []
    for name in ("py", "c"):
        with open(tmp_path / name / "runs.csv") as fh:
            tables.append([{k: v for k, v in r.items() if k not in volatile} for r in csv.DictReader(fh)])
    assert len(tables[0]) == 6 and tables[0] == tables[1]
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["engine"] == "c"

    monkeypatch.setattr(pair, "nav_parameters", lambda gains, plant, goals, obstacles, q0, kind="mfi",
                        clearance_radius=None: None)
    out = tmp_path / "body"
    assert main(["bench", "--seeds", "1", "--engine", "c", "--avoidance", "body", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--engine c with --avoidance body" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("kw, match", [
    (dict(seeds=[-1]), r"seed -1: expected an integer >= 0"),
    (dict(seeds=["3"]), r"seed '3': expected an integer >= 0"),
    (dict(seeds=[1.5]), r"seed 1.5: expected an integer >= 0"),
    (dict(seeds=[0], duration=-1.0), r"duration -1.0: expected a positive number of seconds"),
    (dict(seeds=[0], duration=float("nan")), r"duration nan: expected a positive number"),
    (dict(seeds=[0], duration=0), r"duration 0: expected a positive number"),
])
def test_a_bad_seed_or_duration_is_refused_before_any_run(fmu_paths, kw, match) -> None:
    """Not one error row per run: the bench (and the generator itself) names the value."""
    with pytest.raises(ParameterError, match=match):
        bench.run_bench(kw.pop("seeds"), fmu_paths[2], progress=False, **kw)
    with pytest.raises(ParameterError, match=r"seed|duration"):
        environments.generate(-1 if "duration" not in match else 0, "paper",
                              duration=kw.get("duration"))


def test_generate_takes_numpy_integer_seeds_as_ints() -> None:
    a = environments.generate(np.int64(7), "paper")
    b = environments.generate(7, "paper")
    assert a.scenario.name == b.scenario.name == "bench-paper-7"
    assert environments.environment_dict(a.scenario) == environments.environment_dict(b.scenario)

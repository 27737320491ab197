"""The body-mode safety layer, the goal-side fade of the tip field, and the bench's mode wiring.

Independent references: the constraint problem solved again by an explicit null-space
basis (scipy.linalg.null_space + least squares), the straight tip-to-goal segment sampled
densely against the obstacle's own signed distance, the sign test by the binomial formula.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import null_space

import reference_model as rm
from softarm_fmu.controller import body as B
from softarm_fmu.controller.core import GOAL_CLEAR_M, Controller, PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.errors import ParameterError
from softarm_fmu.studies import bench
from softarm_fmu.world.obstacles import Rectangle, Sphere
from softarm_fmu.world.scenario import Goal

PLANT = rm.Plant()
S = np.array([2.0, 2.0, 5.0, 5.0, 5.0, 1.5e5])
Q = np.array([0.0, 0.0, 0.5, 2.0, 4.0, 1.5e5])


def _point_jacobian(q: np.ndarray, sigma: float) -> np.ndarray:
    out = np.empty((3, 6))
    for j in range(6):
        qc = q.astype(complex)
        qc[j] += 1e-30j
        kv = rm.curvature_vector(qc, PLANT)
        l = rm.arm_length(qc, PLANT)
        out[:, j] = np.imag(np.array([qc[0], qc[1], 0.0]) + rm.arm_point(kv, sigma * l)) / 1e-30
    return out


def test_approach_limit_by_hand() -> None:
    assert B.approach_limit(0.014, 0.004, 2.0) == pytest.approx(0.02)
    assert B.approach_limit(0.004, 0.004, 2.0) == 0.0
    assert B.approach_limit(0.0, 0.004, 2.0) == pytest.approx(-0.008)  # inside the margin: move away


@pytest.mark.parametrize("sigmas", [(0.3,), (0.45, 0.8), (0.2, 0.6)])
def test_safety_correction_meets_the_constraints_with_the_least_tip_change(sigmas) -> None:  # noqa: ANN001
    J = rm.jacobian_complex_step(Q, PLANT)
    rng = np.random.default_rng(len(sigmas))
    rows = []
    for s in sigmas:
        n = rng.normal(size=3)
        rows.append((n / np.linalg.norm(n)) @ _point_jacobian(Q, s))
    N = np.vstack(rows)
    deficit = np.full(len(sigmas), 0.004)
    qdot = np.zeros(6)
    lo, hi = [-1.0, -1.0, 0.0, 0.0, 0.0, 1e5], [1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5]
    dq, blocked = B.safety_correction(J, S, N, deficit, [0.0, 0.0, 0.5, 2.0, 4.0, 1.5e5], qdot, 0.02, lo, hi)
    assert dq is not None and blocked == 0
    # the constraints first: every approach speed drops by its deficit (to the damping)
    np.testing.assert_allclose(N @ dq, -deficit, rtol=1e-3, atol=1e-9)
    # then the tip: no other correction meeting the constraints changes the tip velocity less
    A = N * S
    Z = null_space(A)
    w0 = np.linalg.lstsq(A, -deficit, rcond=None)[0]
    y = np.linalg.lstsq((J * S) @ Z, -(J * S) @ w0, rcond=None)[0]
    best = np.linalg.norm((J * S) @ (w0 + Z @ y))
    assert np.linalg.norm(J @ dq) <= best * (1 + 1e-3) + 1e-4 * float(np.max(deficit))


def test_safety_correction_leaves_the_tip_alone_when_the_null_space_suffices() -> None:
    """One shaft constraint: the 3-dimensional null space of J can meet it, so J dq = 0."""
    J = rm.jacobian_complex_step(Q, PLANT)
    N = np.array([1.0, 0.0, 0.0]) @ _point_jacobian(Q, 0.25)
    dq, _ = B.safety_correction(J, S, N[None, :], [0.003], [0.0, 0.0, 0.5, 2.0, 4.0, 1.5e5], np.zeros(6), 0.02,
                                [-1.0] * 2 + [0.0] * 3 + [1e5], [1.0] * 2 + [5.0] * 3 + [2.5e5])
    assert dq is not None
    assert float(N @ dq) == pytest.approx(-0.003, rel=1e-3)
    assert np.linalg.norm(J @ dq) < 1e-3 * 0.003


def test_safety_correction_re_distributes_away_from_an_actuator_at_its_bound() -> None:
    J = rm.jacobian_complex_step(Q, PLANT)
    N = np.array([1.0, 0.0, 0.0]) @ _point_jacobian(Q, 0.25)
    q_cmd = [0.0, 0.0, 0.5, 2.0, 4.0, 1.5e5]
    lo, hi = [-1.0] * 2 + [0.0] * 3 + [1e5], [1.0] * 2 + [5.0] * 3 + [2.5e5]
    free, _ = B.safety_correction(J, S, N[None, :], [0.003], q_cmd, np.zeros(6), 0.02, lo, hi)
    assert free is not None and free[0] < 0.0  # it would move the base in -x ...
    lo2 = list(lo)
    lo2[0] = 0.0  # ... which is now at its bound
    dq, blocked = B.safety_correction(J, S, N[None, :], [0.003], q_cmd, np.zeros(6), 0.02, lo2, hi)
    assert dq is not None and blocked & 1 and dq[0] == 0.0
    assert float(N @ dq) == pytest.approx(-0.003, rel=1e-3)  # the others take it over
    for j in range(6):
        assert lo2[j] - 1e-12 <= q_cmd[j] + dq[j] * 0.02 <= hi[j] + 1e-12


def _controller(obstacles, goal) -> Controller:  # noqa: ANN001
    g = Gains()
    return Controller(g, PlantInfo(), [Goal(np.asarray(goal, dtype=float))], Sensor(obstacles, g.r_l),
                      avoidance="body")


@pytest.mark.parametrize("goal_offset", [(-0.03, 0.0, 0.0), (-0.01, 0.02, 0.0), (0.004, 0.0, 0.01),
                                         (0.012, 0.0, 0.0), (0.02, 0.01, -0.01)])
def test_the_tip_field_fades_only_where_the_straight_way_to_the_goal_is_clear(goal_offset) -> None:  # noqa: ANN001
    tip = np.array([0.0, 0.0, 0.1])
    ob = Sphere(np.array([0.05, 0.0, 0.1]), 0.02)  # tip clearance of the tube: 0.03 - 0.015
    goal = tip + np.asarray(goal_offset)
    c = _controller([ob], goal)
    r_o = tuple(float(v) for v in np.array([0.03, 0.0, 0.0]))
    w = c._goal_in_front(r_o, tuple(goal - tip))
    seg = tip + np.linspace(0.0, 1.0, 2001)[:, None] * (goal - tip)[None, :]
    clearance = float(np.min(ob.signed_distance(seg))) - PlantInfo().r
    assert 0.0 <= w <= 1.0
    if w < 1.0:  # faded: the segment keeps the tube GOAL_CLEAR_M clear (the plane bound is conservative)
        assert clearance >= GOAL_CLEAR_M - 1e-12


def test_the_tip_field_is_untouched_outside_the_pd_zone() -> None:
    c = _controller([Sphere(np.array([0.05, 0.0, 0.1]), 0.02)], (-0.2, 0.0, 0.1))
    assert c._goal_in_front((0.03, 0.0, 0.0), (-0.2, 0.0, 0.0)) == 1.0


def test_paired_comparison_and_sign_test_by_hand() -> None:
    rows = []
    for s in range(8):
        rows.append({"seed": s, "controller": "mfi", "avoidance": "body", "success": s < 7})
        rows.append({"seed": s, "controller": "mfi", "avoidance": "tip", "success": s < 2})
    pc = bench.paired(rows, ("body", "mfi"), ("tip", "mfi"))
    assert (pc["both"], pc["a_only"], pc["b_only"], pc["neither"]) == (2, 5, 0, 1)
    assert pc["sign_test_p"] == pytest.approx(2 * 0.5 ** 5)  # exact two-sided binomial
    s = bench.summarise(rows)
    assert s["mode"] == "body" and s["mfi"]["successes"] == 7
    assert s["by_mode"]["tip"]["mfi"]["successes"] == 2
    assert s["comparisons"][0]["a"] == "mfi body" and s["comparisons"][0]["a_only"] == 5
    assert "exact sign test p = 0.0625" in bench.format_summary(s)


def test_a_run_with_contact_is_never_a_success_in_the_summary() -> None:
    rows = [{"seed": 0, "controller": "mfi", "avoidance": "body", "success": False, "collision_part": "body",
             "failure": "body_collision", "reached_all": True}]
    s = bench.summarise(rows)
    assert s["mfi"]["collision_part"] == {"tip": 0, "body": 1} and s["mfi"]["successes"] == 0
    assert bench.failure_cause({"goals_reached": 1, "goals_total": 1, "body_collision": True}) == "body_collision"


def _fake_fmu(names):  # noqa: ANN001, ANN202
    return SimpleNamespace(has=lambda n: n in names, path=SimpleNamespace(name="Fake.fmu"))


def test_resolve_avoidance_defaults_and_errors() -> None:
    from softarm_fmu.sim.run import resolve_avoidance

    full = _fake_fmu({"phi", "length", "J_body"})
    old = _fake_fmu({"phi", "length"})
    assert resolve_avoidance(full, None) == ("body", None)
    mode, note = resolve_avoidance(old, None)
    assert mode == "tip" and "J_body" in note and "\n" not in note
    assert resolve_avoidance(old, "tip") == ("tip", None)
    with pytest.raises(ParameterError, match="J_body"):
        resolve_avoidance(old, "body")
    with pytest.raises(ParameterError, match="avoidance"):
        resolve_avoidance(full, "elbow")


def test_bench_rejects_an_unknown_mode(fmu_paths) -> None:
    with pytest.raises(ParameterError, match="avoidance modes"):
        bench.run_bench([0], fmu_paths[2], progress=False, modes=("elbow",))


def test_body_mode_run_reports_where_it_came_closest(fmu_paths) -> None:
    """metrics of a body-mode run: where it came closest, the body points that avoided."""
    from softarm_fmu.sim.run import execute

    o = execute("fig6", "mfi", fmu=fmu_paths[2], avoidance="body")
    m = o.metrics
    assert m["avoidance"] == "body" and m["collision_part"] in ("none", "tip", "body")
    assert 0.0 <= m["closest_approach_s"] <= max(o.result.rec.length) + 1e-12
    if m["collision_part"] != "none":
        assert not m["success"]
    bp = o.result.rec.channels["body_point"]
    assert bp.shape == (o.result.rec.n, 3)

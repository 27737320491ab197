"""Whole-body avoidance (softarm_fmu.controller.body, Controller(avoidance="body")).

Independent references: the exact clearance kernel softarm_fmu.world.clearance
(tested itself against 1e5-point brute force), the reference model's backbone
(tests/reference_model.py) differentiated by complex step, and the null-space
property J dq = 0 written out.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import pytest

import reference_model as rm
from softarm_fmu.controller import body as B
from softarm_fmu.controller.core import Controller, PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.errors import ParameterError, ScenarioError
from softarm_fmu.world.clearance import arc_clearance
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere
from softarm_fmu.world.scenario import Goal

PLANT = rm.Plant()


def _config(q: np.ndarray) -> tuple[float, float, float, float, float]:
    k = rm.kinematics(q, PLANT)
    return float(q[0]), float(q[1]), float(k["kappa"]), float(k["phi"]), float(k["length"])


def _body_jacobian_cs(q: np.ndarray, n: int = 11) -> np.ndarray:
    """d body[k] / d q (n, 3, 6) by complex step of the reference backbone."""
    out = np.empty((n, 3, 6))
    for j in range(6):
        qc = q.astype(complex)
        qc[j] += 1e-30j
        kv = rm.curvature_vector(qc, PLANT)
        l = rm.arm_length(qc, PLANT)
        pts = np.array([np.array([qc[0], qc[1], 0.0]) + rm.arm_point(kv, l * i / (n - 1)) for i in range(n)])
        out[:, :, j] = np.imag(pts) / 1e-30
    return out


def _point_jacobian_cs(q: np.ndarray, sigma: float) -> np.ndarray:
    out = np.empty((3, 6))
    for j in range(6):
        qc = q.astype(complex)
        qc[j] += 1e-30j
        kv = rm.curvature_vector(qc, PLANT)
        l = rm.arm_length(qc, PLANT)
        out[:, j] = np.imag(np.array([qc[0], qc[1], 0.0]) + rm.arm_point(kv, sigma * l)) / 1e-30
    return out


CONFIGS = [np.array([0.01, -0.02, 0.5, 0.5, 0.5, 1.2e5]),       # straight
           np.array([0.0, 0.0, 0.5, 2.0, 4.0, 1.5e5]),
           np.array([0.05, 0.03, 4.5, 0.2, 1.0, 1.1e5]),
           np.array([-0.1, 0.2, 0.1, 3.9, 0.3, 2.2e5])]
OBSTACLES = [Sphere(np.array([0.03, 0.02, 0.06]), 0.02),
             Sphere(np.array([-0.04, 0.0, 0.16]), 0.03),
             Rectangle(np.array([0.02, -0.03, 0.09]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]),
                       np.array([0.08, 0.05])),
             Box(np.array([0.04, 0.04, 0.02]), np.array([0.03, 0.05, 0.04]))]


@pytest.mark.parametrize("q", CONFIGS)
@pytest.mark.parametrize("ob", OBSTACLES)
def test_closest_arc_point_matches_the_clearance_kernel(q: np.ndarray, ob) -> None:  # noqa: ANN001
    bx, by, kap, phi, l = _config(q)
    s, d = B.closest_on_arc(ob, bx, by, kap, phi, l)
    ref = arc_clearance(bx, by, kap, phi, l, ob)
    assert d == pytest.approx(float(ref.distance), abs=B.GOLDEN_TOL)
    # where the minimum is unique the arc point agrees too (the distance is what matters)
    p = np.array(B.arc_point(bx, by, kap, phi, s))
    assert float(ob.signed_distance(p)) == pytest.approx(d, abs=1e-12)


@pytest.mark.parametrize("q", CONFIGS)
def test_arc_point_is_the_reference_backbone(q: np.ndarray) -> None:
    bx, by, kap, phi, l = _config(q)
    body = rm.kinematics(q, PLANT)["body"]
    pts = np.array([B.arc_point(bx, by, kap, phi, l * i / 10) for i in range(11)])
    np.testing.assert_allclose(pts, body, atol=1e-15)


def test_body_sensor_is_local_and_sorted() -> None:
    q = CONFIGS[1]
    bx, by, kap, phi, l = _config(q)
    sens = B.BodySensor(OBSTACLES, 0.04)
    got = sens.sense(bx, by, kap, phi, l)
    ref = [(m, float(arc_clearance(bx, by, kap, phi, l, ob).distance)) for m, ob in enumerate(OBSTACLES)]
    expect = sorted((m for m, d in ref if abs(d) < 0.04), key=lambda m: abs(ref[m][1]))
    assert [r.index for r in got] == expect
    for r in got:
        assert r.distance == pytest.approx(abs(ref[r.index][1]), abs=1e-9)
        assert r.distance < 0.04


@pytest.mark.parametrize("q", CONFIGS)
def test_jacobian_between_samples_is_the_exact_one_to_interpolation_order(q: np.ndarray) -> None:
    Jb = _body_jacobian_cs(q)
    scale = np.abs(Jb).max(axis=(0, 1))  # per column
    for sigma in (0.0, 0.1, 0.137, 0.5, 0.731, 0.95, 1.0):
        exact = _point_jacobian_cs(q, sigma)
        err = np.abs(B.jacobian_at(Jb, sigma) - exact) / scale
        assert err.max() < 3e-3, (sigma, err.max())
    # exact at the samples
    for k in range(11):
        np.testing.assert_allclose(B.jacobian_at(Jb, k / 10), Jb[k], rtol=0, atol=1e-15)


def test_jacobian_between_samples_is_exact_for_the_straight_arm() -> None:
    q = CONFIGS[0]
    Jb = _body_jacobian_cs(q)
    for sigma in (0.05, 0.33, 0.77):
        np.testing.assert_allclose(B.jacobian_at(Jb, sigma), _point_jacobian_cs(q, sigma), rtol=1e-9, atol=1e-12)


def test_jacobian_at_rejects_bad_input() -> None:
    with pytest.raises(ParameterError):
        B.jacobian_at(np.zeros((11, 3, 5)), 0.5)
    with pytest.raises(ParameterError):
        B.jacobian_at(np.zeros((11, 3, 6)), 1.5)


def test_null_space_correction_keeps_the_tip_velocity_and_moves_the_body_point() -> None:
    q = CONFIGS[1]
    J = rm.jacobian_complex_step(q, PLANT)
    s = np.array([2.0, 2.0, 5.0, 5.0, 5.0, 1.5e5])
    Ji = _point_jacobian_cs(q, 0.4)
    e = np.array([0.01, -0.005, 0.0])
    dq = B.null_space_correction(J, s, Ji, e, mu2=1e-9)
    assert dq is not None
    np.testing.assert_allclose(J @ dq, 0.0, atol=1e-12 * np.abs(dq).max() * 1e3)
    # nearly undamped: the least-squares best in the null space (rank 2: the base moves the shape,
    # the third null direction -- pressure against equal tensions -- moves nothing)
    # (an orthonormal basis of the null space, and a cutoff well above rounding: A's third singular
    # value is ~1e-16 of its first, and a least squares that keeps it returns 1e13-sized noise)
    Z = scipy.linalg.null_space(J * s)
    Az = (Ji * s) @ Z
    w, *_ = np.linalg.lstsq(Az, e, rcond=1e-10)
    np.testing.assert_allclose(Ji @ dq, Az @ w, atol=1e-9)
    assert np.linalg.norm(Ji @ dq - e) < np.linalg.norm(e)


def test_guarded_correction_never_pushes_a_set_point_out_of_the_band() -> None:
    q = CONFIGS[1]
    J = rm.jacobian_complex_step(q, PLANT)
    s = np.array([2.0, 2.0, 5.0, 5.0, 5.0, 1.5e5])
    Ji = _point_jacobian_cs(q, 0.4)
    e = np.array([0.05, -0.02, 0.03])
    lo = [-0.9, -0.9, 0.25, 0.25, 0.25, 1.075e5]
    hi = [0.9, 0.9, 4.75, 4.75, 4.75, 2.425e5]
    dt = 0.02
    for pressure in (1.08e5, 2.42e5, 1.7e5):
        q_cmd = [0.0, 0.0, 0.5, 2.0, 4.0, pressure]
        qdot0 = [0.0] * 6
        dq, alpha, blocked = B.guarded_correction(J, s, Ji, e, q_cmd, qdot0, dt, lo, hi)
        assert dq is not None and 0.0 <= alpha <= 1.0
        np.testing.assert_allclose(J @ dq, 0.0, atol=1e-9 * max(1.0, np.abs(dq).max()))
        for j in range(6):
            u0 = q_cmd[j] + qdot0[j] * dt
            u = u0 + dq[j] * dt
            if lo[j] <= u0 <= hi[j]:
                assert lo[j] - 1e-12 <= u <= hi[j] + 1e-12
            elif u0 > hi[j]:
                assert u <= u0 + 1e-12
            else:
                assert u >= u0 - 1e-12


def test_limit_scale_by_hand() -> None:
    assert B.limit_scale([0.0], [0.0], [10.0], 0.1, [-1.0], [0.5]) == pytest.approx(0.5)
    assert B.limit_scale([0.6], [0.0], [1.0], 0.1, [-1.0], [0.5]) == 0.0
    assert B.limit_scale([0.6], [0.0], [-1.0], 0.1, [-1.0], [0.5]) == 1.0


def _controller(obstacles, avoidance="body", kind="mfi") -> Controller:  # noqa: ANN001
    g = Gains()
    return Controller(g, PlantInfo(), [Goal(np.array([0.2, 0.0, 0.1]))], Sensor(obstacles, g.r_l), kind=kind,
                      avoidance=avoidance)  # type: ignore[arg-type]


def _inputs(q: np.ndarray) -> tuple:
    k = rm.kinematics(q, PLANT)
    return (q, k["x_tip"], rm.jacobian_complex_step(q, PLANT), float(k["kappa"]), float(k["phi"]),
            float(k["length"]), _body_jacobian_cs(q))


def test_body_mode_without_obstacles_sensed_is_tip_mode_step_for_step() -> None:
    far = [Sphere(np.array([1.0, 1.0, 0.1]), 0.02)]
    a, b = _controller(far, "tip"), _controller(far, "body")
    q = CONFIGS[0]
    for c in (a, b):
        c.reset(q, rm.tip_position(q, PLANT))
    for _ in range(20):
        ins = _inputs(q)
        ua = a.step(*ins[:4])
        ub = b.step(*ins)
        np.testing.assert_array_equal(ua, ub)
        q = ua


def test_body_mode_tip_velocity_unchanged_when_only_the_shaft_senses() -> None:
    """An obstacle beside the shaft only (none at the tip nor on the distal half): J qdot is tip mode's."""
    q = CONFIGS[0].copy()  # straight, tip at z = 0.1168
    ob = [Sphere(np.array([0.045, 0.0, 0.03]), 0.01)]  # 35 mm from the shaft's axis at z = 0.03 (sigma ~ 0.26)
    a, b = _controller(ob, "tip"), _controller(ob, "body")
    for c in (a, b):
        c.reset(q, rm.tip_position(q, PLANT))
    ins = _inputs(q)
    a.step(*ins[:4])
    b.step(*ins)
    assert b.body_readings and all(r.s / ins[5] < 0.5 for r in b.body_readings)
    J = ins[2]
    np.testing.assert_allclose(J @ b.qdot, J @ a.qdot, atol=1e-12)
    assert not np.allclose(b.qdot, a.qdot)


def test_body_mode_needs_the_body_inputs() -> None:
    c = _controller([Sphere(np.array([0.045, 0.0, 0.03]), 0.01)])
    q = CONFIGS[0]
    c.reset(q, rm.tip_position(q, PLANT))
    ins = _inputs(q)
    with pytest.raises(ParameterError, match="J_body"):
        c.step(*ins[:4])


def test_a_start_body_inside_an_obstacle_is_a_scenario_error_naming_it() -> None:
    ob = [Sphere(np.array([1.0, 1.0, 0.1]), 0.02), Sphere(np.array([0.01, 0.0, 0.05]), 0.02)]
    c = _controller(ob)
    q = CONFIGS[0]
    c.reset(q, rm.tip_position(q, PLANT))
    with pytest.raises(ScenarioError, match=r"obstacle 1 \(sphere"):
        c.step(*_inputs(q))


def test_unknown_avoidance_mode_is_rejected() -> None:
    with pytest.raises(ParameterError, match="avoidance"):
        _controller([], "elbow")

"""Go-to-goal navigation (eq. 7-11) against the paper's equations written out.

The reference for F_gc builds R_v, R_g with the printed Rodrigues form and
takes log(R) from SciPy; the speed and PD laws are checked against their
formulas and their closed-loop behaviour against the exact solution of the
linear recurrence they define.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.navigation import (geometric_force, go_to_goal_force, pd_stop_force,
                                    speed_force)

RNG = np.random.default_rng(11)
G = Gains()
R_REF = np.array([1.0, 0.0, 0.0])


def _paper_R(r_ref, d):
    d = d / np.linalg.norm(d)
    w = np.cross(r_ref, d)
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return np.eye(3) + W + W @ W / (1.0 + r_ref @ d)


def _paper_F_gc(r_g, xdot, K_omega, r_ref=R_REF):
    R_v, R_g = _paper_R(r_ref, xdot), _paper_R(r_ref, r_g)
    w_e = Rotation.from_matrix(R_g.T @ R_v).as_rotvec()  # log(R_e)
    w_g = -K_omega * w_e
    return np.cross(R_g @ w_g, xdot)


def _units(n):
    v = RNG.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_geometric_force_matches_eq_7_to_9():
    for vd, gd in zip(_units(60), _units(60)):
        if vd @ R_REF < -0.99 or gd @ R_REF < -0.99:
            continue  # the printed form is singular there (tested elsewhere)
        xdot, r_g = 0.025 * vd, 0.2 * gd
        np.testing.assert_allclose(geometric_force(r_g, xdot, 10.0, R_REF),
                                   _paper_F_gc(r_g, xdot, 10.0), atol=1e-12)


def test_geometric_force_is_perpendicular_to_the_velocity_and_turns_it_towards_the_goal():
    dt = 0.02
    for vd, gd in zip(_units(100), _units(100)):
        xdot, r_g = 0.025 * vd, 0.3 * gd
        F = np.array(geometric_force(r_g, xdot, 10.0, R_REF))
        assert abs(F @ xdot) < 1e-15
        ang = np.arccos(np.clip(vd @ gd, -1, 1))
        if 0.05 < ang < np.pi - 0.05:
            new = xdot + F * dt
            ang_new = np.arccos(np.clip(new @ gd / np.linalg.norm(new), -1, 1))
            assert ang_new < ang


def test_geometric_force_small_angle_magnitude_and_plane():
    # v, g and r_ref coplanar (horizontal): F_gc is horizontal, |F| = K_omega theta |v|
    for th in (1e-6, 1e-3, 0.1, 0.5):
        xdot = 0.025 * np.array([np.cos(0.3), np.sin(0.3), 0.0])
        r_g = np.array([np.cos(0.3 + th), np.sin(0.3 + th), 0.0])
        F = np.array(geometric_force(r_g, xdot, 10.0, R_REF))
        assert abs(F[2]) < 1e-17
        assert np.linalg.norm(F) == pytest.approx(10.0 * th * 0.025, rel=1e-9)
        assert np.cross(xdot, F)[2] > 0  # turns counter-clockwise, towards the goal


def test_geometric_force_antiparallel_and_antipodal_cases_are_finite():
    cases = [
        (np.array([-1.0, 0, 0]), np.array([1.0, 0, 0])),   # moving away from the goal
        (np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])),   # goal along -r_ref
        (np.array([-1.0, 0, 0]), np.array([-1.0, 0, 0])),  # both along -r_ref
        (np.array([0, 0, 1.0]), np.array([0, 0, -1.0])),
    ]
    for v, g in cases:
        F = np.array(geometric_force(g, 0.025 * v, 10.0, R_REF))
        assert np.all(np.isfinite(F))
        assert abs(F @ v) < 1e-15


def test_geometric_force_zero_cases():
    assert geometric_force((0.1, 0, 0), (0, 0, 0), 10.0, R_REF) == (0.0, 0.0, 0.0)
    assert geometric_force((0, 0, 0), (0.02, 0, 0), 10.0, R_REF) == (0.0, 0.0, 0.0)
    # aligned: no turn
    assert np.linalg.norm(geometric_force((0.3, 0.1, 0), (0.03, 0.01, 0), 10.0, R_REF)) < 1e-15


def test_speed_force_eq_10():
    r_g = np.array([0.1, -0.2, 0.05])
    # |v| = 0: d = r_g/|r_g|
    np.testing.assert_allclose(speed_force(r_g, (0, 0, 0), 50.0, 0.025),
                               50.0 * 0.025 * r_g / np.linalg.norm(r_g), atol=1e-15)
    for v in _units(20):
        for s in (0.01, 0.025, 0.05):
            np.testing.assert_allclose(speed_force(r_g, s * v, 50.0, 0.025),
                                       -50.0 * (s - 0.025) * v, atol=1e-15)
    assert speed_force((0, 0, 0), (0, 0, 0), 50.0, 0.025) == (0.0, 0.0, 0.0)


def test_speed_controller_is_deadbeat_with_table1_gains():
    # K_v dt = 1: one step from any speed lands on v_d along the current direction
    for v in _units(10):
        for s in (0.0, 0.01, 0.1):
            xdot = s * v
            new = xdot + np.array(speed_force(v, xdot, G.K_v, G.v_d)) * G.dt
            assert np.linalg.norm(new) == pytest.approx(G.v_d, rel=1e-12)


def test_pd_stop_force_formula():
    r_g, xdot = np.array([0.01, -0.02, 0.03]), np.array([0.001, 0.002, -0.004])
    np.testing.assert_allclose(pd_stop_force(r_g, xdot, 6.0, 4.5), 6.0 * r_g - 4.5 * xdot, atol=0)


def test_go_to_goal_switches_at_r_gl():
    kw = dict(K_omega=G.K_omega, K_v=G.K_v, v_d=G.v_d, r_gl=G.r_gl, K_P=G.K_P, K_D=G.K_D, r_ref=R_REF)
    xdot = np.array([0.02, 0.01, 0.0])
    inside = np.array([G.r_gl * 0.999, 0, 0])
    outside = np.array([G.r_gl, 0, 0])
    np.testing.assert_allclose(go_to_goal_force(inside, xdot, **kw), pd_stop_force(inside, xdot, G.K_P, G.K_D))
    ref = np.add(geometric_force(outside, xdot, G.K_omega, R_REF), speed_force(outside, xdot, G.K_v, G.v_d))
    np.testing.assert_allclose(go_to_goal_force(outside, xdot, **kw), ref)


def test_pd_stop_closed_loop_matches_the_linear_recurrence_and_stops_at_the_goal():
    # ideal kinematics: x <- x + xdot_new dt, xdot_new = xdot + F_pd dt (controller order)
    dt, KP, KD = G.dt, G.K_P, G.K_D
    x_g = np.array([0.2, 0.1, 0.12])
    x = x_g - np.array([G.r_gl * 0.99, 0, 0])
    xdot = np.array([G.v_d, 0, 0])
    # the recurrence in error coordinates e = x - x_g: [e, v]_{k+1} = A [e, v]_k
    A = np.array([[1 - KP * dt * dt, dt - KD * dt * dt], [-KP * dt, 1 - KD * dt]])
    s = np.array([x[0] - x_g[0], xdot[0]])
    for k in range(1, 301):
        xdot = xdot + np.array(pd_stop_force(x_g - x, xdot, KP, KD)) * dt
        x = x + xdot * dt
        if k in (10, 100, 300):
            ref = np.linalg.matrix_power(A, k) @ s
            assert x[0] - x_g[0] == pytest.approx(ref[0], abs=1e-15)
            assert xdot[0] == pytest.approx(ref[1], abs=1e-15)
    assert np.all(np.abs(np.linalg.eigvals(A)) < 1)
    assert np.linalg.norm(x - x_g) < 1e-4 and np.linalg.norm(xdot) < 1e-4

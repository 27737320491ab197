"""Avoidance fields (eq. 12-13 and the electric-field baseline).

References: eq. 12-13 written out with NumPy cross products; the one-step
turn of :func:`mfi_turn` against a fine numerical integration of eq. 13
(SciPy ``solve_ivp``) with the obstacle point fixed; the baseline against its
formula.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softarm_fmu.controller import avoidance as A

RNG = np.random.default_rng(3)
C, R_L, DT = 1.5, 0.04, 0.02


def _units(n):
    v = RNG.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _paper_F_o(r_o, xdot, c=C):
    v = np.linalg.norm(xdot)
    l_a = xdot / v
    l_o = l_a - (l_a @ r_o) * r_o / (r_o @ r_o)                       # eq. 12
    return c * np.cross(l_a, np.cross(l_o, l_a)) * v / np.linalg.norm(r_o)  # eq. 13


def test_mfi_force_matches_eq_12_13_outside_the_head_on_cone():
    n = 0
    for rd, vd in zip(_units(200), _units(200)):
        r_o, xdot = 0.03 * rd, 0.025 * vd
        l_o = vd - (vd @ rd) * rd
        if np.linalg.norm(l_o) < A.LO_MIN and vd @ rd > 0:
            continue
        n += 1
        np.testing.assert_allclose(A.mfi_force(r_o, xdot, (0.1, 0, 0), C, R_L), _paper_F_o(r_o, xdot),
                                   atol=1e-14)
    assert n > 150


def test_mfi_force_is_perpendicular_to_the_motion_and_never_repulsive_along_it():
    for rd, vd, gd in zip(_units(200), _units(200), _units(200)):
        xdot = 0.025 * vd
        F = np.array(A.mfi_force(0.02 * rd, xdot, gd, C, R_L))
        assert abs(F @ xdot) < 1e-15


def test_mfi_force_magnitude_is_c_v_sin_cos_over_rho():
    # heading at angle d to the tangent plane: |F_o| = c v sin d cos d / rho
    n = np.array([1.0, 0, 0])
    for d in (0.1, 0.5, 1.0, 1.4):
        l_a = np.array([np.sin(d), np.cos(d), 0.0])
        F = A.mfi_force(0.03 * n, 0.025 * l_a, (1, 0, 0), C, R_L)
        assert np.linalg.norm(F) == pytest.approx(C * 0.025 * np.sin(d) * np.cos(d) / 0.03, rel=1e-12)


def test_mfi_force_vanishes_beyond_range_without_velocity_or_sensing():
    assert A.mfi_force(None, (0.02, 0, 0), (1, 0, 0), C, R_L) == (0.0, 0.0, 0.0)
    assert A.mfi_force((R_L, 0, 0), (0.02, 0.01, 0), (1, 0, 0), C, R_L) == (0.0, 0.0, 0.0)
    assert A.mfi_force((0.02, 0, 0), (0, 0, 0), (1, 0, 0), C, R_L) == (0.0, 0.0, 0.0)
    assert A.mfi_force((0, 0, 0), (0.02, 0, 0), (1, 0, 0), C, R_L) == (0.0, 0.0, 0.0)


def test_head_on_current_uses_the_goal_projected_on_the_tangent_plane():
    r_o = np.array([0.03, 0, 0])          # surface straight ahead (+x)
    xdot = np.array([0.025, 0, 0])        # heading straight at it: eq. 12 gives l_o = 0
    assert np.linalg.norm(_paper_F_o(r_o, xdot)) < 1e-18
    r_g = np.array([0.1, 0.0, 0.05])      # goal behind, above
    F = np.array(A.mfi_force(r_o, xdot, r_g, C, R_L))
    assert np.linalg.norm(F) > 0.1 * C * 0.025 * A.LO_MIN / 0.03
    assert abs(F @ r_o) < 1e-15                     # in the tangent plane
    np.testing.assert_allclose(F / np.linalg.norm(F), [0, 0, 1], atol=1e-12)  # towards the goal's side


def test_head_on_with_the_goal_straight_behind_uses_the_fixed_perpendicular():
    r_o = np.array([0.03, 0, 0])
    xdot = np.array([0.025, 0, 0])
    F = np.array(A.mfi_force(r_o, xdot, (0.2, 0, 0), C, R_L))
    p = np.cross([0, 0, 1.0], r_o / 0.03)       # e_z x n = +y
    np.testing.assert_allclose(F / np.linalg.norm(F), p, atol=1e-12)
    # vertical surface normal: e_y x n
    F2 = np.array(A.mfi_force((0, 0, -0.03), (0, 0, -0.025), (0, 0, -0.2), C, R_L))
    np.testing.assert_allclose(F2 / np.linalg.norm(F2), np.cross([0, 1.0, 0], [0, 0, -1.0]), atol=1e-12)


def test_head_on_current_is_continuous_at_the_cone_border():
    r_o = np.array([0.03, 0, 0])
    for gd in _units(5):
        d = np.arcsin(A.LO_MIN)                 # |l_o| = LO_MIN exactly
        l_a = np.array([np.cos(d), np.sin(d), 0.0])
        inside = A.magnetic_current(l_a * (1 + 1e-12) / np.linalg.norm(l_a * (1 + 1e-12)), r_o, gd)
        just_in = A.magnetic_current(np.array([np.cos(d + 1e-9), np.sin(d - 1e-9), 0]) /
                                     np.linalg.norm([np.cos(d + 1e-9), np.sin(d - 1e-9), 0]), r_o, gd)
        np.testing.assert_allclose(just_in, inside, atol=1e-7)


def test_moving_straight_away_needs_no_current():
    lo = A.magnetic_current((-1.0, 0, 0), (0.03, 0, 0), (0.2, 0, 0))
    assert np.linalg.norm(lo) < 1e-15


# ------------------------------------------------------------ one-step turn
def _integrate_eq13(r_o, xdot, c, T):
    sol = solve_ivp(lambda t, x: _paper_F_o(r_o, x, c), (0, T), xdot, rtol=1e-12, atol=1e-15)
    return sol.y[:, -1]


def test_mfi_turn_is_the_exact_solution_of_eq_13_over_one_step():
    n = 0
    for rd, vd in zip(_units(40), _units(40)):
        r_o, xdot = 0.025 * rd, 0.025 * vd
        s = vd @ rd
        if s <= 0 or np.linalg.norm(vd - s * rd) < 0.2:
            continue  # approaching and outside the head-on cone (where eq. 13 is used as is)
        n += 1
        got = np.array(A.mfi_turn(r_o, xdot, (1, 0, 0), C, R_L, DT))
        ref = _integrate_eq13(r_o, xdot, C, DT)
        np.testing.assert_allclose(got, ref, atol=1e-10)
    assert n > 5


def test_mfi_turn_agrees_with_the_explicit_step_to_first_order():
    r_o, xdot = np.array([0.03, 0.0, 0.0]), 0.025 * np.array([0.6, 0.8, 0.0])
    errs = []
    for dt in (1e-3, 1e-4, 1e-5):
        got = np.array(A.mfi_turn(r_o, xdot, (1, 0, 0), C, R_L, dt))
        expl = xdot + np.array(A.mfi_force(r_o, xdot, (1, 0, 0), C, R_L)) * dt
        errs.append(np.linalg.norm(got - expl))
    assert errs[1] / errs[0] == pytest.approx(0.01, rel=0.05)  # O(dt^2)
    assert errs[2] / errs[1] == pytest.approx(0.01, rel=0.05)


def test_mfi_turn_keeps_the_speed_and_never_overshoots_the_tangent_plane():
    for rd, vd in zip(_units(300), _units(300)):
        for rho in (0.039, 0.02, 0.005, 0.0005):
            r_o, xdot = rho * rd, 0.025 * vd
            new = np.array(A.mfi_turn(r_o, xdot, (0.1, 0.02, 0), C, R_L, DT))
            assert np.linalg.norm(new) == pytest.approx(0.025, rel=1e-12)
            before, after = xdot @ rd, new @ rd
            if before > 0:
                assert -1e-15 <= after <= before + 1e-15  # turned towards the tangent, not past it
            else:
                np.testing.assert_array_equal(new, xdot)  # approach only: leaving is left alone


def test_mfi_turn_as_printed_also_acts_when_leaving():
    r_o, xdot = np.array([0.03, 0, 0]), 0.025 * np.array([-0.6, 0.8, 0.0])
    new = np.array(A.mfi_turn(r_o, xdot, (0, 1, 0), C, R_L, DT, approach_only=False))
    ref = _integrate_eq13(r_o, xdot, C, DT)
    np.testing.assert_allclose(new, ref, atol=1e-10)
    assert not np.allclose(new, xdot)


def test_mfi_turn_head_on_turns_away_from_a_collision():
    r_o, xdot = np.array([0.039, 0, 0]), np.array([0.025, 0, 0])
    new = np.array(A.mfi_turn(r_o, xdot, (0.2, 0, 0), C, R_L, DT))
    assert new[0] < 0.025 and new[1] > 0 and abs(new[2]) < 1e-18


def test_mfi_turn_identity_cases():
    x = (0.02, 0.01, 0.0)
    assert A.mfi_turn(None, x, (1, 0, 0), C, R_L, DT) == x
    assert A.mfi_turn((0.05, 0, 0), x, (1, 0, 0), C, R_L, DT) == x
    assert A.mfi_turn((0.02, 0, 0), (0, 0, 0), (1, 0, 0), C, R_L, DT) == (0, 0, 0)


# ----------------------------------------------------------- EFP baseline
def test_efp_force_formula_direction_and_range():
    c_e = 2e-5
    for rd in _units(50):
        for rho in (0.035, 0.02, 0.012):
            r_o = rho * rd
            F = np.array(A.efp_force(r_o, c_e, R_L))
            ref = -c_e * (1 / rho - 1 / R_L) * r_o / rho ** 3
            np.testing.assert_allclose(F, ref, rtol=1e-12)
            assert F @ r_o < 0  # repulsive
    assert A.efp_force(None, c_e, R_L) == (0.0, 0.0, 0.0)
    assert A.efp_force((R_L, 0, 0), c_e, R_L) == (0.0, 0.0, 0.0)
    # continuous at r_l
    assert np.linalg.norm(A.efp_force((R_L * (1 - 1e-9), 0, 0), c_e, R_L)) < 1e-6


def test_efp_force_cap():
    F = np.array(A.efp_force((0.001, 0, 0), 2e-5, R_L, max_norm=5.0))
    np.testing.assert_allclose(F, [-5.0, 0, 0], rtol=1e-12)
    F = np.array(A.efp_force((0.03, 0, 0), 2e-5, R_L, max_norm=5.0))  # below the cap: untouched
    np.testing.assert_allclose(F, A.efp_force((0.03, 0, 0), 2e-5, R_L), rtol=0)


# ------------------------------------------------------- clearance of the arm's tube (radius)
R_ARM = 0.015


def _scaled_clearance(rho, radius, r_l=R_L):
    """Reference: the tube's clearance rho - radius, stretched so [radius, r_l] -> [0, r_l]."""
    return max((rho - radius) / (r_l - radius) * r_l, A.RHO_MIN)


def test_clearance_is_the_distance_minus_the_radius_scaled_to_the_range():
    for rho in (0.0151, 0.02, 0.0275, 0.039):
        d = A.clearance(rho, R_ARM, R_L)
        assert d == pytest.approx((rho - R_ARM) * 0.04 / 0.025, rel=1e-12)
    assert A.clearance(R_ARM, R_ARM, R_L) == A.RHO_MIN         # tube touching: floored
    assert A.clearance(0.01, R_ARM, R_L) == A.RHO_MIN          # tube inside: floored
    assert A.clearance(R_L, R_ARM, R_L) == pytest.approx(R_L, rel=1e-12)  # range edge unchanged
    assert A.clearance(0.02, 0.0, R_L) == 0.02                 # radius 0: the paper's |r_o|
    for bad in (R_L, 0.05, -0.001):
        with pytest.raises(A.ParameterError, match="clearance radius"):
            A.clearance(0.02, bad, R_L)


def test_mfi_force_with_radius_is_eq_13_with_the_clearance_for_the_distance():
    for rd, vd in zip(_units(100), _units(100)):
        rho = RNG.uniform(0.016, 0.039)
        r_o, xdot = rho * rd, 0.025 * vd
        if np.linalg.norm(np.cross(vd, rd)) < 0.1:
            continue  # head-on cone: tested above
        ref = _paper_F_o(r_o, xdot) * rho / _scaled_clearance(rho, R_ARM)
        got = np.array(A.mfi_force(r_o, xdot, (0.1, 0, 0), C, R_L, radius=R_ARM))
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
        # equivalently c' v / (|r_o| - r) with c' = c (1 - r / r_l)
        ref2 = _paper_F_o(r_o, xdot, c=C * (1 - R_ARM / R_L)) * rho / (rho - R_ARM)
        np.testing.assert_allclose(got, ref2, rtol=1e-10, atol=1e-15)


def test_mfi_turn_with_radius_turns_at_the_clearance_rate():
    # tan(d) shrinks by exp(-c dt / d_clear) per step (closed form of eq. 13)
    r_o = np.array([0.025, 0.0, 0.0])
    xdot = 0.025 * np.array([np.sin(0.6), np.cos(0.6), 0.0])
    new = np.array(A.mfi_turn(r_o, xdot, (0, 1, 0), C, R_L, DT, radius=R_ARM))
    tan0 = xdot[0] / xdot[1]
    tan1 = new[0] / new[1]
    assert tan1 == pytest.approx(tan0 * np.exp(-C * DT / _scaled_clearance(0.025, R_ARM)), rel=1e-12)
    assert np.linalg.norm(new) == pytest.approx(0.025, rel=1e-12)


def test_efp_force_with_radius_uses_the_clearance_and_still_vanishes_at_r_l():
    c_e = 2e-5
    for rd in _units(50):
        rho = RNG.uniform(0.016, 0.039)
        d = _scaled_clearance(rho, R_ARM)
        ref = -c_e * (1 / d - 1 / R_L) / d ** 2 * rd
        np.testing.assert_allclose(A.efp_force(rho * rd, c_e, R_L, radius=R_ARM), ref, rtol=1e-12)
    assert np.linalg.norm(A.efp_force((R_L * (1 - 1e-9), 0, 0), c_e, R_L, radius=R_ARM)) < 1e-5
    # at the tube's surface the field is the capped maximum
    F = np.array(A.efp_force((R_ARM, 0, 0), c_e, R_L, max_norm=5.0, radius=R_ARM))
    np.testing.assert_allclose(F, (-5.0, 0, 0), rtol=1e-12)


def _pass_sphere(radius, kind="mfi", steps=900):
    """Kinematic tip (x <- x + xdot dt) under go-to-goal + avoidance past a sphere on its way.

    Returns the smallest distance of the tip point from the sphere's surface.
    """
    from softarm_fmu.controller.gains import Gains
    from softarm_fmu.controller.navigation import go_to_goal_force
    from softarm_fmu.world.obstacles import Sphere
    from softarm_fmu.controller.sensor import Sensor

    g = Gains()
    nav = dict(K_omega=g.K_omega, K_v=g.K_v, v_d=g.v_d, r_gl=g.r_gl, K_P=g.K_P, K_D=g.K_D, r_ref=g.r_ref)
    sphere = Sphere([0.15, 0.01, 0.1], 0.08)  # 1 cm off the straight way, the goal 4 cm behind it
    sensor = Sensor([sphere], g.r_l)
    x, xd, goal = np.array([0.0, 0.0, 0.1]), np.zeros(3), np.array([0.27, 0.0, 0.1])
    best = np.inf
    for _ in range(steps):
        r_g = goal - x
        xd = xd + np.array(go_to_goal_force(r_g, xd, **nav)) * g.dt
        r_o = sensor.sense_xyz(*x)
        if r_o is not None:
            if kind == "mfi":
                xd = np.array(A.mfi_turn(r_o, xd, r_g, g.c, g.r_l, g.dt, radius=radius))
            else:
                xd = xd + np.array(A.efp_force(r_o, g.c_e, g.r_l, A.EFP_CAP * g.K_v * g.v_d,
                                               radius=radius)) * g.dt
        x = x + xd * g.dt
        best = min(best, float(sphere.signed_distance(x[None, :])[0]))
    assert np.linalg.norm(x - goal) < 0.01  # passed the sphere and arrived
    return best


@pytest.mark.parametrize("kind", ["mfi", "efp"])
def test_a_tube_following_the_field_past_a_sphere_keeps_its_surface_clear(kind):
    # with the tube's radius the tip's ball of radius r stays outside the sphere, with more room
    # than the point-tip field leaves (the closed-loop case where the point tip fails is in
    # test_controller_degenerate.py)
    tube, point = _pass_sphere(R_ARM, kind), _pass_sphere(0.0, kind)
    assert tube - R_ARM >= 0.0
    assert tube > point + 0.002

"""Redundancy resolution and null-space targets (eq. 14-18).

References: ``numpy.linalg.pinv`` for the scaled pseudo-inverse, the
projector identities, the arc geometry behind eq. 17 and eq. 4-5 written out
for the pressure target.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.controller import redundancy as Rd
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT, TABLE1

sys.path.insert(0, str(Path(__file__).parent))
import reference_model as ref  # noqa: E402  (independent plant transcription, tests only)

RNG = np.random.default_rng(5)
S = np.array(Q_MAX_DEFAULT) - np.array(Q_MIN_DEFAULT)
S2 = (S * S).tolist()


def _random_q(n):
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    return lo + (hi - lo) * RNG.uniform(0.05, 0.95, size=(n, 6))


def _jacobians(n):
    """Plant Jacobians (complex-step reference) at random configurations, plus the straight start."""
    qs = list(_random_q(n)) + [np.array([0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5])]
    return [ref.jacobian_complex_step(q) for q in qs]


def _reference_qdot(J, xdot, z, lam):
    Jp = np.diag(S) @ np.linalg.pinv(J @ np.diag(S))
    return Jp @ xdot + lam * (np.eye(6) - Jp @ J) @ z


def test_resolve_matches_the_scaled_pinv_reference_and_reproduces_xdot():
    for J in _jacobians(30):
        xdot = RNG.normal(size=3) * 0.02
        z = RNG.normal(size=6) * S * 0.1
        for lam in (0.0, 0.5, 1.0):
            qdot = np.array(Rd.resolve(J.tolist(), S2, xdot, z, lam))
            np.testing.assert_allclose(qdot, _reference_qdot(J, xdot, z, lam),
                                       rtol=1e-9, atol=1e-12 * np.max(np.abs(S)))
            np.testing.assert_allclose(J @ qdot, xdot, rtol=0, atol=1e-12)  # J qdot = xdot


def test_null_space_projector_is_annihilated_by_J_and_idempotent():
    for J in _jacobians(20):
        Jp = Rd.scaled_pinv(J, S)
        N = np.eye(6) - Jp @ J
        np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)
        np.testing.assert_allclose(N @ N, N, atol=1e-9 * np.max(np.abs(N)))
        np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-12)
        # oblique in q, orthogonal in q / S
        Ns = np.diag(1 / S) @ N @ np.diag(S)
        np.testing.assert_allclose(Ns, Ns.T, atol=1e-9)


def test_task_part_is_the_minimum_norm_solution_in_range_fractions():
    for J in _jacobians(10):
        xdot = RNG.normal(size=3) * 0.02
        qdot = np.array(Rd.resolve(J.tolist(), S2, xdot, [0.0] * 6, 0.0))
        y = np.linalg.lstsq(J @ np.diag(S), xdot, rcond=None)[0]
        np.testing.assert_allclose(qdot / S, y, rtol=1e-9, atol=1e-15)


def test_pressure_is_used_for_vertical_motion_thanks_to_the_scaling():
    J = ref.jacobian_complex_step(np.array([0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]))
    qdot = np.array(Rd.resolve(J.tolist(), S2, [0, 0, 0.025], [0.0] * 6, 0.0))
    # dz/dp = l0/E: pressure alone would need 0.025 E / l0 Pa/s
    assert qdot[5] == pytest.approx(0.025 * TABLE1["E"] / TABLE1["l0"], rel=0.02)
    # the unscaled pseudo-inverse of the paper would hardly use it
    unscaled = np.linalg.pinv(J) @ [0, 0, 0.025]
    assert unscaled[5] < 1e-3 * qdot[5]


def test_near_singular_jacobian_is_damped_and_finite():
    J = np.zeros((3, 6))
    J[0, 0] = J[1, 1] = 1.0
    J[2, 5] = 1e-12  # z almost unreachable
    qdot = np.array(Rd.resolve(J.tolist(), S2, [0.01, 0.0, 0.01], [0.0] * 6, 1.0))
    assert np.all(np.isfinite(qdot))
    # damping mu^2 <= EPS_M on the diagonal of J S^2 J^T (= 4 for the base rows): x within 1e-4 relative
    assert qdot[0] == pytest.approx(0.01, rel=Rd.EPS_M / 4 * 1.01)
    assert abs(qdot[5]) * S[5] ** -1 < 1e3  # bounded in range fractions per second


# ------------------------------------------------------------------ targets
def test_base_target_eq_15():
    x_g = (0.3, -0.2, 0.12)
    xb, yb, d = Rd.base_target(0.0, 0.1, x_g, 0.09)
    r = np.array([0.0 - 0.3, 0.1 + 0.2])
    np.testing.assert_allclose([xb, yb], 0.09 * r / np.linalg.norm(r) + np.array(x_g[:2]), atol=1e-15)
    assert math.hypot(xb - x_g[0], yb - x_g[1]) == pytest.approx(0.09, rel=1e-15)
    # base (nearly) straight below the goal: keeps the previous direction
    for off in (0.0, 1e-6, 0.999 * Rd.BASE_FREEZE):
        xb, yb, d2 = Rd.base_target(0.3 + off, -0.2, x_g, 0.09, previous=(0.0, 1.0))
        assert d2 == (0.0, 1.0) and (xb, yb) == pytest.approx((0.3, -0.11))
    xb, yb, d2 = Rd.base_target(0.3 + 1.001 * Rd.BASE_FREEZE, -0.2, x_g, 0.09, previous=(0.0, 1.0))
    assert d2 == pytest.approx((1.0, 0.0))


def test_target_length_is_the_arc_over_the_chord():
    for kappa in (1e-9, 1e-3, 0.5, 5.0, 12.0):
        for chord in (0.05, 0.12, 0.2):
            l_T = Rd.target_length(kappa, chord)
            if kappa * chord / 2 <= 1:
                # an arc of curvature kappa and length l_T spans the chord 2 sin(kappa l/2)/kappa
                assert 2 * math.sin(kappa * l_T / 2) / kappa == pytest.approx(chord, rel=1e-9)
            else:
                assert l_T == pytest.approx(math.pi / kappa)  # clamped: a half circle
    assert Rd.target_length(0.0, 0.13) == 0.13
    # the small-curvature series joins the exact branch
    x = 1e-4 / 0.13
    assert Rd.target_length(x * 0.999, 0.13) == pytest.approx(Rd.target_length(x * 1.001, 0.13), rel=1e-12)


def test_pressure_target_gives_the_target_length_through_eq_4_5():
    r, E, p0, l0 = TABLE1["r"], TABLE1["E"], TABLE1["p0"], TABLE1["l0"]
    A = math.pi * r * r
    for f_sum in (0.0, 1.5, 7.5, 12.0):
        for l_T in (0.08, 0.117, 0.2):
            p_T = Rd.target_pressure(f_sum, l_T, r, E, p0, l0)
            F_tot = (p_T - p0) * A - f_sum          # eq. 4
            l = l0 * (1 + F_tot / (E * A))           # eq. 5
            assert l == pytest.approx(l_T, rel=1e-12)
            q = np.array([0, 0, f_sum / 3, f_sum / 3, f_sum / 3, p_T])
            assert float(ref.arm_length(q, ref.Plant())) == pytest.approx(l_T, rel=1e-12)


def test_targets_vector_and_clamping():
    lo, hi = Rd.target_bounds(Q_MIN_DEFAULT, Q_MAX_DEFAULT)
    np.testing.assert_allclose(lo, np.array(Q_MIN_DEFAULT) + 0.05 * S)
    np.testing.assert_allclose(hi, np.array(Q_MAX_DEFAULT) - 0.05 * S)
    pl = dict(r=TABLE1["r"], E=TABLE1["E"], p0=TABLE1["p0"], l0=TABLE1["l0"])
    q = [0.0, 0.0, 1.0, 2.0, 3.0, 1.3e5]
    x_g = (0.2, 0.0, 0.12)
    qT = Rd.targets(q, x_g, 3.0, f_min=0.0, f_max=5.0, lo=lo, hi=hi, **pl)
    assert qT[0:2] == pytest.approx([0.2 - 0.09, 0.0])
    assert qT[2:5] == [2.5, 2.5, 2.5]
    chord = math.hypot(0.09, 0.12)
    l_T = 2 / 3.0 * math.asin(3.0 * chord / 2)
    assert qT[5] == pytest.approx(Rd.target_pressure(6.0, l_T, **pl))
    # an unreachable-high goal: the pressure target is clamped inside the range
    qT = Rd.targets(q, (0.2, 0.0, 0.6), 0.0, f_min=0.0, f_max=5.0, lo=lo, hi=hi, **pl)
    assert qT[5] == pytest.approx(hi[5])
    # a base target beyond the base range is clamped too
    qT = Rd.targets([0, 0, 1, 1, 1, 1.2e5], (1.5, 0.0, 0.1), 0.0, f_min=0.0, f_max=5.0, lo=lo, hi=hi, **pl)
    assert qT[0] == pytest.approx(hi[0])


def test_target_state_remembers_the_base_direction():
    st = Rd.TargetState()
    lo, hi = Rd.target_bounds(Q_MIN_DEFAULT, Q_MAX_DEFAULT)
    pl = dict(r=TABLE1["r"], E=TABLE1["E"], p0=TABLE1["p0"], l0=TABLE1["l0"], f_min=0.0, f_max=5.0,
              lo=lo, hi=hi)
    Rd.targets([0.0, 0.1, 1, 1, 1, 1.2e5], (0.0, 0.0, 0.1), 0.0, state=st, **pl)
    assert st.direction == pytest.approx((0.0, 1.0))
    qT = Rd.targets([0.0, 0.0, 1, 1, 1, 1.2e5], (0.0, 0.0, 0.1), 0.0, state=st, **pl)
    assert qT[:2] == pytest.approx([0.0, 0.09])


# ------------------------------------------------------- tendon target (length floor)
def _mid_length(p_cmd):
    """Eq. 4-5 (reference model): the length the set-point asks for with the tendons at 2.5 N."""
    return float(ref.arm_length(np.array([0, 0, 2.5, 2.5, 2.5, p_cmd]), ref.Plant()))


def test_tendon_target_is_the_mid_value_while_the_pressure_set_point_is_in_range():
    lo, hi = Rd.target_bounds(Q_MIN_DEFAULT, Q_MAX_DEFAULT)
    r = TABLE1["r"]
    assert Rd.tendon_target(0.0, 5.0, r, lo[5], hi[5], None) == 2.5
    for p_cmd in np.linspace(lo[5], hi[5], 41):
        assert Rd.tendon_target(0.0, 5.0, r, lo[5], hi[5], float(p_cmd)) == 2.5


def test_tendon_target_makes_the_set_points_length_with_the_pressure_in_range():
    """Independent reference: eq. 4-5 written out (``reference_model.arm_length``).

    For a set-point ``p_cmd`` outside ``[p_lo, p_hi]`` the tendon target with the pressure at
    the nearest bound makes the length that ``p_cmd`` with the mid-value tensions asks for,
    whenever some equal tension in the tendon target range can make it; otherwise the target
    (clamped by :func:`targets`) is the bound closest to it, and no tension in the range does
    better (brute force over the range).
    """
    lo, hi = Rd.target_bounds(Q_MIN_DEFAULT, Q_MAX_DEFAULT)
    pl = dict(r=TABLE1["r"], E=TABLE1["E"], p0=TABLE1["p0"], l0=TABLE1["l0"])
    plant = ref.Plant()
    f_grid = np.linspace(lo[2], hi[2], 2001)
    n_exact = n_clamped = 0
    for p_cmd in np.concatenate([np.linspace(0.8e5, lo[5], 60, endpoint=False),
                                 np.linspace(hi[5], 2.8e5, 60)[1:]]):
        p_b = min(max(p_cmd, lo[5]), hi[5])
        want = _mid_length(p_cmd)
        f_T = Rd.tendon_target(0.0, 5.0, pl["r"], lo[5], hi[5], float(p_cmd))
        qT = Rd.targets([0.0, 0.0, 2.5, 2.5, 2.5, p_cmd], (0.2, 0.0, 0.12), 3.0, f_min=0.0, f_max=5.0,
                        lo=lo, hi=hi, p_cmd=float(p_cmd), **pl)
        assert qT[2] == qT[3] == qT[4] == pytest.approx(min(max(f_T, lo[2]), hi[2]), rel=1e-15)
        lengths = ref.arm_length(np.stack([np.zeros_like(f_grid)] * 2 + [f_grid] * 3
                                          + [np.full_like(f_grid, p_b)], axis=-1), plant)
        got = float(ref.arm_length(np.array([0, 0, qT[2], qT[3], qT[4], p_b]), plant))
        if lengths.min() <= want <= lengths.max():  # some tension in range makes it
            assert got == pytest.approx(want, rel=1e-12)
            n_exact += 1
        else:                                        # none does: the closest one
            assert abs(got - want) == pytest.approx(np.min(np.abs(lengths - want)), rel=1e-9, abs=1e-12)
            n_clamped += 1
    assert n_exact > 30 and n_clamped > 30  # both branches exercised


def test_tendon_target_lets_the_arm_below_the_mid_value_length_floor():
    """The defect: at p_min with 2.5 N the arm is 74.1 mm (73.6 mm with the measured ~2.53 N)."""
    lo, hi = Rd.target_bounds(Q_MIN_DEFAULT, Q_MAX_DEFAULT)
    plant = ref.Plant()
    floor = float(ref.arm_length(np.array([0, 0, 2.5, 2.5, 2.5, Q_MIN_DEFAULT[5]]), plant))
    assert floor == pytest.approx(0.0741, abs=1e-4)
    f_T = Rd.tendon_target(0.0, 5.0, TABLE1["r"], lo[5], hi[5], 0.85e5)  # the anti-windup floor
    f_T = min(f_T, hi[2])
    shortest = float(ref.arm_length(np.array([0, 0, f_T, f_T, f_T, Q_MIN_DEFAULT[5]]), plant))
    assert f_T == hi[2] and shortest < floor - 0.01

"""Rotation helpers of the controller against independent references.

References: NumPy cross products, SciPy's ``Rotation`` (rotation vectors and
matrices), and the defining properties of the objects (orthogonality,
determinant, the vector each rotation must map).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softarm_fmu.controller import geometry as G

RNG = np.random.default_rng(20240607)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _random_units(n):
    return [_unit(RNG.normal(size=3)) for _ in range(n)]


def _is_rotation(R, tol=1e-12):
    R = np.asarray(R)
    return np.allclose(R.T @ R, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol


def test_skew_is_the_cross_product_matrix():
    for a, b in zip(_random_units(20), _random_units(20)):
        np.testing.assert_allclose(np.array(G.skew(a)) @ b, np.cross(a, b), atol=1e-15)
        S = np.array(G.skew(a))
        np.testing.assert_array_equal(S, -S.T)
        np.testing.assert_allclose(G.vee(S), a, atol=0)


def test_eq7_layout_of_the_skew_matrix():
    # the matrix printed as eq. (7)
    lx, ly, lz = 0.3, -1.2, 2.5
    np.testing.assert_array_equal(np.array(G.skew((lx, ly, lz))),
                                  [[0, -lz, ly], [lz, 0, -lx], [-ly, lx, 0]])


@pytest.mark.parametrize("r_ref", [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), tuple(_unit([1, 2, -3]))])
def test_rotation_onto_maps_r_ref_onto_the_direction(r_ref):
    for d in _random_units(50) + [np.array(r_ref)]:
        R = G.rotation_onto(r_ref, 3.7 * d)  # any length
        assert _is_rotation(R)
        np.testing.assert_allclose(np.array(R) @ r_ref, d, atol=1e-13)


def test_rotation_onto_is_the_minimal_rotation_about_r_ref_cross_d():
    r_ref = np.array([1.0, 0.0, 0.0])
    for d in _random_units(30):
        R = np.array(G.rotation_onto(r_ref, d))
        axis = np.cross(r_ref, d)
        angle = np.arccos(np.clip(r_ref @ d, -1, 1))
        ref = Rotation.from_rotvec(_unit(axis) * angle).as_matrix()
        np.testing.assert_allclose(R, ref, atol=1e-12)


def test_rotation_onto_paper_formula_away_from_the_antipode():
    # R = I + w^ + w^2 / (1 + cos phi), w = r_ref x d, written out
    r_ref = np.array([1.0, 0.0, 0.0])
    for d in _random_units(30):
        w = np.cross(r_ref, d)
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        ref = np.eye(3) + W + W @ W / (1.0 + r_ref @ d)
        np.testing.assert_allclose(np.array(G.rotation_onto(r_ref, d)), ref, atol=1e-12)


@pytest.mark.parametrize("r_ref", [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), tuple(_unit([1, 2, -3]))])
def test_rotation_onto_the_antipode(r_ref):
    r_ref = np.array(r_ref)
    R = np.array(G.rotation_onto(r_ref, -r_ref))
    assert _is_rotation(R)
    np.testing.assert_allclose(R @ r_ref, -r_ref, atol=1e-15)
    a = np.array(G.antipodal_axis(r_ref))
    assert abs(a @ r_ref) < 1e-15 and abs(np.linalg.norm(a) - 1) < 1e-15
    np.testing.assert_allclose(R, 2 * np.outer(a, a) - np.eye(3), atol=1e-15)


@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-7, 1e-8, 1e-9, 1e-12])
def test_rotation_onto_near_the_antipode_stays_accurate(eps):
    # Within |r_ref + d| < ANTIPODAL_EPS = 1e-8 the antipodal rotation is used
    # (direction error <= 1e-8); outside it the Rodrigues form loses at most
    # ~eps_machine / |r_ref + d| <= 1e-8.  So R r_ref = d within 2e-8 everywhere.
    r_ref = np.array([1.0, 0.0, 0.0])
    d = _unit([-1.0, eps, 0.3 * eps])
    R = np.array(G.rotation_onto(r_ref, d))
    assert _is_rotation(R, tol=1e-10)
    np.testing.assert_allclose(R @ r_ref, d, rtol=0, atol=2e-8)


def test_rotation_onto_zero_direction_raises():
    with pytest.raises(ZeroDivisionError):
        G.rotation_onto((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _rotvecs():
    out = []
    for u in _random_units(20):
        for ang in (0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.3, 1.0, 2.0, 3.0,
                    np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-8, np.pi - 1e-12):
            out.append(u * ang)
    return out


def test_exp_so3_matches_scipy():
    for w in _rotvecs():
        np.testing.assert_allclose(np.array(G.exp_so3(w)), Rotation.from_rotvec(w).as_matrix(), atol=1e-14)


def test_log_of_exp_is_identity_including_near_zero_and_near_pi():
    for w in _rotvecs():
        R = Rotation.from_rotvec(w).as_matrix()
        got = np.array(G.log_so3(R))
        # relative accuracy; near pi the axis is determined by R only to
        # about eps / sin(beta) (here sin(beta) >= 1e-12)
        tol = 1e-12 + 1e-9 * np.linalg.norm(w)
        np.testing.assert_allclose(got, w, atol=max(tol, 4e-16 / max(np.sin(np.linalg.norm(w)), 1e-12)))


def test_log_exactly_at_pi_returns_a_valid_axis():
    for u in _random_units(20) + [np.array([1.0, 0, 0]), np.array([0, 0, 1.0])]:
        R = 2 * np.outer(u, u) - np.eye(3)  # rotation by pi about u
        w = np.array(G.log_so3(R))
        assert abs(np.linalg.norm(w) - np.pi) < 1e-12
        # w = +-pi u; both are logarithms of R
        assert min(np.linalg.norm(w - np.pi * u), np.linalg.norm(w + np.pi * u)) < 1e-9
        np.testing.assert_allclose(Rotation.from_rotvec(w).as_matrix(), R, atol=1e-12)


def test_log_of_identity_is_zero():
    assert G.log_so3(G.IDENTITY) == (0.0, 0.0, 0.0)


def test_log_paper_formula_at_a_generic_angle():
    # log R = beta / (2 sin beta) (R - R^T), beta = arccos((tr R - 1) / 2)
    R = Rotation.from_rotvec([0.4, -0.9, 1.1]).as_matrix()
    beta = np.arccos((np.trace(R) - 1) / 2)
    L = beta / (2 * np.sin(beta)) * (R - R.T)
    np.testing.assert_allclose(G.log_so3(R), [L[2, 1], L[0, 2], L[1, 0]], atol=1e-14)


def test_small_vector_helpers():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.4, -2.0])
    np.testing.assert_allclose(G.cross(a, b), np.cross(a, b), atol=0)
    assert G.dot(a, b) == pytest.approx(a @ b, abs=1e-15)
    assert G.norm(a) == pytest.approx(np.linalg.norm(a), rel=1e-15)
    A = RNG.normal(size=(3, 3))
    B = RNG.normal(size=(3, 3))
    np.testing.assert_allclose(G.matmul(A, B), A @ B, atol=1e-14)
    np.testing.assert_allclose(G.matvec(A, a), A @ a, atol=1e-14)
    np.testing.assert_array_equal(G.transpose(A), A.T)

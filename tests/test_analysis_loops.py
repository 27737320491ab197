"""The loops of softarm_fmu.analysis.loops against closed-form references.

A synthetic operating point (a random full-rank Jacobian in range-scaled units, the
default actuator ranges and time constants) keeps these tests free of the FMU.  With the
default time constants the actuators fall into two groups (tau = 0.1 s: base and pressure;
0.05 s: tendons).  For two groups every loop decouples exactly in suitable coordinates, so
the closed-loop characteristic polynomial of the whole 21-state contract recursion factors
into trivial factors times one fourth-order polynomial per task mode / null direction,
written down here from the weights of the groups:

    p_i(z) = den_C(z) (z - a1)(z - a2) + num_C(z) [w_i (1 - a1)(z - a2) + (1 - w_i)(1 - a2)(z - a1)]

The tests compare ``det(zI - Phi)`` with these products at points off the unit circle,
which checks the scalar reductions against the full loop without root finding.
"""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from softarm_fmu.analysis.loops import (DiscretePlant, NullGains, PDGains, closed_loop_matrix, combined_loop,
                                        controller_delay_samples, null_controller, null_loop, null_loop_direction,
                                        null_plant, pd_controller, pd_loop, pd_loop_axis, plant_delay_samples,
                                        task_plant)
from softarm_fmu.analysis.margins import closed_loop_poles, freqresp
from softarm_fmu.errors import ParameterError

DT = 0.02
SCALE = np.array([2.0, 2.0, 5.0, 5.0, 5.0, 1.5e5])
TAU = np.array([0.1, 0.1, 0.05, 0.05, 0.05, 0.1])
GROUP1 = TAU == 0.1
A1, A2 = math.exp(-DT / 0.1), math.exp(-DT / 0.05)
ZS = np.array([0.3 + 0.7j, 1.4 + 0.0j, -0.8 + 0.2j, 0.95 + 0.05j, 0.5j])


def random_plant(seed: int, tau: np.ndarray = TAU) -> DiscretePlant:
    rng = np.random.default_rng(seed)
    Js = rng.normal(size=(3, 6))
    return DiscretePlant.from_lags(tau, Js / SCALE, SCALE, DT)


def group_weights_task(P: DiscretePlant) -> np.ndarray:
    """Eigenvalues of K = Js P1 Js+ (fraction of the slow group in each task mode)."""
    Js = P.J * SCALE
    K = Js @ np.diag(GROUP1.astype(float)) @ np.linalg.pinv(Js)
    return np.sort(np.linalg.eigvals(K).real)


def group_weights_null(P: DiscretePlant) -> np.ndarray:
    """Eigenvalues of V0^T P1 V0 over an orthonormal null basis V0 of Js (own SVD)."""
    Js = P.J * SCALE
    V0 = np.linalg.svd(Js)[2][3:].T
    return np.sort(np.linalg.eigvalsh(V0.T @ np.diag(GROUP1.astype(float)) @ V0))


def lag_mix(w: float) -> tuple[np.ndarray, np.ndarray]:
    num = w * (1 - A1) * np.array([1.0, -A2]) + (1 - w) * (1 - A2) * np.array([1.0, -A1])
    return num, np.polymul([1.0, -A1], [1.0, -A2])


def char_poly(c_num: np.ndarray, c_den: np.ndarray, w: float) -> np.ndarray:
    pn, pd_ = lag_mix(w)
    return np.polyadd(np.polymul(c_den, pd_), np.polymul(c_num, pn))


def pd_tf(g: PDGains) -> tuple[np.ndarray, np.ndarray]:
    return np.array([DT * DT * g.K_P, 0.0, 0.0]), np.polymul([1.0, -1.0], [1.0, -1.0 + DT * g.K_D])


def ns_tf(g: NullGains) -> tuple[np.ndarray, np.ndarray]:
    alpha = g.lam * (1 - DT * g.K_Dz)
    return np.array([g.lam * DT * DT * g.K_Pz, 0.0]), np.polymul([1.0, -1.0], [1.0, -alpha])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pseudo_inverse_and_null_space_identities(seed: int) -> None:
    P = random_plant(seed)
    J, Jp, N = P.J, P.J_pinv, P.N
    assert np.allclose(J @ Jp, np.eye(3), atol=1e-10)
    assert np.allclose(N @ N, N, atol=1e-9 * np.max(np.abs(N)))
    assert np.max(np.abs(J @ N)) < 1e-10 * np.max(np.abs(J)) * np.max(np.abs(N))
    W, W_L = P.null_basis()
    assert np.allclose(W_L @ W, np.eye(3), atol=1e-10)
    assert np.allclose(W @ W_L, N, atol=1e-9 * np.max(np.abs(N)))
    assert np.max(np.abs(J @ W)) < 1e-12
    # J+ = S (J S)+ is the minimum-norm solution in range-scaled units (normal equations)
    Js = J * SCALE
    assert np.allclose(Jp, np.diag(SCALE) @ Js.T @ np.linalg.inv(Js @ Js.T), rtol=1e-9, atol=1e-12)


def test_task_plant_is_J_G_Jpinv() -> None:
    P = random_plant(3)
    w = np.array([0.1, 1.0, 10.0, 100.0])
    H = freqresp(task_plant(P), w)
    for k, wk in enumerate(w):
        z = np.exp(1j * wk * DT)
        g = (1 - np.diag(P.Ad)) / (z - np.diag(P.Ad))
        assert np.allclose(H[k], P.J @ np.diag(g) @ P.J_pinv, rtol=1e-10, atol=1e-12)


def test_null_plant_is_diagonal_for_two_lag_groups_and_not_for_three() -> None:
    w = np.array([0.05, 0.5, 5.0, 50.0])
    H = freqresp(null_plant(random_plant(4)), w)
    off = H - np.einsum("kii->ki", H)[:, :, None] * np.eye(3)[None]
    assert np.max(np.abs(off)) < 1e-12 * np.max(np.abs(H))
    tau3 = np.array([0.1, 0.1, 0.05, 0.05, 0.05, 0.2])
    H3 = freqresp(null_plant(random_plant(4, tau3)), w)
    off3 = H3 - np.einsum("kii->ki", H3)[:, :, None] * np.eye(3)[None]
    assert np.max(np.abs(off3)) > 1e-4 * np.max(np.abs(H3))


@pytest.mark.parametrize("seed", [0, 5])
def test_scalar_null_loops_match_the_full_6d_loop(seed: int) -> None:
    """det(zI - Phi) of the contract recursion (PD off) = (z-1)^6 z^3 prod_i p_i(z)."""
    P = random_plant(seed)
    ns = NullGains(1.3, 1.7, 1.0)
    Phi = closed_loop_matrix(P, PDGains(0.0, 0.0), ns).Phi
    cn, cd = ns_tf(ns)
    ws = group_weights_null(P)
    assert np.all((ws > 1e-3) & (ws < 1 - 1e-3))
    for z in ZS:
        lhs = np.linalg.det(z * np.eye(21) - Phi)
        rhs = (z - 1) ** 6 * z ** 3 * np.prod([np.polyval(char_poly(cn, cd, w), z) for w in ws])
        assert lhs == pytest.approx(rhs, rel=1e-9)
    # and each library scalar loop has exactly these closed-loop poles (plus unobservable lags)
    for i, w in enumerate(ws):
        poles = closed_loop_poles(null_loop_direction(P, ns, i))
        for r in np.roots(char_poly(cn, cd, w)):
            assert np.min(np.abs(poles - r)) < 1e-7
        extra = sorted(poles, key=lambda p: min(abs(p - r) for r in np.roots(char_poly(cn, cd, w))))[4:]
        assert np.allclose(np.sort(np.real(extra)), np.sort([A1, A1, A2, A2]), atol=1e-6)


@pytest.mark.parametrize("seed", [0, 6])
def test_task_modes_match_the_full_pd_loop(seed: int) -> None:
    """det(zI - Phi) of the contract recursion (null space off) = z^6 (z-1)^3 prod_i p_i(z)."""
    P = random_plant(seed)
    pd = PDGains(5.5, 4.5)
    Phi = closed_loop_matrix(P, pd, NullGains(0.0, 0.0, 0.0)).Phi
    cn, cd = pd_tf(pd)
    ms = group_weights_task(P)
    for z in ZS:
        lhs = np.linalg.det(z * np.eye(21) - Phi)
        rhs = z ** 6 * (z - 1) ** 3 * np.prod([np.polyval(char_poly(cn, cd, m), z) for m in ms])
        assert lhs == pytest.approx(rhs, rel=1e-9)
    # the MIMO loop J G J+ closed through C(z) I has the same return difference
    L = pd_loop(P, pd)
    for z in ZS[:3]:
        w = np.angle(z) / DT
        if w <= 0:
            continue
        H = freqresp(L, np.array([w]))[0]
        zz = np.exp(1j * w * DT)
        assert np.linalg.det(np.eye(3) + H) == pytest.approx(
            np.prod([np.polyval(char_poly(cn, cd, m), zz) / (np.polyval(cd, zz) * np.polyval(lag_mix(m)[1], zz))
                     for m in ms]), rel=1e-9)


def test_combined_loop_and_contract_recursion_have_the_same_poles() -> None:
    P = random_plant(7)
    pd, ns = PDGains(5.5, 4.5), NullGains(0.6, 1.5, 1.0)
    Phi = closed_loop_matrix(P, pd, ns).Phi
    A = combined_loop(P, pd, ns)
    n = A.nstates
    Acl = A.A - A.B @ np.linalg.solve(np.eye(6) + A.D, A.C)
    for z in ZS:
        lhs = np.linalg.det(z * np.eye(21) - Phi)
        rhs = z ** (21 - n) * np.linalg.det(z * np.eye(n) - Acl)
        assert lhs == pytest.approx(rhs, rel=1e-8)


def test_closed_loop_step_matches_python_control_for_a_decoupled_axis() -> None:
    """Axis x driven by the base alone: the recursion's step equals feedback(C g, 1)."""
    J = np.zeros((3, 6))
    J[0, 0], J[1, 1], J[2, 5] = 1.0, 1.0, 1.5e-6
    P = DiscretePlant.from_lags(TAU, J, SCALE, DT)
    pd = PDGains(5.5, 4.5)
    y = closed_loop_matrix(P, pd, NullGains(0.6, 1.5, 1.0)).simulate(np.r_[1.0, 0, 0, np.zeros(6)], 300)[:, 0]
    L = ct.series(ct.ss(pd_controller(pd, DT)), ct.ss([[A1]], [[1 - A1]], [[1.0]], [[0.0]], DT))
    ref = ct.step_response(ct.feedback(L, 1), np.arange(301) * DT).outputs
    assert np.max(np.abs(y - np.squeeze(ref))) < 1e-9


def test_delays_of_the_exchange_order() -> None:
    """PD stop: no delay (bi-proper C); null space: one sample (z used before its update)."""
    assert controller_delay_samples(pd_controller(PDGains(4, 4), DT)) == 0
    assert controller_delay_samples(null_controller(NullGains(1, 2, 1), DT)) == 1
    assert plant_delay_samples(random_plant(0)) == 1
    assert plant_delay_samples(DiscretePlant.from_lags(np.zeros(6), random_plant(0).J, SCALE, DT)) == 1


def test_mimo_null_loop_is_square_and_its_diagonal_are_the_scalar_loops() -> None:
    P = random_plant(8)
    ns = NullGains(1.0, 1.8, 1.0)
    w = np.array([0.3, 3.0])
    H = freqresp(null_loop(P, ns), w)
    for i in range(3):
        assert np.allclose(freqresp(null_loop_direction(P, ns, i), w)[:, 0, 0], H[:, i, i], rtol=1e-10)
    Hp = freqresp(pd_loop(P, PDGains(4, 4)), w)
    for i in range(3):
        assert np.allclose(freqresp(pd_loop_axis(P, PDGains(4, 4), i), w)[:, 0, 0], Hp[:, i, i], rtol=1e-10)


def test_bad_inputs_raise_parameter_errors() -> None:
    with pytest.raises(ParameterError, match="rank"):
        DiscretePlant.from_lags(TAU, np.zeros((3, 6)), SCALE, DT)
    with pytest.raises(ParameterError, match="tau"):
        DiscretePlant.from_lags([0.1] * 5, random_plant(0).J, SCALE, DT)
    with pytest.raises(ParameterError, match="null direction"):
        null_loop_direction(random_plant(0), NullGains(1, 2, 1), 3)
    with pytest.raises(ParameterError, match="dt"):
        pd_controller(PDGains(1, 1), 0.0)

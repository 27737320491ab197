"""The plant linearised from the FMU itself.

* ``C`` (from the FMU's Model Exchange directional derivatives) equals the FMU's own ``J``
  output at the operating point to 1e-9, at straight, bent and random configurations, FMI
  2.0 and 3.0.
* The directional derivatives agree with central differences of the FMU (``A``, ``B``
  exactly linear; ``C`` to the central-difference error bound).
* The ZOH sampling of ``(A, B)`` reproduces one Co-Simulation step of the FMU.
"""
from __future__ import annotations

import numpy as np
import pytest

from softarm_fmu.analysis.linearize import discrete_plant, linearize, linearize_fd
from softarm_fmu.errors import FMUError, ParameterError
from softarm_fmu.fmi import load_fmu
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT, Q_START_DEFAULT, TAU_DEFAULT

QMIN, QMAX = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)


def configurations() -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    qs = [np.array(Q_START_DEFAULT), np.array([0.0, 0.0, 0.5, 0.5, 4.0, 1.2e5]),
          np.array([0.1, -0.1, 4.5, 0.2, 0.2, 2.4e5]), np.array([0.0, 0.0, 2.0, 2.0, 2.0, 1.5e5])]
    qs += [QMIN + (0.05 + 0.9 * rng.random(6)) * (QMAX - QMIN) for _ in range(4)]
    return qs


@pytest.mark.parametrize("version", [2, 3])
def test_C_equals_the_fmu_jacobian(fmu_paths, version: int) -> None:
    for q in configurations():
        lin = linearize(fmu_paths[version], q)
        assert lin.C.shape == (3, 6)
        assert np.max(np.abs(lin.C - lin.J)) <= 1e-9
        assert np.all(lin.D == 0.0)
        assert np.all(lin.der == 0.0)  # at rest (q_cmd = q)


@pytest.mark.parametrize("version", [2, 3])
def test_directional_derivatives_agree_with_finite_differences(fmu_paths, version: int) -> None:
    span = QMAX - QMIN
    for q in configurations()[:4]:
        a = linearize(fmu_paths[version], q)
        b = linearize_fd(fmu_paths[version], q, rel_step=1e-4)
        c = linearize_fd(fmu_paths[version], q, rel_step=5e-5)
        # the lag is linear in q and q_cmd: central differences are exact up to rounding
        assert np.allclose(a.A, b.A, rtol=1e-8, atol=1e-8)
        assert np.allclose(a.B, b.B, rtol=1e-8, atol=1e-8)
        # C: truncation error estimated by Richardson (halving h divides it by 4), plus rounding
        trunc = 4.0 / 3.0 * np.abs(b.C - c.C)
        rounding = 4 * 2.2e-16 * np.max(np.abs(a.y)) / (5e-5 * span)
        assert np.all(np.abs(a.C - b.C) <= 2 * trunc + rounding[None, :])
        assert np.max(np.abs(a.C - b.C)) < 1e-6 * np.max(np.abs(a.C))


def test_actuator_dynamics_are_first_order_lags(fmu_paths) -> None:
    tau = np.array([0.2, 0.1, 0.03, 0.05, 0.07, 0.15])
    lin = linearize(fmu_paths[2], Q_START_DEFAULT, params={"tau": tau})
    assert np.allclose(lin.tau, tau)
    assert np.allclose(lin.A, -np.diag(1 / tau), rtol=1e-12)
    assert np.allclose(lin.B, np.diag(1 / tau), rtol=1e-12)


def test_fmi2_and_fmi3_linearisations_agree(fmu_paths) -> None:
    for q in configurations()[:3]:
        a, b = linearize(fmu_paths[2], q), linearize(fmu_paths[3], q)
        for M, N in ((a.A, b.A), (a.B, b.B), (a.C, b.C), (a.D, b.D)):
            assert np.allclose(M, N, rtol=1e-14, atol=1e-18)


def _cosim_step(fmu, q0, u, dt, params=None):
    inst = load_fmu(fmu).instantiate("zoh-check")
    try:
        if params:
            inst.set_parameters(params)
        inst.set_float64("q", q0)
        inst.set_float64("q_cmd", q0)
        inst.enter_initialization(0.0)
        inst.exit_initialization()
        inst.set_float64("q_cmd", u)
        inst.do_step(0.0, dt)
        return inst.get_float64("q"), inst.get_float64("x_tip")
    finally:
        inst.free()


def test_zoh_sampling_reproduces_one_cosimulation_step(fmu_paths) -> None:
    q0 = np.array([0.05, -0.02, 1.0, 0.7, 0.4, 1.3e5])
    du = 1e-4 * (QMAX - QMIN) * np.array([1, -1, 1, 0.5, -0.5, 1])  # small: rate limits inactive
    P = discrete_plant(fmu_paths[2], q0, 0.02)
    q1, x1 = _cosim_step(fmu_paths[2], q0, q0 + du, 0.02)
    assert np.allclose(q1 - q0, P.Bd @ du, rtol=1e-10, atol=1e-12 * (QMAX - QMIN))
    assert np.allclose(np.diag(P.Ad), np.exp(-0.02 / np.array(TAU_DEFAULT)), rtol=1e-13)


def test_ideal_actuator_is_sampled_as_the_cosimulation_runs_it(fmu_paths) -> None:
    q0 = np.array(Q_START_DEFAULT)
    P = discrete_plant(fmu_paths[2], q0, 0.02, {"tau[1]": 0.0})
    assert P.Ad[0, 0] == 0.0 and P.Bd[0, 0] == 1.0
    du = np.zeros(6)
    du[0] = 1e-4
    q1, _ = _cosim_step(fmu_paths[2], q0, q0 + du, 0.02, {"tau[1]": 0.0})
    assert q1[0] == pytest.approx(q0[0] + du[0], abs=1e-15)
    assert np.allclose(P.J, linearize(fmu_paths[2], q0).J, rtol=0, atol=0)


def test_bad_operating_point_and_parameters(fmu_paths) -> None:
    with pytest.raises(ParameterError, match="operating point"):
        linearize(fmu_paths[2], [0.0] * 5)
    with pytest.raises(ParameterError, match="operating point"):
        linearize(fmu_paths[2], [0, 0, 0.5, np.nan, 0.5, 1.2e5])
    with pytest.raises(ParameterError, match="unknown plant parameter"):
        linearize(fmu_paths[2], Q_START_DEFAULT, params={"nope": 1.0})
    with pytest.raises(FMUError):
        linearize(fmu_paths[2], Q_START_DEFAULT, params={"tau[2]": 0.0})  # ME rejects an ideal actuator

"""FMI 3.0 adjoint derivatives (``fmi3GetAdjointDerivative`` through fmpy).

The FMU declares ``providesAdjointDerivatives="true"`` (ModelExchange and
CoSimulation).  For unknowns ``v_unknown`` and knowns ``v_known`` the adjoint
derivative is ``sensitivity = (d v_unknown / d v_known)^T seed``:

* of ``x_tip`` with respect to ``q``: ``J^T w`` with ``J`` from the independent
  complex-step Jacobian of :mod:`reference_model` (1e-12 relative), at random,
  straight and nearly straight configurations;
* of ``der(q)`` with respect to ``q`` and ``q_cmd``: the piecewise-linear law
  of docs/model.md#kinematics and #actuator-dynamics (``-1/tau``, ``+1/tau``, 0 where rate-limited or clamped);
* of several unknowns with respect to both knowns at once: the transpose of
  the directional derivatives (``<seed, A v> = <A^T seed, v>`` for every unit
  ``v``), 1e-13 relative;
* a seed or sensitivity of the wrong length is an Error, logged.
"""
from __future__ import annotations

import numpy as np
import pytest

import reference_model as ref
from fmu_harness import (ERROR, SoftArm, assert_close, call_status, near_straight_configurations, open_fmu,
                         straight_configurations)
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT, RATE_MAX_DEFAULT, TAU_DEFAULT, by_name

LO, HI = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
RANGE = HI - LO
UNKNOWNS = ("x_tip", "t_tip", "length", "der(q)", "J", "body")


@pytest.fixture(scope="module")
def fmu3(fmu_paths):
    return open_fmu(fmu_paths[3])


def _instance(fmu3, interface: str) -> SoftArm:
    inst = SoftArm(fmu3, interface, logging_on=False)
    if interface == "CS":  # ideal actuators: each step puts the arm at the clamped set-point
        inst.initialize({"tau": np.zeros(6), "rate_max": np.zeros(6)})
    else:
        inst.initialize()
    return inst


def _put(inst: SoftArm, q: np.ndarray, u: np.ndarray, t: list[float]) -> None:
    """Configuration q (and set-point u in ME)."""
    if inst.interface == "CS":
        inst.set("q_cmd", q)
        inst.do_step(t[0], 1e-3)
        t[0] += 1e-3
    else:
        inst.set_states(q)
        inst.set("q_cmd", u)


def _vrs(inst: SoftArm, names) -> list[int]:
    return [vr for n in names for vr in inst.fmu.vrs[n]]


def _adjoint(inst: SoftArm, unknowns, knowns, seed) -> np.ndarray:
    n_known = sum(by_name(n).size for n in knowns)
    return np.asarray(inst.slave.getAdjointDerivative(_vrs(inst, unknowns), _vrs(inst, knowns), list(seed),
                                                      nSensitivity=n_known), dtype=float)


def _configurations(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = LO + RANGE * (0.05 + 0.9 * rng.random((8, 6)))
    return np.vstack([q, straight_configurations(4, seed + 1), near_straight_configurations(4, seed + 2)])


def test_declared_in_both_interfaces(fmu3) -> None:
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu3.path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for iface in ("ModelExchange", "CoSimulation"):
        assert root.find(iface).get("providesAdjointDerivatives") == "true"


@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_adjoint_of_the_tip_is_the_transposed_reference_jacobian(fmu3, interface: str) -> None:
    rng = np.random.default_rng(11)
    t = [0.0]
    with _instance(fmu3, interface) as inst:
        for q in _configurations(12):
            _put(inst, q, q, t)
            J_ref = ref.jacobian_complex_step(q)
            for _ in range(3):
                w = rng.uniform(-1, 1, 3)
                got = _adjoint(inst, ["x_tip"], ["q"], w)
                want = J_ref.T @ w
                scale = np.abs(J_ref).T @ np.abs(w)  # magnitude of the terms summed
                assert_close(got, want, rtol=0, atol=1e-12 * scale + 1e-300)


def test_adjoint_of_the_state_derivatives(fmu3) -> None:
    """der(q) = clip((clamp(u) - q)/tau, -R, R): the adjoint is the diagonal law times the seed."""
    R, tau = np.array(RATE_MAX_DEFAULT), np.array(TAU_DEFAULT)
    q = LO + 0.5 * RANGE
    u = q.copy()
    u[0] += 0.3 * R[0] * tau[0]     # lag
    u[1] -= 3.0 * R[1] * tau[1]     # rate-limited
    u[2] = HI[2] + 1.0              # clamped (and rate-limited)
    u[3] += 0.2 * R[3] * tau[3]     # lag
    u[4] = LO[4] - 1.0              # clamped (and rate-limited)
    u[5] -= 0.5 * R[5] * tau[5]     # lag
    lag = np.array([True, False, False, True, False, True])
    ddq = np.where(lag, -1.0 / tau, 0.0)
    ddu = np.where(lag, 1.0 / tau, 0.0)
    w = np.random.default_rng(3).uniform(-1, 1, 6)
    with _instance(fmu3, "ME") as inst:
        inst.set_states(q)
        inst.set("q_cmd", u)
        got = _adjoint(inst, ["der(q)"], ["q", "q_cmd"], w)
    assert_close(got, np.concatenate([ddq * w, ddu * w]), rtol=1e-15, atol=0)


@pytest.mark.parametrize("interface", ["CS", "ME"])
def test_adjoint_is_the_transposed_directional_derivative(fmu3, interface: str) -> None:
    rng = np.random.default_rng(21)
    n_out = sum(by_name(n).size for n in UNKNOWNS)
    t = [0.0]
    with _instance(fmu3, interface) as inst:
        for q in _configurations(22)[::3]:
            u = np.clip(q + rng.uniform(-0.3, 0.3, 6) * RANGE, LO - 0.1 * RANGE, HI + 0.1 * RANGE)
            _put(inst, q, u, t)
            A = np.stack([inst.directional_derivative(UNKNOWNS, ["q", "q_cmd"], e) for e in np.eye(12)], axis=-1)
            assert A.shape == (n_out, 12)
            seed = rng.uniform(-1, 1, n_out)
            got = _adjoint(inst, UNKNOWNS, ["q", "q_cmd"], seed)
            assert_close(got, A.T @ seed, rtol=0, atol=1e-13 * (np.abs(A).T @ np.abs(seed)) + 1e-300)
            # the knowns in the other order: the same numbers, swapped blocks
            swapped = _adjoint(inst, UNKNOWNS, ["q_cmd", "q"], seed)
            np.testing.assert_array_equal(swapped, np.concatenate([got[6:], got[:6]]))


def test_wrong_lengths_are_errors(fmu3) -> None:
    with _instance(fmu3, "ME") as inst:
        bad_seed = lambda: inst.slave.getAdjointDerivative(_vrs(inst, ["x_tip"]), _vrs(inst, ["q"]), [1.0, 0.0],  # noqa: E731
                                                           nSensitivity=6)
        assert call_status(bad_seed) == ERROR
        assert any(r.status >= ERROR and "nSeed = 2" in r.message for r in inst.log), inst.log
    with _instance(fmu3, "ME") as inst:
        bad_known = lambda: inst.slave.getAdjointDerivative(_vrs(inst, ["x_tip"]), _vrs(inst, ["tau"]), [1.0, 0, 0],  # noqa: E731
                                                            nSensitivity=6)
        assert call_status(bad_known) == ERROR
        assert any(r.status >= ERROR and "knowns[0] = " in r.message and "(tau)" in r.message for r in inst.log), inst.log

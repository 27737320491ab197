"""Actuator dynamics of the FMU.

Each actuator: set-point clamped into ``[q_min, q_max]``, then
``dq/dt = clip((u_c - q)/tau, -R, R)`` (docs/model.md#kinematics and #actuator-dynamics).  The FMU must
integrate this exactly (closed form), so that

* one Co-Simulation step of 1 s gives the same state as 50 steps of 0.02 s
  (or any other partition) to 1e-12 -- with a pure lag, with the rate limit
  active and with a set-point outside the range;
* a lag's step response (no rate limit) is ``1 - exp(-t/tau)`` to 1e-12;
* a rate-limited move is a ramp of slope ``R`` followed by the lag;
* a set-point outside the range is clamped (the state never leaves the
  range) and ``saturated`` is true;
* ``tau = 0`` is ideal: the state is the clamped set-point.

The reference is the piecewise closed form of :func:`reference_model.actuator_exact`,
itself checked against ``scipy.integrate.solve_ivp`` here.

Tolerances: "1e-12" is applied relative to each actuator's range
(``atol = 1e-12 (q_max - q_min)``, i.e. 1.5e-7 Pa for the pressure) together
with ``rtol = 1e-12``; the normalised step response ``(q - q0)/(u - q0)`` is
compared with ``atol = 1e-12``.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import reference_model as ref
from fmu_harness import FMUFile, SoftArm, assert_close, fmu_file  # noqa: F401 (fixture)
from softarm_fmu.variables import (Q_MAX_DEFAULT, Q_MIN_DEFAULT, Q_START_DEFAULT,
                                   RATE_MAX_DEFAULT, TAU_DEFAULT)

RANGE = np.array(Q_MAX_DEFAULT) - np.array(Q_MIN_DEFAULT)
ATOL = 1e-12 * RANGE
RTOL = 1e-12

#: Set-point cases for the one-step / many-steps comparison.
CASES = {
    # pure lag (rate limit off), set-points inside the range
    "lag": (dict(rate_max=(0.0,) * 6), (0.3, -0.4, 4.0, 0.1, 2.5, 2.2e5)),
    # default rate limits, large moves: ramps for part of / all of the second
    "rate_limited": ({}, (0.05, -0.5, 4.0, 0.0, 1.1, 2.4e5)),
    # set-points outside the range: clamped, then rate limit and lag
    "clamped": ({}, (2.0, -3.0, 7.0, -1.0, 10.0, 5.0e5)),
    # everything at once with non-default time constants
    "mixed": (dict(tau=(0.3, 0.02, 0.05, 0.2, 0.01, 0.15)), (-0.02, 1.5, 0.2, 6.0, 3.0, 0.5e5)),
}


def actuators_for(params: dict) -> ref.Actuators:
    """Reference actuator data for the FMU parameters ``params`` (others default)."""
    return ref.Actuators(tau=tuple(params.get("tau", TAU_DEFAULT)),
                         rate_max=tuple(params.get("rate_max", RATE_MAX_DEFAULT)),
                         q_min=tuple(params.get("q_min", Q_MIN_DEFAULT)),
                         q_max=tuple(params.get("q_max", Q_MAX_DEFAULT)))


def run_steps(fmu: FMUFile, params: dict, u, steps, q0=Q_START_DEFAULT) -> tuple[np.ndarray, np.ndarray, dict]:
    """Co-simulate with set-point ``u`` over the step sizes ``steps``.

    Returns the states after each step (n, 6), the ``saturated`` flags after
    each step (n, 6) and the outputs after the last step.
    """
    with SoftArm(fmu, "CS", logging_on=False) as inst:
        inst.initialize({**params, "q": q0, "q_cmd": u})
        t, qs, sats = 0.0, [], []
        for h in steps:
            inst.do_step(t, h)
            t += h
            qs.append(inst.get("q"))
            sats.append(inst.get_bool("saturated"))
        return np.array(qs), np.array(sats), inst.get_many()


def test_reference_closed_form_vs_solve_ivp() -> None:
    """The reference closed form is the solution of the ODE (DOP853, rtol 1e-12)."""
    for params, u in CASES.values():
        act = actuators_for(params)
        x0 = np.array(Q_START_DEFAULT)
        sol = solve_ivp(lambda t, x: ref.actuator_rhs(x, u, act), (0.0, 1.0), x0,
                        method="DOP853", rtol=1e-12, atol=1e-12 * RANGE, dense_output=True)
        t = np.linspace(0.0, 1.0, 51)
        assert_close(ref.actuator_trajectory(x0, [(0.0, u)], t, act), sol.sol(t).T,
                                   rtol=1e-9, atol=1e-9 * RANGE)


def test_reference_can_fail() -> None:
    """A wrong time constant in the reference is detected at the 1e-12 level."""
    params, u = CASES["lag"]
    a = ref.actuator_exact(np.array(Q_START_DEFAULT), u, 0.1, actuators_for(params))
    wrong = dict(params, tau=tuple(t * (1 + 1e-9) for t in TAU_DEFAULT))
    b = ref.actuator_exact(np.array(Q_START_DEFAULT), u, 0.1, actuators_for(wrong))
    with pytest.raises(AssertionError):
        assert_close(b, a, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("case", list(CASES))
def test_one_step_equals_many_steps(fmu_file: FMUFile, case: str) -> None:
    """1 x 1 s == 50 x 0.02 s == an irregular partition == the closed form, to 1e-12."""
    params, u = CASES[case]
    q1, s1, out1 = run_steps(fmu_file, params, u, [1.0])
    q50, s50, out50 = run_steps(fmu_file, params, u, [0.02] * 50)
    qirr, _, _ = run_steps(fmu_file, params, u, [0.013, 0.2, 0.0005, 0.5, 0.2865])
    want = ref.actuator_trajectory(Q_START_DEFAULT, [(0.0, u)], 0.02 * np.arange(1, 51), actuators_for(params))
    assert_close(q1[-1], q50[-1], rtol=RTOL, atol=ATOL)
    assert_close(qirr[-1], q50[-1], rtol=RTOL, atol=ATOL)
    assert_close(q50, want, rtol=RTOL, atol=ATOL)
    assert_close(q1[-1], want[-1], rtol=RTOL, atol=ATOL)
    for name in ("x_tip", "J", "body"):
        assert_close(out1[name], out50[name], rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(out50[name])))
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    assert np.all(q50 >= lo) and np.all(q50 <= hi), "state left its range"
    print(f"{case}: max |q(1 step) - q(50 steps)| / range = {np.max(np.abs(q1[-1] - q50[-1]) / RANGE):.2e}, "
          f"vs closed form {np.max(np.abs(q50 - want) / RANGE):.2e}")


def test_lag_step_response(fmu_file: FMUFile) -> None:
    """No rate limit: (q - q0)/(u - q0) = 1 - exp(-t/tau) at every step, for every actuator."""
    tau = np.array([0.1, 0.37, 0.05, 0.2, 0.013, 0.5])
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0e5])
    u = np.array([1.0, -0.5, 1.0, 2.0, 5.0, 2.5e5])
    qs, sats, _ = run_steps(fmu_file, {"tau": tau, "rate_max": np.zeros(6)}, u, [0.02] * 50, q0=q0)
    t = 0.02 * np.arange(1, 51)[:, None]
    assert_close((qs - q0) / (u - q0), 1.0 - np.exp(-t / tau), rtol=0, atol=1e-12)
    assert not sats.any(), "saturated although the set-point is in range and no rate limit is set"


def test_rate_limited_ramp(fmu_file: FMUFile) -> None:
    """Default limits: ramp of slope +-R until |u - q| = R tau, then the lag; saturated while ramping."""
    q0 = np.array([0.0, 0.0, 0.0, 5.0, 2.0, 1.0e5])
    u = np.array([0.5, -0.5, 5.0, 0.0, 2.5, 2.5e5])
    h = 0.01
    n = 200
    qs, sats, _ = run_steps(fmu_file, {}, u, [h] * n, q0=q0)
    R, tau = np.array(RATE_MAX_DEFAULT), np.array(TAU_DEFAULT)
    t = h * np.arange(1, n + 1)
    want = ref.actuator_trajectory(q0, [(0.0, u)], t, ref.Actuators())
    assert_close(qs, want, rtol=RTOL, atol=ATOL)
    t1 = (np.abs(u - q0) - R * tau) / R         # end of the ramp (<= 0: no ramp)
    for j in range(6):
        ramp = t <= t1[j] + 1e-12
        if ramp.any():
            slope = np.diff(np.concatenate([[q0[j]], qs[ramp, j]])) / h
            assert_close(slope, np.sign(u[j] - q0[j]) * R[j], rtol=1e-9)
            assert sats[ramp, j].all(), f"saturated[{j + 1}] false while rate-limited"
        after = t - h > t1[j] + 1e-12             # whole step in the exponential phase
        assert not sats[after, j].any(), f"saturated[{j + 1}] true in the lag phase"
    # tendon 1 (0 -> 5 N, R tau = 1 N): ramp exactly 0.2 s
    assert_close(qs[t <= 0.2 + 1e-12, 2], 20.0 * t[t <= 0.2 + 1e-12], rtol=1e-12)


def test_setpoint_outside_range_is_clamped(fmu_file: FMUFile) -> None:
    """u beyond the range: the state approaches the bound, never passes it; saturated is true."""
    u = np.array([3.0, -3.0, 9.0, -2.0, 1e3, 1e9])
    qs, sats, _ = run_steps(fmu_file, {"rate_max": np.zeros(6)}, u, [0.05] * 60)
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    assert np.all(qs >= lo) and np.all(qs <= hi)
    bound = np.clip(u, lo, hi)
    assert_close(qs[-1], bound, rtol=0, atol=1e-6 * RANGE)   # 3 s = 30+ tau
    assert sats.all(), "saturated must be true while the set-point is clamped"
    want = ref.actuator_trajectory(Q_START_DEFAULT, [(0.0, u)], 0.05 * np.arange(1, 61),
                                   actuators_for({"rate_max": np.zeros(6)}))
    assert_close(qs, want, rtol=RTOL, atol=ATOL)


def test_setpoint_schedule(fmu_file: FMUFile) -> None:
    """Set-points changed between steps: the trajectory is the piecewise closed form."""
    rng = np.random.default_rng(17)
    lo = np.array(Q_MIN_DEFAULT)
    sched = [(0.1 * i, lo - 0.2 * RANGE + 1.4 * RANGE * rng.random(6)) for i in range(10)]
    h = 0.025
    with SoftArm(fmu_file, "CS", logging_on=False) as inst:
        inst.initialize()
        qs, t = [], 0.0
        for k in range(40):
            inst.set("q_cmd", sched[k // 4][1])     # 4 steps of 0.025 s per 0.1 s segment
            inst.do_step(t, h)
            t += h
            qs.append(inst.get("q"))
    want = ref.actuator_trajectory(Q_START_DEFAULT, sched, h * np.arange(1, 41), ref.Actuators())
    assert_close(np.array(qs), want, rtol=RTOL, atol=ATOL)


def test_ideal_actuator(fmu_file: FMUFile) -> None:
    """tau = 0 and no rate limit: after any step the state is the clamped set-point, exactly."""
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    with SoftArm(fmu_file, "CS", logging_on=False) as inst:
        inst.initialize({"tau": np.zeros(6), "rate_max": np.zeros(6)})
        t = 0.0
        for u, h in [((0.3, -0.2, 1.0, 2.0, 3.0, 1.3e5), 1e-9),
                     ((5.0, -5.0, -1.0, 9.0, 2.0, 9e5), 0.02),
                     ((-0.7, 0.9, 0.0, 5.0, 4.9, 1e5), 1.0)]:
            inst.set("q_cmd", u)
            inst.do_step(t, h)
            t += h
            np.testing.assert_array_equal(inst.get("q"), np.clip(u, lo, hi))
            np.testing.assert_array_equal(inst.get_bool("saturated"), (np.array(u) < lo) | (np.array(u) > hi))


def test_ideal_actuator_ignores_rate_limit(fmu_file: FMUFile) -> None:
    """docs/model.md#kinematics and #actuator-dynamics: "tau_j = 0 means ideal (state = clamped set-point)" -- also when
    rate_max keeps its default (as ``softarm run --ideal`` sets only tau)."""
    u = np.array([0.5, -0.5, 4.0, 0.0, 2.0, 2.4e5])
    qs, _, _ = run_steps(fmu_file, {"tau": np.zeros(6)}, u, [0.02])
    np.testing.assert_array_equal(qs[-1], u)


def test_model_exchange_derivatives(fmu_file: FMUFile) -> None:
    """der(q) in Model Exchange equals the reference right-hand side (lag, rate limit, clamp)."""
    rng = np.random.default_rng(23)
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    act = ref.Actuators()
    with SoftArm(fmu_file, "ME", logging_on=False) as inst:
        inst.initialize()
        inst.set_time(0.0)
        for _ in range(200):
            q = lo + RANGE * rng.random(6)
            u = lo - 0.3 * RANGE + 1.6 * RANGE * rng.random(6)
            if rng.random() < 0.3:   # small errors: in the linear (lag) region
                u = np.clip(q + 0.5 * np.array(RATE_MAX_DEFAULT) * np.array(TAU_DEFAULT)
                            * rng.uniform(-1, 1, 6), lo, hi)
            inst.set_states(q)
            inst.set("q_cmd", u)
            assert_close(inst.get_derivatives(), ref.actuator_rhs(q, u, act),
                                       rtol=1e-12, atol=1e-12 * np.array(RATE_MAX_DEFAULT))
            assert_close(inst.get("der(q)"), ref.actuator_rhs(q, u, act),
                                       rtol=1e-12, atol=1e-12 * np.array(RATE_MAX_DEFAULT))

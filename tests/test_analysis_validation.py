"""The analysis predicts the co-simulation and the delays it assumes.

Co-simulations run the FMU through the project's master (softarm_fmu.sim.cosim.simulate).

* Small steps: overshoot and 2 % settling time of the co-simulated response within 10 % of
  the prediction, for the controller's defaults (at the default start) and for underdamped
  gains at a strongly bent configuration (where the kinematics are far from linear in q).
  Overshoots below 0.1 % of the step are compared with an absolute tolerance of 0.1 % of
  the step (a relative error of a near-zero number says nothing).
* Critical gain: the multiplier of K_P (K_Pz) at which the co-simulated loop stops
  decaying, found by bisection, within 10 % of the predicted one.
* Delays: an impulse in q_cmd shows in x_tip one sample later; the project's controller
  reacts to x_tip in the same step and to q one step later, as the analysis models.
* Step order: the contract loop used by the validation reproduces the project's
  controller step for step (same q_cmd to 1e-9 of the ranges).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from softarm_fmu.analysis.loops import closed_loop_matrix
from softarm_fmu.analysis.margins import critical_gain
from softarm_fmu.analysis.operating import loop_model, make_controller, operating_point_at, plant_info
from softarm_fmu.analysis.report import measure_delays
from softarm_fmu.analysis.validation import ContractController, critical_gain_cosim, null_step, pd_step
from softarm_fmu.sim.cosim import simulate
from softarm_fmu.controller.gains import Gains
from softarm_fmu.variables import Q_START_DEFAULT

BENT = np.array([0.05, -0.03, 0.5, 1.5, 4.0, 1.6e5])


def close(sim: float, pred: float, floor: float = 0.0) -> bool:
    return abs(sim - pred) <= 0.1 * abs(pred) + floor


@pytest.fixture(scope="module")
def nominal(fmu_paths):
    f = fmu_paths[2]
    return f, loop_model(f, operating_point_at(f, Q_START_DEFAULT), Gains(), with_targets=False)


@pytest.fixture(scope="module")
def bent(fmu_paths):
    f = fmu_paths[2]
    g = Gains(K_P=12.0, K_D=4.0, K_Pz=2.0, K_Dz=1.2)  # underdamped: 15-30 % overshoot
    return f, loop_model(f, operating_point_at(f, BENT), g, with_targets=False)


def test_small_steps_with_the_defaults(nominal) -> None:
    f, m = nominal
    for c in (pd_step(f, m, axis=0), pd_step(f, m, axis=2), null_step(f, m, direction=0)):
        p, s = c.predicted_metrics, c.simulated_metrics
        assert close(s.overshoot, p.overshoot, floor=1e-3), c.what
        assert close(s.settling_s, p.settling_s), c.what
        assert math.isfinite(s.settling_s)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_small_pd_steps_underdamped_and_bent(bent, axis: int) -> None:
    f, m = bent
    c = pd_step(f, m, axis=axis)
    p, s = c.predicted_metrics, c.simulated_metrics
    assert p.overshoot > 0.1
    assert close(s.overshoot, p.overshoot)
    assert close(s.settling_s, p.settling_s)


@pytest.mark.parametrize("direction", [0, 1, 2])
def test_small_null_steps_underdamped_and_bent(bent, direction: int) -> None:
    f, m = bent
    c = null_step(f, m, direction=direction)
    p, s = c.predicted_metrics, c.simulated_metrics
    assert p.overshoot > 0.1
    assert close(s.overshoot, p.overshoot)
    assert close(s.settling_s, p.settling_s)


@pytest.mark.parametrize("which", ["nominal", "bent"])
def test_critical_gain_multiplier(request, which: str) -> None:
    f, m = request.getfixturevalue(which)
    P = m.plant
    k_pd = critical_gain(lambda k: closed_loop_matrix(P, m.pd.scaled(k), m.ns).max_pole_abs)
    k_ns = critical_gain(lambda k: closed_loop_matrix(P, m.pd, m.ns.scaled(k)).max_pole_abs)
    sim_pd, _ = critical_gain_cosim(f, m, "pd_stop", 0.7 * k_pd, 1.4 * k_pd, duration=20.0, rtol=0.02)
    sim_ns, _ = critical_gain_cosim(f, m, "nullspace", 0.7 * k_ns, 1.4 * k_ns, duration=20.0, rtol=0.02)
    assert close(sim_pd, k_pd)
    assert close(sim_ns, k_ns)


def test_delays_measured_in_cosimulation_and_on_the_controller(nominal) -> None:
    f, m = nominal
    d = measure_delays(load(f), m)
    assert all(p["x_tip_delay_samples"] == 1 for p in d["plant"])
    assert all(p["q_delay_samples"] == 1 for p in d["plant"])
    assert d["controller_x_tip_to_q_cmd_samples"] == 0
    assert d["controller_q_to_q_cmd_samples"] == 1
    assert d["analysis"] == {"plant_delay_samples": 1, "pd_controller_delay_samples": 0,
                             "null_controller_delay_samples": 1}


def load(f):
    from softarm_fmu.fmi import load_fmu

    return load_fmu(f)


@pytest.mark.parametrize("q0", [Q_START_DEFAULT, tuple(BENT)])
def test_contract_loop_reproduces_the_project_controller(fmu_paths, q0) -> None:
    """Same start, same goal (inside r_gl), the project's targets: identical set-points."""
    from softarm_fmu.controller.redundancy import TargetState, target_bounds, targets

    f = fmu_paths[2]
    g = Gains()
    op = operating_point_at(f, q0)
    goal = op.x_tip + np.array([0.01, 0.005, -0.004])
    ref = simulate(f, q0, 4.0, g.dt, make_controller(g, goal), stop_when_done=False)
    values = ref.plant
    info = plant_info(values)
    lo, hi = target_bounds(list(info.q_min), list(info.q_max))
    st = TargetState()

    def tgt(q, kappa):
        return np.array(targets(list(q), list(goal), float(kappa), r=info.r, E=info.E, p0=info.p0, l0=info.l0,
                                f_min=g.f_min, f_max=g.f_max, lo=lo, hi=hi, state=st))

    m = loop_model(f, op, g, with_targets=False)
    mine = simulate(f, q0, 4.0, g.dt,
                    lambda v: ContractController(m.pd, m.ns, g.dt, goal, info.q_max - info.q_min, targets=tgt),
                    stop_when_done=False)
    span = info.q_max - info.q_min
    a, b = ref.rec.q_cmd[:-1], mine.rec.q_cmd[:-1]
    assert a.shape == b.shape and a.shape[0] == 200
    assert np.max(np.abs(a - b) / span) < 1e-9
    # the run did exercise both loops: the tip moved to the goal and the null space moved q
    assert np.linalg.norm(ref.rec.x_tip[-1] - goal) < 0.2 * np.linalg.norm(goal - op.x_tip)
    assert np.max(np.abs(ref.rec.q[-1] - ref.rec.q[0]) / span) > 1e-3

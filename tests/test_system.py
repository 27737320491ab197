"""The system master (softarm_fmu.sim.system): N components connected by name.

* With the Python navigation controller and the SoftArm FMU it reproduces the existing
  master (softarm_fmu.sim.cosim.simulate through sim.run.execute) bit for bit on fig5, fig6
  and fig7: every recorded channel, the goal times and the step count.
* Jacobi: every component reads the outputs of the previous step (the plant gets the
  set-point one step late).
* Connections: a missing name, a shape, a causality, a unit mismatch, an unknown component,
  an input fed twice: one SystemDefinitionError naming both ends.
* Element-wise connections between FMI 2.0 structured names and FMI 3.0 arrays.
"""
from __future__ import annotations

import numpy as np
import pytest

from softarm_fmu.sim.run import execute
from softarm_fmu.sim.system import (FMUComponent, PythonComponent, StartValueError, System,
                                    SystemDefinitionError, closed_loop, connect, simulate_system)
from softarm_fmu.variables import Q_START_DEFAULT


def _assert_same_run(old, new) -> None:
    a, b = old.rec, new.rec
    assert a.n == b.n and old.steps == new.steps
    assert old.goals_reached_at == new.goals_reached_at and old.done == new.done
    np.testing.assert_array_equal(a.t, b.t)
    assert set(a.channels) <= set(b.channels)
    for k, x in a.channels.items():
        np.testing.assert_array_equal(x, b.channels[k], err_msg=k)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["fig5", "fig6", "fig7"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_reproduces_the_existing_master_bit_for_bit(fmu_paths, scenario: str, fmi: int) -> None:
    old = execute(scenario, "mfi", fmu=fmu_paths[fmi]).result
    system, _, _ = closed_loop(scenario, "mfi", fmu=fmu_paths[fmi])
    _assert_same_run(old, simulate_system(system))


def test_reproduces_efp_and_plant_parameters(fmu_paths) -> None:
    params = ["plant.tau[6]=0", "K_v=40"]
    old = execute("fig5", "efp", fmu=fmu_paths[2], params=params, ideal=False).result
    system, _, _ = closed_loop("fig5", "efp", fmu=fmu_paths[2], params=params)
    _assert_same_run(old, simulate_system(system))


def test_jacobi_sends_the_set_point_one_step_late(fmu_paths) -> None:
    gs_sys, _, _ = closed_loop("fig5", "mfi", fmu=fmu_paths[2], stop_when_done=False)
    ja_sys, _, _ = closed_loop("fig5", "mfi", fmu=fmu_paths[2], algorithm="jacobi", stop_when_done=False)
    gs, ja = simulate_system(gs_sys), simulate_system(ja_sys)
    # at step 0 the plant holds its start set-point, the controller's first output arrives at step 1
    np.testing.assert_array_equal(ja.rec.q_cmd[0], [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5])
    np.testing.assert_array_equal(ja.rec.q_cmd[1], gs.rec.q_cmd[0])
    assert not np.array_equal(ja.rec.x_tip, gs.rec.x_tip)
    assert ja.goals_reached_at[0] is not None  # the delayed loop still reaches fig5's goal


def _two_plants(fmu_a, fmu_b, *conns, **kw) -> System:
    comps = [FMUComponent("a", fmu_a, starts={"q": Q_START_DEFAULT}),
             FMUComponent("plant", fmu_b, starts={"q": Q_START_DEFAULT})]
    return System("two", comps, [connect(*c) for c in conns], 0.02, 0.1, monitor=None, **kw)


@pytest.mark.parametrize("conn,words", [
    (("a.q_cmdd", "plant.q_cmd"), ["a.q_cmdd", "plant.q_cmd", "no variable 'q_cmdd'"]),
    (("a.x_tip", "plant.q_cmd"), ["a.x_tip", "plant.q_cmd", "shape [3]", "shape [6]"]),
    (("a.q_cmd", "plant.q_cmd"), ["a.q_cmd", "plant.q_cmd", "causality 'input'"]),
    (("a.q", "plant.x_tip"), ["a.q", "plant.x_tip", "causality 'output'"]),
    (("a.x_tip[1]", "plant.q_cmd[3]"), ["a.x_tip[1]", "plant.q_cmd[3]", "unit 'm'", "unit 'N'"]),
    (("b.q", "plant.q_cmd"), ["b.q", "plant.q_cmd", "no component 'b'"]),
    (("a.q[7]", "plant.q_cmd[1]"), ["a.q[7]", "out of range"]),
])
def test_a_bad_connection_is_one_error_naming_both_ends(fmu_paths, conn, words) -> None:
    with pytest.raises(SystemDefinitionError) as ei:
        simulate_system(_two_plants(fmu_paths[2], fmu_paths[2], conn))
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_an_input_fed_twice_is_refused(fmu_paths) -> None:
    with pytest.raises(SystemDefinitionError, match=r"plant\.q_cmd\[2\] is already the end of a\.q\[2\]"):
        simulate_system(_two_plants(fmu_paths[2], fmu_paths[2], ("a.q[2]", "plant.q_cmd[2]"),
                                    ("a.q", "plant.q_cmd")))


@pytest.mark.parametrize("va,vb", [(2, 3), (3, 2), (3, 3)])
def test_element_wise_connections_across_fmi_versions(fmu_paths, va: int, vb: int) -> None:
    """a.q (structured q[1..6] or an array) drives plant.q_cmd element-wise, some elements crossed."""
    conns = [("a.q[1]", "plant.q_cmd[2]"), ("a.q[2]", "plant.q_cmd[1]"), ("a.q[3]", "plant.q_cmd[3]"),
             ("a.q[4]", "plant.q_cmd[4]"), ("a.q[5]", "plant.q_cmd[5]"), ("a.q[6]", "plant.q_cmd[6]")]
    comps = [FMUComponent("a", fmu_paths[va], starts={"q": [0.01, -0.02, 1.0, 2.0, 0.5, 1.5e5], "q_cmd": [0.01, -0.02, 1.0, 2.0, 0.5, 1.5e5]}),
             FMUComponent("plant", fmu_paths[vb], parameters={"tau": 0.0}, starts={"q": Q_START_DEFAULT})]
    res = simulate_system(System("x", comps, [connect(*c) for c in conns], 0.02, 0.1, monitor=None))
    # tau = 0: the plant's state is its set-point after each step: a's state, x and y swapped
    np.testing.assert_array_equal(res.rec.q[-1], [-0.02, 0.01, 1.0, 2.0, 0.5, 1.5e5])


def test_a_python_controller_input_nobody_feeds_is_named(fmu_paths) -> None:
    system, _, _ = closed_loop("fig5", "mfi", fmu=fmu_paths[2])
    conns = [c for c in system.connections if c.end_connector != "J"]
    with pytest.raises(SystemDefinitionError, match=r"controller 'controller' reads \['J'\], which no connection"):
        simulate_system(System(system.name, system.components, conns, system.dt, 1.0))


def test_a_start_without_set_point_on_a_calculated_state(fmu_paths) -> None:
    """An output without initial exact/approx and no declared set-point: refused before the run."""
    comps = [FMUComponent("plant", fmu_paths[2], starts={"x_tip": [0.0, 0.0, 0.1]})]
    with pytest.raises(StartValueError, match=r"x_tip.*initial='calculated'.*no set-point"):
        simulate_system(System("s", comps, [], 0.02, 0.1, monitor=None))

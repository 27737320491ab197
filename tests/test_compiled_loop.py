"""``sim.pair.compiled_loop``: the master's loop for SoftArmNav with both FMUs stepped from C.

The reference is the master's own Python loop (``cosim._loop``) with the same
:class:`NavFMUController`: the same recording (every plant channel, ``q_cmd`` and the
telemetry, NaN where nothing was sensed), the same goal times, ``done``, step count and
metrics, bit for bit; the same errors with the same part recorded.  The generic
:class:`~softarm_fmu.fmi.exchange.PairLoop` under it is checked on what SoftArmNav never
produces: a non-finite plant input.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from softarm_fmu.controller.core import PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.errors import ParameterError, RunIncomplete, ScenarioError
from softarm_fmu.fmi import exchange as X
from softarm_fmu.fmi import load_fmu
from softarm_fmu.sim.pair import CHUNK, _open_nav, compiled_loop, nav_parameters
from softarm_fmu.sim.run import execute
from softarm_fmu.studies.bench import _environment, nav_factory
from softarm_fmu.world.obstacles import Box
from softarm_fmu.world.scenario import load_scenario

TIMING = ("wall_time_s", "steps_per_s", "real_time_factor")


def _run(plant, nav, sc, kind: str, av: str, loop, **kw):  # noqa: ANN001, ANN202
    make, made = nav_factory(nav, (), sc, kind, av)
    try:
        return execute(sc, kind, fmu=plant, avoidance=av, make_controller=make, loop=loop, **kw), None
    except (RunIncomplete, ScenarioError) as exc:
        return getattr(exc, "partial", None), exc
    finally:
        for c in made:
            c.close()


def _assert_same(a, b) -> None:  # noqa: ANN001
    ra, rb = a.result.rec, b.result.rec
    assert sorted(ra.channels) == sorted(rb.channels)
    assert ra.n == rb.n and np.array_equal(ra.t, rb.t)
    for name in ra.channels:
        assert ra.channels[name].dtype == rb.channels[name].dtype, name
        assert np.array_equal(ra.channels[name], rb.channels[name], equal_nan=True), name
    assert a.result.steps == b.result.steps
    assert a.result.goals_reached_at == b.result.goals_reached_at
    assert a.result.done == b.result.done
    assert a.result.error == b.result.error
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING}  # noqa: E731
    assert repr(strip(a.metrics)) == repr(strip(b.metrics))


@pytest.mark.parametrize("av", ["tip", "body"])
@pytest.mark.parametrize("kind", ["mfi", "efp"])
@pytest.mark.parametrize("scenario", ["fig5", "fig6", "fig7"])
def test_the_paper_scenarios_record_the_same_as_the_masters_loop(fmu_paths, nav_paths, scenario, kind, av) -> None:
    plant, nav = load_fmu(fmu_paths[2]), load_fmu(nav_paths[2])
    sc = load_scenario(scenario)
    (a, ea), (b, eb) = (_run(plant, nav, sc, kind, av, loop) for loop in (None, compiled_loop))
    assert ea is None and eb is None
    assert a.result.steps > CHUNK  # several calls of the kernel
    _assert_same(a, b)


@pytest.mark.parametrize("fmi", [2, 3])
def test_random_scenes_record_the_same_as_the_masters_loop(fmu_paths, nav_paths, fmi) -> None:
    plant, nav = load_fmu(fmu_paths[fmi]), load_fmu(nav_paths[fmi])
    for seed in range(12 if fmi == 2 else 4):
        sc = _environment(seed, "paper").scenario
        for kind, av in (("mfi", "tip"), ("efp", "tip"), ("mfi", "body")):
            (a, ea), (b, eb) = (_run(plant, nav, sc, kind, av, loop) for loop in (None, compiled_loop))
            assert (ea is None) == (eb is None) and str(ea) == str(eb), (seed, kind, av)
            _assert_same(a, b)


def test_a_run_held_after_done_and_one_run_to_the_end(fmu_paths, nav_paths) -> None:
    plant, nav = load_fmu(fmu_paths[2]), load_fmu(nav_paths[2])
    sc = load_scenario("fig5")
    for kw in ({}, {"stop_when_done": False}):
        (a, _), (b, _) = (_run(plant, nav, sc, "mfi", "tip", loop, **kw) for loop in (None, compiled_loop))
        _assert_same(a, b)
    assert b.result.steps == round(sc.duration / 0.02)  # to the end when not stopped


def test_a_start_body_touching_an_obstacle_is_the_same_error(fmu_paths, nav_paths) -> None:
    sc = load_scenario("fig7")
    q = np.asarray(sc.q_start, dtype=float)
    sc = replace(sc, obstacles=[*sc.obstacles, Box([q[0] + 0.012, q[1], 0.04], [0.01, 0.03, 0.01])], duration=1.0)
    plant, nav = load_fmu(fmu_paths[2]), load_fmu(nav_paths[2])
    (a, ea), (b, eb) = (_run(plant, nav, sc, "mfi", "body", loop) for loop in (None, compiled_loop))
    assert isinstance(eb, type(ea)) and str(ea) == str(eb)
    assert "start body touches obstacle" in str(eb)
    if a is not None:
        _assert_same(a, b)


def test_only_a_controller_fmu_can_be_stepped_from_c(fmu_paths) -> None:
    with pytest.raises(ParameterError, match="compiled loop steps the controller FMU .*not a Controller"):
        execute(load_scenario("fig5"), "mfi", fmu=fmu_paths[2], loop=compiled_loop)


def test_without_a_compiler_it_is_the_masters_loop(fmu_paths, nav_paths, request) -> None:
    plant, nav = load_fmu(fmu_paths[2]), load_fmu(nav_paths[2])
    sc = load_scenario("fig6")
    a, _ = _run(plant, nav, sc, "mfi", "tip", None)
    request.getfixturevalue("no_compiler")  # from here on
    b, _ = _run(plant, nav, sc, "mfi", "tip", compiled_loop)
    assert X.library() is None
    _assert_same(a, b)


def test_a_non_finite_plant_input_stops_the_pair_loop_before_the_plant_sees_it(fmu_paths, nav_paths) -> None:
    plant_f, nav_f = load_fmu(fmu_paths[2]), load_fmu(nav_paths[2])
    sc = load_scenario("fig7")
    p = plant_f.instantiate("plant")
    try:
        p.set_float64("q", sc.q_start)
        p.set_float64("q_cmd", sc.q_start)
        p.enter_initialization(0.0, 1.0)
        p.exit_initialization()
        params = {**nav_parameters(Gains(), PlantInfo(), sc.goals, sc.obstacles, sc.q_start, "mfi"),
                  "q0": np.asarray(sc.q_start, dtype=float)}
        c, _ = _open_nav(nav_f, params, "nav", 0.0)
        try:
            names = ("q", "x_tip", "J", "kappa")
            p_out, c_in = p.reader(names), c.writer(names)
            c_out, p_in = c.reader(("q_cmd", "body_point")), p.writer(("q_cmd",))
            p_out.read()
            pl = X.PairLoop(p.exchange(p_in, p_out), c.exchange(c_in, c_out), list(range(28)),
                            [0, 1, 2, 6, 7, 8],  # body_point: NaN in tip mode
                            [nav_f.variable("goal_index")], [nav_f.variable("done")], 10, 0.02, None, 0)
            assert pl.run(10) == X.P_NONFINITE
            assert pl.k == 0 and pl.ctrl_step_made
            assert np.isnan(pl.ctrl_rows[0, 6:9]).all() and np.isfinite(pl.ctrl_rows[0, :6]).all()
            assert np.isnan(pl.plant_rows[1]).all()  # the plant was not stepped
            p.do_step(0.0, 0.02)  # and is still at t = 0, not in error
        finally:
            c.free()
    finally:
        p.free()

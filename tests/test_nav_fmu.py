"""SoftArmNav, the controller FMU: the same trajectories as the Python controller, its interface
declared once, its errors.

Agreement: the Python controller (``run.execute``, the Python master) and SoftArmNav
(``sim.pair.run_pair``, the two-FMU loop) drive the same plant FMU on fig5, fig6, fig7
(MFI and EFP) and on 100 bench seeds of each controller; the recorded ``x_tip`` and
``q_cmd`` are required to agree to 1e-9 -- and in fact are bit-identical (the C code
repeats the Python code's floating-point operations in the same order), which the
tests assert too.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.controller.core import PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.errors import FMUError, ParameterError
from softarm_fmu.fmi import load_fmu
from softarm_fmu.fmu import nav_build, nav_variables as nv
from softarm_fmu.resources import fmu_src_dir
from softarm_fmu.sim.pair import NavFMUController, _open_nav, _Typed, nav_parameters, run_pair
from softarm_fmu.sim.run import execute
from softarm_fmu.world.obstacles import Sphere
from softarm_fmu.world.scenario import Goal, load_scenario

TOL = 1e-9
#: Bench seeds compared per controller.
N_SEEDS = int(os.environ.get("SOFTARM_NAV_SEEDS", "100"))


def _compare(sc, kind: str, plant, nav) -> dict:
    """Python controller vs SoftArmNav on one scenario: deviations and identity."""
    o = execute(sc, kind, fmu=plant)
    r = o.result.rec
    params = nav_parameters(Gains(), o.result.plant, sc.goals, sc.obstacles, sc.q_start, kind)
    p = run_pair(plant, nav, params, sc.q_start, float(sc.duration))
    same_len = len(r.t) == len(p.t)
    n = min(len(r.t), len(p.t))
    dx = float(np.max(np.abs(r.x_tip[:n] - p.x_tip[:n])))
    dq = float(np.max(np.abs(r.q_cmd[:n - 1] - p.q_cmd[:n - 1]))) if n > 1 else 0.0
    identical = (same_len and np.array_equal(r.x_tip, p.x_tip) and np.array_equal(r.q_cmd[:-1], p.q_cmd[:-1])
                 and np.array_equal(r.xdot[:-1], p.xdot[:-1]) and np.array_equal(r.goal_index[:-1], p.goal_index[:-1]))
    return {"dx": dx, "dq": dq, "same_len": same_len, "identical": bool(identical),
            "goals": (o.result.goals_reached_at, p.goals_reached_at), "done": (o.result.done, p.done),
            "steps": (o.result.steps, p.steps)}


# --------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("kind", ["mfi", "efp"])
@pytest.mark.parametrize("name", ["fig5", "fig6", "fig7"])
def test_scenarios_same_trajectories(name, kind, fmi, fmu_paths, nav_paths):
    c = _compare(load_scenario(name), kind, fmu_paths[fmi], nav_paths[fmi])
    print(f"{name} {kind} FMI {fmi}: max |dx_tip| = {c['dx']:.3g} m, max |dq_cmd| = {c['dq']:.3g}, "
          f"steps {c['steps']}, identical {c['identical']}")
    assert c["same_len"] and c["dx"] <= TOL and c["dq"] <= TOL
    assert c["goals"][0] == c["goals"][1] and c["done"][0] == c["done"][1]
    assert c["identical"]


@pytest.mark.parametrize("kind", ["mfi", "efp"])
def test_bench_seeds_same_trajectories(kind, fmu_paths, nav_paths):
    from softarm_fmu.evaluation.environments import generate

    worst_dx = worst_dq = 0.0
    identical, bad = 0, []
    for seed in range(N_SEEDS):
        sc = generate(seed, "paper").scenario
        c = _compare(sc, kind, fmu_paths[2], nav_paths[2])
        worst_dx, worst_dq = max(worst_dx, c["dx"]), max(worst_dq, c["dq"])
        identical += c["identical"]
        if not (c["same_len"] and c["dx"] <= TOL and c["dq"] <= TOL and c["goals"][0] == c["goals"][1]):
            bad.append((seed, c))
    print(f"bench {kind}: {identical}/{N_SEEDS} seeds bit-identical; max |dx_tip| = {worst_dx:.3g} m, "
          f"max |dq_cmd| = {worst_dq:.3g}")
    assert not bad, bad[:3]
    assert identical == N_SEEDS


def test_through_the_python_master(fmu_paths, nav_paths):
    """NavFMUController under cosim.simulate: same recording, telemetry and metrics as the Python controller."""
    sc = load_scenario("fig7")
    ref = execute(sc, "mfi", fmu=fmu_paths[2])
    made = []

    def factory(p):
        made.append(NavFMUController(nav_paths[2], nav_parameters(Gains(), p, sc.goals, sc.obstacles,
                                                                  sc.q_start, "mfi")))
        return made[0]

    try:
        o = execute(sc, "mfi", fmu=fmu_paths[2], make_controller=factory)
    finally:
        for c in made:
            c.close()
    a, b = ref.result.rec, o.result.rec
    for ch in ("x_tip", "q", "q_cmd", "xdot", "r_o", "goal_index"):
        assert np.array_equal(getattr(a, ch), getattr(b, ch), equal_nan=True), ch
    assert ref.result.goals_reached_at == o.result.goals_reached_at
    skip = {"wall_time_s", "fmu", "steps_per_s"}
    assert {k: v for k, v in ref.metrics.items() if k not in skip} == \
        {k: v for k, v in o.metrics.items() if k not in skip}


def test_instances_are_independent(fmu_paths, nav_paths):
    """Two instances stepped alternately with different inputs equal each run alone."""
    sc = load_scenario("fig5")
    rec = execute(sc, "mfi", fmu=fmu_paths[2]).result.rec
    n = 200

    def ctrl(kind):
        c = NavFMUController(nav_paths[2], nav_parameters(Gains(), PlantInfo(), sc.goals, sc.obstacles,
                                                          sc.q_start, kind))
        c.reset(rec.q[0], rec.x_tip[0])
        return c

    alone = []
    with ctrl("mfi") as a:
        alone = [a.step(rec.q[k], rec.x_tip[k], rec.J[k], rec.kappa[k]) for k in range(n)]
    with ctrl("mfi") as a, ctrl("efp") as b:
        for k in range(n):
            b.step(rec.q[n - 1 - k], rec.x_tip[n - 1 - k], rec.J[n - 1 - k], rec.kappa[n - 1 - k])
            assert np.array_equal(a.step(rec.q[k], rec.x_tip[k], rec.J[k], rec.kappa[k]), alone[k])


# --------------------------------------------------------------------------- declared once
def test_committed_header_matches_the_table():
    assert (fmu_src_dir(nav_build.MODEL) / nav_build.HEADER).read_text() == nav_build.vr_header()


def test_defaults_match_the_controller_and_plant():
    g = Gains()
    for k, v in nv.GAIN_DEFAULTS.items():
        assert getattr(g, "lambda_" if k == "lambda" else k) == v, k
    assert nv.by_name("r_ref").start == g.r_ref
    p = PlantInfo()
    for k in ("r", "E", "p0", "l0", "q_min", "q_max"):
        assert nv.by_name(k).start == tuple(np.atleast_1d(getattr(p, k)).tolist()), k
    assert nv.by_name("clearance_radius").start == (p.r,)


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_description_is_generated_from_the_table(fmi, nav_paths):
    fmu = nav_paths[fmi]
    with zipfile.ZipFile(fmu) as zf:
        text = zf.read("modelDescription.xml").decode()
        c_names = sorted(n.split("/", 1)[1] for n in zf.namelist() if n.startswith("sources/") and n.endswith(".c"))
        header = zf.read(f"sources/{nav_build.HEADER}").decode()
    root = ET.fromstring(text)
    token = root.get("guid") if fmi == 2 else root.get("instantiationToken")
    assert text == nav_build.model_description(fmi, token, c_names if fmi == 2 else ())
    assert header == nav_build.vr_header()
    f = load_fmu(fmu)
    for v in nv.VARIABLES:
        ref = f.variable(v.name)
        assert ref.type == v.type and ref.shape == v.shape and ref.causality == v.causality, v.name
        assert ref.vrs == (tuple(range(v.vr, v.vr + v.size)) if fmi == 2 else (v.vr,)), v.name


# --------------------------------------------------------------------------- errors
def test_capacity_is_an_error_naming_count_and_capacity(nav_paths):
    obs = [Sphere([1.0 + i, 0.0, 0.1], 0.01) for i in range(nv.MAX_OBSTACLES + 1)]
    with pytest.raises(ParameterError, match=r"17 obstacles; SoftArmNav holds at most 16"):
        nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], obs, (0, 0, 0.5, 0.5, 0.5, 1.2e5))
    goals = [Goal([0.1, 0, 0.1])] * (nv.MAX_GOALS + 1)
    with pytest.raises(ParameterError, match=r"9 goals; SoftArmNav holds 1 to 8"):
        nav_parameters(Gains(), PlantInfo(), goals, [], (0, 0, 0.5, 0.5, 0.5, 1.2e5))
    f = load_fmu(nav_paths[2])
    inst = f.instantiate("cap")
    try:
        with pytest.raises(FMUError, match=r"n_obstacles = 17 exceeds the capacity of 16 obstacles"):
            _Typed(inst).set_int(f.variable("n_obstacles"), [17])
    finally:
        inst.free()


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name, value, message", [
    ("K_v", -1.0, r"K_v = -1 must be > 0"),
    ("clearance_radius", 0.05, r"clearance_radius = 0.05 must be in \[0, r_l = 0.04\)"),
    ("goal_tol", 0.0, r"goal_tol\[1\] = 0 must be > 0"),
    ("r_ref", [0.0, 0.5, 0.0], r"r_ref = \(0, 0.5, 0\) must be a unit vector"),
])
def test_bad_parameter_is_an_fmi_error_naming_it(fmi, name, value, message, nav_paths):
    params = nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], [], (0, 0, 0.5, 0.5, 0.5, 1.2e5))
    ref = nv.by_name(name)
    params[name] = np.resize(np.asarray(value, dtype=float), ref.size) if name != "goal_tol" \
        else np.r_[value, params[name][1:]]
    with pytest.raises(FMUError, match=message):
        _open_nav(load_fmu(nav_paths[fmi]), params, "bad", 0.0)


def test_non_finite_value_and_bad_obstacle(nav_paths):
    f = load_fmu(nav_paths[2])
    params = nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], [Sphere([0.3, 0, 0.1], 0.02)],
                            (0, 0, 0.5, 0.5, 0.5, 1.2e5))
    p = {**params, "obs_radius": np.r_[-0.02, params["obs_radius"][1:]]}
    with pytest.raises(FMUError, match=r"obs_radius\[1\] = -0.02 must be > 0 \(obstacle 1 is a sphere\)"):
        _open_nav(f, p, "bad", 0.0)
    p = {**params, "goal_pos": np.r_[np.nan, params["goal_pos"][1:]]}
    with pytest.raises(FMUError, match=r"goal_pos\[1,1\] = nan must be finite"):
        _open_nav(f, p, "bad", 0.0)


@pytest.mark.parametrize("fmi", [2, 3])
def test_step_other_than_dt_is_an_error(fmi, nav_paths):
    params = nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], [], (0, 0, 0.5, 0.5, 0.5, 1.2e5))
    inst, _ = _open_nav(load_fmu(nav_paths[fmi]), params, "h", 0.0)
    try:
        with pytest.raises(FMUError, match=r"communicationStepSize = 0.01 differs from the control period dt = 0.02"):
            inst.do_step(0.0, 0.01)
    finally:
        inst.free()


def test_q_cmd_is_q0_before_the_first_step(nav_paths):
    q0 = (0.01, -0.02, 1.0, 2.0, 3.0, 1.3e5)
    params = nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], [], q0)
    inst, _ = _open_nav(load_fmu(nav_paths[3]), params, "q0", 0.0)
    try:
        assert inst.get_float64("q_cmd").tolist() == list(q0)
    finally:
        inst.free()


# --------------------------------------------------------------------------- external tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_validation_tools_accept_softarmnav(fmi, nav_paths):
    """fmpy validate and fmutool -check pass; libcosimpy loads and steps the FMI 2.0 FMU (3.0: N/A)."""
    from softarm_fmu.fmu.validate import validate

    verdicts = {v.tool: v for v in validate([nav_paths[fmi]])}
    assert verdicts["fmpy validate"].status == "PASS", verdicts["fmpy validate"].detail
    assert verdicts["fmutool -check"].status == "PASS", verdicts["fmutool -check"].detail
    assert verdicts["libcosimpy"].status == ("PASS" if fmi == 2 else "N/A"), verdicts["libcosimpy"].detail
    if fmi == 2:
        assert "q_cmd = " in verdicts["libcosimpy"].detail

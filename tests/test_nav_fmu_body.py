"""SoftArmNav in body avoidance mode: the same trajectories as the Python controller, its
telemetry, its start check and its parameter checks.

Agreement.  The C code repeats the Python controller's scalar operations in order; the numpy
linear algebra of body mode (matrix products, ``np.linalg.solve``/``det``, the SVD of the safety
layer) is replaced by plain sums, Gaussian elimination and a one-sided Jacobi SVD, so a body-mode
step agrees with Python to rounding, not bit for bit.  Three measurements per run:

* **closed loop** -- the Python controller (``run.execute``) and SoftArmNav (``sim.pair.run_pair``)
  each driving the plant FMU: max ``|dx_tip|`` [m], max ``|dq_cmd|`` (absolute, and divided by
  the actuator ranges ``q_max - q_min``), the step of the first difference;
* **replay** -- both controllers fed the same plant outputs (the Python run's recording) step by
  step: the per-step agreement without the plant's feedback (must stay <= ``REPLAY_TOL`` of the
  ranges, and the telemetry ``body_point``/``body_s`` must be NaN at the same steps);
* where the closed loop differs by more than ``TOL`` (``x_tip`` in m, ``q_cmd`` relative to the
  ranges): the run counts as amplified floating-point order only if its first difference is one
  rounding (``FIRST_TOL``) and either (a) the difference jumps from rounding level
  (``BEFORE_TOL``) to above ``JUMP`` at a step where the closest arc point of the acting body
  reading took another golden-section bracket (``body_s`` apart by 1e-8..1e-7 m: a comparison of
  two nearly equal distances flipped, a discrete switch of resolution ``GOLDEN_TOL``), or (b)
  **the Python controller against itself** -- ``np.linalg.solve`` as ``inv(A) @ b`` and the
  Jacobian interpolation summed backwards, the same mathematics in another floating-point order --
  diverges as much (beyond ``TOL`` or ``AMPLIFIED_RATIO`` of the C deviation).  Anything else fails.

A run within ``TOL`` must also reach the same goals at the same steps (``goals_reached_at``).

CI time: the 100 body-distribution seeds run with MFI (the bench's body environment) at the
environment's own duration, and with EFP cut to ``EFP_DURATION_S`` (``SOFTARM_NAV_BODY_SEEDS``
overrides the count); measured 45 s for the whole file on 2 shared cores.
"""
from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from softarm_fmu.controller import body as body_mod
from softarm_fmu.controller.core import Controller, PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.errors import FMUError, ParameterError, RunIncomplete, ScenarioError
from softarm_fmu.fmi import load_fmu
from softarm_fmu.fmu import nav_variables as nv
from softarm_fmu.sim.pair import NavFMUController, _open_nav, _Typed, nav_parameters, run_pair
from softarm_fmu.sim.run import execute
from softarm_fmu.world.obstacles import Box, Sphere
from softarm_fmu.world.scenario import Goal, Scenario, load_scenario

TOL = 1e-9
#: Replay (same inputs every step): max |dq_cmd| / (q_max - q_min), for runs within TOL.  Not
#: 1e-15: with blocked actuators the safety layer's restoration solve is damped by only 1e-7 of
#: its trace, so rounding of the two solvers differs by up to ~1e-16 * 1e7 (measured: 3e-11,
#: seed 30) -- in Python with numpy's LU as much as in C.
REPLAY_TOL = TOL
#: Closed loop: the first difference, relative to the ranges, is one rounding.
FIRST_TOL = 1e-14
#: A closed-loop difference above this fraction of the ranges counts as a jump ...
JUMP = 1e-12
#: ... which must come from rounding level (the largest difference before it).
BEFORE_TOL = 1e-13
#: Python reordered against Python must reach at least this fraction of the C deviation.
AMPLIFIED_RATIO = 1e-2
N_SEEDS = int(os.environ.get("SOFTARM_NAV_BODY_SEEDS", "100"))
EFP_DURATION_S = 4.0
#: A body seed where the safety layer acts (420 steps) and the closed loop stays within TOL.
SAFETY_SEED = 83


def _params(sc, kind: str, plant, **kw) -> dict:
    return nav_parameters(Gains(), plant, sc.goals, sc.obstacles, sc.q_start, kind, avoidance="body", **kw)


def _jacobian_at_reversed(J_body, sigma):
    """:func:`softarm_fmu.controller.body.jacobian_at` with its three terms summed in reverse order."""
    Jb = np.asarray(J_body, dtype=float)
    n = Jb.shape[0]
    x = sigma * (n - 1)
    k = min(max(int(round(x)), 1), n - 2)
    t = x - k
    return 0.5 * t * (t + 1.0) * Jb[k + 1] + (1.0 - t * t) * Jb[k] + 0.5 * t * (t - 1.0) * Jb[k - 1]


def _python(sc, kind: str, plant_fmu, reorder: bool = False, safety: bool = True):
    """The Python controller's body-mode run (``reorder``: the same mathematics in another floating-point
    order -- ``np.linalg.solve(A, b)`` as ``inv(A) @ b`` and the Jacobian interpolation summed backwards;
    ``safety=False``: ``Controller(safety=False)``, the far field only)."""
    kw = {}
    if not safety:
        def make(p):
            return Controller(Gains(), PlantInfo.from_values(p), sc.goals, Sensor(sc.obstacles, Gains().r_l),
                              kind=kind, avoidance="body", safety=False)

        kw["make_controller"] = make
    if not reorder:
        return execute(sc, kind, fmu=plant_fmu, avoidance="body", **kw)
    import softarm_fmu.controller.core as core

    solve, jat = np.linalg.solve, core.jacobian_at
    np.linalg.solve = lambda A, b: np.linalg.inv(A) @ b
    core.jacobian_at = _jacobian_at_reversed
    try:
        return execute(sc, kind, fmu=plant_fmu, avoidance="body", **kw)
    finally:
        np.linalg.solve, core.jacobian_at = solve, jat


def _deviation(a_x, a_q, b_x, b_q, span) -> dict:
    n = min(len(a_x), len(b_x))
    dx = float(np.max(np.abs(a_x[:n] - b_x[:n])))
    dq = np.abs(a_q[:n - 1] - b_q[:n - 1])
    rel = np.max(dq / span, axis=1) if n > 1 else np.zeros(1)
    nz = np.flatnonzero(rel > 0)
    return {"dx": dx, "dq": float(np.max(dq)) if n > 1 else 0.0, "dq_rel": float(np.max(rel)),
            "first": int(nz[0]) if nz.size else -1, "first_rel": float(rel[nz[0]]) if nz.size else 0.0}


def _switch(rec, p, span) -> dict:
    """The step where the closed-loop difference first exceeds ``JUMP`` of the ranges, the largest
    difference before it, and whether the closest arc point of the acting body reading took another
    golden-section bracket there (``body_s`` apart by more than rounding, at most 10 ``GOLDEN_TOL``) or
    a reading acted in one run only."""
    n = min(rec.n, len(p.t))
    rel = np.max(np.abs(rec.q_cmd[:n - 1] - p.q_cmd[:n - 1]) / span, axis=1)
    over = np.flatnonzero(rel > JUMP)
    if not over.size:
        return {"jump_at": -1, "before": float(np.max(rel)) if rel.size else 0.0, "switch": False}
    k = int(over[0])
    a, b = rec.channels["body_s"][k], p.extra["body_s"][k]
    flip = bool(np.isnan(a) != np.isnan(b))
    ds = 0.0 if np.isnan(a) or np.isnan(b) else abs(float(a - b))
    return {"jump_at": k, "before": float(np.max(rel[:k])) if k else 0.0, "ds": ds,
            "switch": flip or 1e-12 < ds <= 10 * body_mod.GOLDEN_TOL}


def _replay(sc, kind: str, o, nav, safety: bool = True) -> dict:
    """Python controller and SoftArmNav fed the Python run's plant outputs, step by step."""
    rec, plant = o.result.rec, o.result.plant
    span = np.asarray(plant.q_max) - np.asarray(plant.q_min)
    pc = Controller(Gains(), PlantInfo.from_values(plant), sc.goals, Sensor(sc.obstacles, Gains().r_l), kind=kind,
                    avoidance="body", safety=safety)
    pc.reset(rec.q[0], rec.x_tip[0])
    worst = worst_tele = 0.0
    safety_steps = guarded = 0
    nan_same = True
    with NavFMUController(nav, _params(sc, kind, plant, safety=safety)) as fc:
        fc.reset(rec.q[0], rec.x_tip[0])
        for k in range(rec.n - 1):
            args = [rec.channels[n][k] for n in pc.inputs]
            a, b = pc.step(*args), fc.step(*args)
            worst = max(worst, float(np.max(np.abs(a - b) / span)))
            safety_steps += pc._safety_active > 0
            guarded += bool(pc.body_readings) and pc._safety_active == 0
            ta, tb = pc.telemetry_values(), fc.telemetry_values()
            if (ta[3] is None) != (tb[3] is None):
                nan_same = False
            elif ta[3] is not None:
                worst_tele = max(worst_tele, float(np.max(np.abs(np.asarray(ta[3]) - tb[3]))), abs(ta[4] - tb[4]))
    return {"replay_rel": worst, "tele": worst_tele, "nan_same": nan_same, "safety_steps": safety_steps,
            "far_field_steps": guarded}


def _compare(sc, kind: str, plant_fmu, nav, replay: bool = True, safety: bool = True) -> dict:
    o = _python(sc, kind, plant_fmu, safety=safety)
    r = o.result
    span = np.asarray(r.plant.q_max) - np.asarray(r.plant.q_min)
    p = run_pair(plant_fmu, nav, _params(sc, kind, r.plant, safety=safety), sc.q_start, float(sc.duration))
    c = _deviation(r.rec.x_tip, r.rec.q_cmd, p.x_tip, p.q_cmd, span)
    c.update(plant=r.plant, pair=p, same_len=len(r.rec.t) == len(p.t), goals=r.goals_reached_at == p.goals_reached_at,
             done=r.done == p.done)
    c.update(_switch(r.rec, p, span))
    c["within"] = c["dx"] <= TOL and c["dq_rel"] <= TOL and c["same_len"] and c["goals"] and c["done"]
    if replay or not c["within"]:
        c.update(_replay(sc, kind, o, nav, safety=safety))
    if not c["within"]:
        o2 = _python(sc, kind, plant_fmu, reorder=True, safety=safety).result
        c["python_reordered"] = _deviation(r.rec.x_tip, r.rec.q_cmd, o2.rec.x_tip, o2.rec.q_cmd, span)
    return c


def _assert_agrees(c: dict, what: str) -> None:
    if c["within"]:
        if "replay_rel" in c:
            assert c["replay_rel"] <= REPLAY_TOL and c["nan_same"] and c["tele"] <= TOL, (what, c)
        return
    # amplified floating-point order: one rounding first, then either a discrete switch (the
    # golden-section bracket of the closest arc point) where the difference jumps from rounding
    # level, or Python against itself (reordered) diverges as much (beyond TOL, or at least
    # AMPLIFIED_RATIO of the C deviation)
    assert c["first_rel"] <= FIRST_TOL, (what, c)
    if c["switch"] and c["before"] <= BEFORE_TOL:
        return
    pr = c["python_reordered"]
    assert pr["dx"] > TOL or pr["dq_rel"] > TOL or pr["dx"] >= AMPLIFIED_RATIO * c["dx"] \
        or pr["dq_rel"] >= AMPLIFIED_RATIO * c["dq_rel"], (what, c)


def _line(what: str, c: dict) -> str:
    s = (f"{what}: max |dx_tip| = {c['dx']:.2e} m, max |dq_cmd| = {c['dq']:.2e} ({c['dq_rel']:.1e} of range), "
         f"first difference at step {c['first']} ({c['first_rel']:.1e}), goals equal {c['goals']}")
    if "replay_rel" in c:
        s += f", replay {c['replay_rel']:.1e}, safety steps {c['safety_steps']}"
    if c.get("jump_at", -1) >= 0:
        s += (f"; jump at step {c['jump_at']} from {c['before']:.1e}"
              + (f" with a golden-section switch (|d body_s| = {c['ds']:.1e} m)" if c["switch"] else ""))
    if "python_reordered" in c:
        s += f"; Python vs Python(inv) max |dx_tip| = {c['python_reordered']['dx']:.2e} m"
    return s


# --------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("kind", ["mfi", "efp"])
@pytest.mark.parametrize("name", ["fig5", "fig6", "fig7"])
def test_scenarios_same_trajectories_body(name, kind, fmi, fmu_paths, nav_paths):
    c = _compare(load_scenario(name), kind, fmu_paths[fmi], nav_paths[fmi])
    print(_line(f"{name} {kind} FMI {fmi}", c))
    _assert_agrees(c, name)


@pytest.mark.parametrize("kind", ["mfi", "efp"])
def test_body_seeds_same_trajectories(kind, fmu_paths, nav_paths):
    from softarm_fmu.evaluation.environments import generate

    within, amplified, lines = 0, [], []
    worst = {"dx": 0.0, "dq_rel": 0.0}
    for seed in range(N_SEEDS):
        sc = generate(seed, "body").scenario
        if kind == "efp":
            sc = replace(sc, duration=min(float(sc.duration), EFP_DURATION_S))
        c = _compare(sc, kind, fmu_paths[2], nav_paths[2], replay=False)
        lines.append(_line(f"seed {seed}", c))
        _assert_agrees(c, f"seed {seed}")
        if c["within"]:
            within += 1
            worst = {k: max(worst[k], c[k]) for k in worst}
        else:
            amplified.append(seed)
    print("\n".join(lines))
    print(f"body seeds {kind}: {within}/{N_SEEDS} within {TOL} (max |dx_tip| {worst['dx']:.2e} m, "
          f"|dq_cmd| {worst['dq_rel']:.1e} of range); amplified floating-point order: {amplified}")


def test_safety_layer_is_exercised_and_agrees(fmu_paths, nav_paths):
    """A seed where the safety layer acts: the replay agrees step by step, SVD branch included."""
    from softarm_fmu.evaluation.environments import generate

    c = _compare(generate(SAFETY_SEED, "body").scenario, "mfi", fmu_paths[2], nav_paths[2])
    print(_line(f"seed {SAFETY_SEED}", c))
    assert c["within"] and c["safety_steps"] > 100 and c["far_field_steps"] > 0, c
    _assert_agrees(c, f"seed {SAFETY_SEED}")


# --------------------------------------------------------------------------- telemetry
def test_telemetry_through_the_python_master(fmu_paths, nav_paths):
    """NavFMUController under the Python master records body_point / body_s as the Python controller.

    Closed loop, so the arc point is compared to 10x the golden-section resolution: its search
    (resolution ``GOLDEN_TOL`` = 1e-7 m of arc) takes another bracket when a comparison of two
    nearly equal distances flips with a tip 1e-12 m away (the replay, with the same inputs,
    agrees to ``TOL``: :func:`_replay`)."""
    sc = load_scenario("fig7")
    ref = execute(sc, "mfi", fmu=fmu_paths[2], avoidance="body")
    made = []

    def factory(p):
        made.append(NavFMUController(nav_paths[2], _params(sc, "mfi", p)))
        return made[0]

    try:
        o = execute(sc, "mfi", fmu=fmu_paths[2], make_controller=factory)
    finally:
        for c in made:
            c.close()
    a, b = ref.result.rec, o.result.rec
    assert made[0].inputs == ("q", "x_tip", "J", "kappa", "phi", "length", "J_body")
    for ch in ("body_point", "body_s"):
        x, y = a.channels[ch], b.channels[ch]
        assert np.array_equal(np.isnan(x), np.isnan(y)), ch
        assert np.nanmax(np.abs(x - y)) <= 10 * body_mod.GOLDEN_TOL, ch
    assert np.any(np.isfinite(a.channels["body_s"]))  # some body reading acted
    assert ref.result.goals_reached_at == o.result.goals_reached_at


def test_tip_mode_reports_no_body_telemetry(nav_paths):
    sc = load_scenario("fig7")
    params = nav_parameters(Gains(), PlantInfo(), sc.goals, sc.obstacles, sc.q_start, "mfi")
    inst, _ = _open_nav(load_fmu(nav_paths[2]), params, "tip", 0.0)
    try:
        inst.do_step(0.0, 0.02)
        assert np.all(np.isnan(inst.get_float64("body_point")))
        assert np.isnan(np.asarray(inst.get_float64("body_s")).reshape(-1)[0])
    finally:
        inst.free()


# --------------------------------------------------------------------------- start check
def _touching_start() -> Scenario:
    sc = load_scenario("fig7")
    # a box around the shaft at mid-height of the straight start arm
    q = np.asarray(sc.q_start, dtype=float)
    ob = Box([q[0] + 0.012, q[1], 0.04], [0.01, 0.03, 0.01])
    return replace(sc, obstacles=[*sc.obstacles, ob], duration=1.0)


@pytest.mark.parametrize("fmi", [2, 3])
def test_start_body_touching_an_obstacle_is_an_error(fmi, fmu_paths, nav_paths):
    sc = _touching_start()
    k = len(sc.obstacles) - 1
    # Python: the controller's ScenarioError ends the run (RunIncomplete names it)
    with pytest.raises((ScenarioError, RunIncomplete), match=rf"start body touches obstacle {k} \(box"):
        execute(sc, "mfi", fmu=fmu_paths[fmi], avoidance="body")
    with pytest.raises(ScenarioError, match=rf"start body touches obstacle {k} \(obs_kind\[{k + 1}\] = 3, a box "
                                            r"centred at \(.*\)\): the arm's tube \(radius 0.015 m\) is .* m "
                                            r"from it at arc length .* m"):
        run_pair(fmu_paths[fmi], nav_paths[fmi], _params(sc, "mfi", PlantInfo()), sc.q_start, 1.0)
    # the plain FMI call: an error status with the message in the log
    inst, _ = _open_nav(load_fmu(nav_paths[fmi]), _params(sc, "mfi", PlantInfo()), "start", 0.0)
    try:
        o = execute(replace(sc, obstacles=sc.obstacles[:-1]), "mfi", fmu=fmu_paths[fmi], avoidance="body",
                    stop_when_done=False)
        rec = o.result.rec
        for n in ("q", "x_tip", "J", "kappa", "phi", "length", "J_body"):
            inst.set_float64(n, rec.channels[n][0])
        with pytest.raises(FMUError, match=r"DoStep.*status Error|Error") as ei:
            inst.do_step(0.0, 0.02)
        assert f"start body touches obstacle {k}" in str(ei.value)
    finally:
        inst.free()


# --------------------------------------------------------------------------- parameters
def test_body_defaults_match_the_controller():
    assert nv.BODY_DEFAULTS == {"d_stop": body_mod.D_STOP, "k_safe": body_mod.K_SAFE}
    assert nv.N_BODY == nv.by_name("J_body").shape[0]
    assert nv.by_name("avoidance").start == (nv.AVOIDANCE["tip"],)  # tip stays the default
    assert nv.by_name("safety").start == (1,)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name, value, message", [
    ("d_stop", -0.001, r"d_stop = -0.001 must be >= 0"),
    ("k_safe", 0.0, r"k_safe = 0 must be > 0"),
])
def test_bad_body_parameter_is_an_fmi_error(fmi, name, value, message, nav_paths):
    params = _params(load_scenario("fig7"), "mfi", PlantInfo())
    params[name] = np.array([value])
    with pytest.raises(FMUError, match=message):
        _open_nav(load_fmu(nav_paths[fmi]), params, "bad", 0.0)


@pytest.mark.parametrize("fmi", [2, 3])
def test_bad_mode_codes_are_refused_at_set_time(fmi, nav_paths):
    f = load_fmu(nav_paths[fmi])
    for name, value, message in (("avoidance", 2, r"avoidance = 2 is not an avoidance mode \(0 tip, 1 body\)"),
                                 ("safety", 5, r"safety = 5 must be 0 \(safety layer off\) or 1 \(on\)")):
        inst = f.instantiate("codes")
        try:
            with pytest.raises(FMUError, match=message):
                _Typed(inst).set_int(f.variable(name), [value])
        finally:
            inst.free()
    with pytest.raises(ParameterError, match=r"avoidance must be one of \['tip', 'body'\], got 'arm'"):
        nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0, 0.1])], [], (0, 0, 0.5, 0.5, 0.5, 1.2e5),
                       avoidance="arm")


def test_safety_off_matches_the_python_ablation(fmu_paths, nav_paths):
    """safety = 0 is Controller(safety=False): the far field only, under the same agreement rule as
    every other run here (within ``TOL``, or amplified floating-point order), and unlike safety on."""
    from softarm_fmu.evaluation.environments import generate

    sc = generate(SAFETY_SEED, "body").scenario
    c = _compare(sc, "mfi", fmu_paths[2], nav_paths[2], safety=False)
    print(_line(f"seed {SAFETY_SEED} safety off", c))
    _assert_agrees(c, f"seed {SAFETY_SEED} safety off")
    assert c["goals"] and c["done"], c
    off = c["pair"]
    on = run_pair(fmu_paths[2], nav_paths[2], _params(sc, "mfi", c["plant"]), sc.q_start, float(sc.duration))
    n = min(len(on.t), len(off.t))
    assert not np.array_equal(on.q_cmd[:n], off.q_cmd[:n])


def test_body_mode_needs_the_plant_outputs(nav_paths):
    """A plant without J_body: a ParameterError naming what is missing, before any step."""
    with pytest.raises(ParameterError, match=r"body avoidance needs the plant outputs"):
        run_pair(nav_paths[2], nav_paths[2], _params(load_scenario("fig7"), "mfi", PlantInfo()),
                 load_scenario("fig7").q_start, 0.1)

"""``softarm bench``: both controllers in randomised environments, success rates with Wilson intervals.

The environments and their two distributions (``paper``, ``clutter``) are described in
:mod:`softarm_fmu.evaluation.environments`.

Both controllers run in every environment (FMI 2.0 by default, default actuator
dynamics); each run is one row of ``runs.csv``.  A run's failure cause is, in
this order of precedence: ``error`` (the FMU or controller failed),
``tip_collision`` (the tip point inside a solid, or its path touching a plate
between samples, :meth:`~softarm_fmu.world.obstacles.Obstacle.segment_distance`),
``body_collision`` (a backbone sample closer than ``r`` to an obstacle; the row
says which sample is deepest, 0 being the base, and whether it is the tip end,
sample N-1, or the shaft),
``stall`` (goal not reached, ``stalled``: slower than 1 mm/s for 2 s farther than
``r_gl`` from the goal), ``stopped_short`` (goal not reached, at rest at the end,
i.e. mean speed over the last 2 s below 1 mm/s, within ``r_gl`` of it: an
equilibrium off the goal) and ``timeout`` (goal not reached in the environment's
duration ``ceil(2.5 |goal - start tip| / v_d + 10 s)``, still moving).
``summary.json`` / the printed summary give per controller the success rate
with its Wilson 95 % interval, the failure causes, the success per obstacle
class and the number of runs that reached every goal *but* collided (the
claim that MFI never collides where it reports reaching the goal); ``summary.json`` also
how the bench ran (``executor``: ``serial``, ``K processes`` or the Dask cluster; ``engine``,
``wall_time_s``).

``--engine c`` runs the controller FMU SoftArmNav (:mod:`softarm_fmu.sim.pair`,
:class:`~softarm_fmu.sim.pair.NavFMUController`) in place of the Python controller, under
the same master, recording, metrics and rows; the C code repeats the Python controller's
arithmetic, so tip-mode rows are the python engine's, column for column (body mode agrees to
rounding, which the closed loop can amplify).  Body mode needs SoftArmNav's body mode
(:func:`check_engine`).
"""
from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import numbers
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..evaluation.environments import check_duration, check_seed, environment_dict, generate, resolve_spec
from ..errors import ParameterError, RunInterrupted, SoftArmError
from ..controller.gains import Gains
from ..evaluation.metrics import STALL_SPEED_M_S, STALL_TIME_S, obstacle_clearances, wilson_interval
from ..world import distance_kernel

__all__ = [
    "run_one",
    "run_bench",
    "run_guarded",
    "summarise",
    "format_summary",
    "write_csv",
    "cli_bench",
    "CONTROLLERS",
    "ENGINES",
    "FAILURE_CAUSES",
    "check_engine",
    "nav_factory",
    "REFERENCE",
]

CONTROLLERS: tuple[str, ...] = ("mfi", "efp")
#: Avoidance modes a bench compares (body first: the default).
MODES: tuple[str, ...] = ("body", "tip")
#: Obstacle classes counted per row (``n_<kind>``) and summarised.
KINDS: tuple[str, ...] = ("wall", "plate", "sphere", "float_sphere", "float_plate", "low_sphere",
                          "floor_box", "curtain", "fence")
#: Controller label of the reachability reference runs (MFI, obstacles removed).
REFERENCE = "mfi_free"
#: Closed-loop engines: the Python controller, or the controller FMU SoftArmNav (C) in its place.
ENGINES: tuple[str, ...] = ("python", "c")
#: Failure causes, in order of precedence.
FAILURE_CAUSES: tuple[str, ...] = ("error", "tip_collision", "body_collision", "stall", "stopped_short", "timeout")

#: A tip path segment this close to an obstacle touches it (far above the rounding of the segment distance) [m].
TOUCH_M = 1e-9
#: Goal-switch radius r_gl of the default gains [m] (``stopped_short``: at rest inside it).
R_GL = Gains().r_gl


# --------------------------------------------------------------------------- one run

_WORKER: dict[str, Any] = {}


def _init_worker(fmu_path: str, params: list[str], nav_path: str | None = None) -> None:
    from ..fmi import load_fmu
    from ..world import tube_kernel

    tube_kernel.library()  # the metrics' compiled kernel, built (once per build folder) before the first run
    _WORKER["fmu"] = load_fmu(fmu_path)
    _WORKER["params"] = params
    if nav_path is not None:
        _WORKER["nav"] = load_fmu(nav_path)


def nav_supports(avoidance: str) -> bool:
    """Whether :mod:`softarm_fmu.sim.pair` can configure SoftArmNav for ``avoidance``.

    Tip mode always; body mode once :func:`~softarm_fmu.sim.pair.nav_parameters` takes an
    ``avoidance`` argument (SoftArmNav's body mode), read from its signature.
    """
    if avoidance == "tip":
        return True
    import inspect

    from ..sim.pair import nav_parameters

    return "avoidance" in inspect.signature(nav_parameters).parameters


def check_engine(engine: str, modes: Sequence[str] = ("tip",)) -> None:
    """Refuse an unknown engine, or the ``c`` engine in a mode SoftArmNav does not have (yet).

    Raises
    ------
    ParameterError
        Naming the engine and the unsupported avoidance mode.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine {engine!r}: expected one of {list(ENGINES)}")
    if engine == "c":
        bad = [m for m in dict.fromkeys(modes) if not nav_supports(m)]
        if bad:
            raise ParameterError(f"--engine c with --avoidance {bad[0]}: the controller FMU SoftArmNav "
                                 f"(softarm_fmu.sim.pair.nav_parameters) has no {bad[0]} avoidance mode yet; "
                                 f"use --engine python or --avoidance tip")


def nav_factory(nav: Any, params: Sequence[str], sc: Any, kind: str,
                avoidance: str = "tip") -> tuple[Any, list[Any]]:
    """``make_controller`` of :func:`~softarm_fmu.sim.run.execute` running the SoftArmNav FMU ``nav``
    configured as the Python controller of ``execute(sc, kind, params=params, avoidance=avoidance)``
    (the gains of ``params``, the plant's values, the scene's goals and obstacles), and the list
    of the instances it made (close them after the run)."""
    from ..controller.gains import gains_from_overrides
    from ..sim.pair import NavFMUController, nav_parameters
    from ..sim.run import parse_params

    gains = gains_from_overrides(parse_params(list(params))[0])
    made: list[Any] = []
    extra = {"avoidance": avoidance} if avoidance != "tip" else {}  # tip: any nav_parameters

    def make(plant: Any) -> Any:
        c = NavFMUController(nav, nav_parameters(gains, plant, sc.goals, sc.obstacles, sc.q_start, kind, **extra))
        made.append(c)
        return c

    return make, made


def run_engine(engine: str, sc: Any, kind: str, fmu: Any, params: Sequence[str], avoidance: str,
               nav: Any = None) -> Any:
    """:func:`~softarm_fmu.sim.run.execute` of one study run with the engine's controller: the Python
    controller (``"python"``), or the controller FMU ``nav`` configured as it
    (:func:`nav_factory`) with both FMUs stepped from C (``"c"``,
    :func:`~softarm_fmu.sim.pair.compiled_loop`); the controller FMU's instances are freed
    whichever way the run ends (errors are ``execute``'s, with the partial outcome)."""
    from ..sim.pair import compiled_loop
    from ..sim.run import execute

    if engine != "c":
        return execute(sc, kind, fmu=fmu, params=list(params), avoidance=avoidance)
    make, made = nav_factory(nav, params, sc, kind, avoidance)
    try:
        return execute(sc, kind, fmu=fmu, params=list(params), avoidance=avoidance, make_controller=make,
                       loop=compiled_loop)
    finally:
        for c in made:
            c.close()


def run_guarded(engine: str, sc: Any, kind: str, params: Sequence[str], avoidance: str) -> tuple[Any, dict[str, Any]]:
    """:func:`run_engine` with this worker's FMUs: ``(outcome, metrics)``, where a run that fails
    (a :class:`~softarm_fmu.errors.SoftArmError`) is ``(its partial outcome or None, its metrics
    so far with "error" and success False)``.  A run interrupted by Ctrl-C
    (:class:`~softarm_fmu.errors.RunInterrupted`) propagates: it stops the study, it is no failed run.
    """
    try:
        if engine == "c":
            check_engine(engine, (avoidance,))
        outcome = run_engine(engine, sc, kind, _WORKER["fmu"], params, avoidance, _WORKER.get("nav"))
        return outcome, dict(outcome.metrics)
    except RunInterrupted:
        raise
    except SoftArmError as exc:
        outcome = getattr(exc, "partial", None)
        if outcome is not None and not hasattr(outcome, "metrics"):
            outcome = None
        m = dict(outcome.metrics) if outcome is not None else {}
        m["error"] = f"{type(exc).__name__}: {exc}"
        m["success"] = False
        return outcome, m


def final_speed(result: Any) -> float | None:
    """The tip's mean speed over the last :data:`STALL_TIME_S` of a co-simulation result [m/s]
    (``None`` for fewer than two samples): near 0 for a run that stopped short of its goal."""
    x = result.rec.x_tip
    k = min(len(x) - 1, int(round(STALL_TIME_S / result.dt)))
    if k <= 0:
        return None
    d = x[-k:] - x[-1 - k:-1]  # np.diff; the row norms as np.linalg.norm(d, axis=1) computes them
    return float(np.sum(np.sqrt(np.add.reduce(d * d, axis=1)))) / (k * result.dt)


#: Environments kept per process by :func:`_environment` (a bench runs each seed 3+ times).
ENV_CACHE_SIZE = 4096


@functools.lru_cache(maxsize=ENV_CACHE_SIZE)
def _environment_cached(gen: Any, seed: int, dist: str, duration: float | None) -> Any:
    return gen(seed, dist, duration=duration)


def _environment(seed: int, dist: str, duration: float | None = None) -> Any:
    """:func:`generate` once per (seed, distribution, duration) in this process: every run of a
    seed (each controller and mode, the reference, ``environments.json``) shares one environment
    (generation, rejection sampling, costs more than a run's co-simulation).  Keyed by the
    module's ``generate`` too, so a replaced ``generate`` is honoured."""
    return _environment_cached(generate, int(seed), str(dist), duration)


#: Slack of the Lipschitz bounds of :func:`path_segment_distance` against rounding [m].
SEGMENT_SLACK = 1e-9


def path_segment_distance(ob: Any, x: np.ndarray, d_x: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """``min(seg)`` and ``seg <= TOUCH_M`` of ``seg = ob.segment_distance(x[:-1], x[1:])``, searching few segments.

    The signed distance is 1-Lipschitz, so over segment ``i`` (length ``L_i``) it is
    at least ``(d_i + d_i+1 - L_i) / 2`` (``d`` the distances of the samples), and
    ``segment_distance`` (actual distances of points on the segment and its ends) is
    never below that, nor above ``min(d_i, d_i+1)``.  Only the segments whose bound
    reaches the smallest sample distance or :data:`TOUCH_M` (with
    :data:`SEGMENT_SLACK`) can hold the minimum or touch; the segment distances are
    computed on those segments only (at least two), the others are neither.  The values
    are those over all segments: the arithmetic is per segment.

    Parameters
    ----------
    ob : Obstacle
    x : (n, 3) array, n >= 2
        Path samples.
    d_x : (n,) array, optional
        ``ob.signed_distance(x)`` if already computed.

    Returns
    -------
    seg_min : float
    touch : (n - 1,) bool array
    """
    from ..world.obstacles import Box, Rectangle, Sphere

    x = np.asarray(x, dtype=float)
    m = len(x) - 1
    if type(ob) not in (Sphere, Rectangle, Box) or m <= 2:  # unknown Lipschitz-ness, or nothing to save
        seg = np.asarray(ob.segment_distance(x[:-1], x[1:]), dtype=float).reshape(m)
        return float(np.min(seg)), seg <= TOUCH_M
    d = np.asarray(ob.signed_distance(x) if d_x is None else d_x, dtype=float).reshape(m + 1)
    length = np.sqrt(np.sum((x[1:] - x[:-1]) ** 2, axis=1))
    lower = 0.5 * (d[:-1] + d[1:] - length) - SEGMENT_SLACK
    cand = np.flatnonzero((lower <= float(np.min(d)) + SEGMENT_SLACK) | (lower <= TOUCH_M + SEGMENT_SLACK))
    if len(cand) < 2:
        cand = np.array([0, 1]) if len(cand) == 0 else np.sort(np.r_[cand, 1 if cand[0] == 0 else cand[0] - 1])
    seg = np.asarray(ob.segment_distance(x[cand], x[cand + 1]), dtype=float).reshape(len(cand))
    touch = np.zeros(m, dtype=bool)
    touch[cand] = seg <= TOUCH_M
    return float(np.min(seg)), touch


def collision_details(outcome: Any, kinds: Sequence[str]) -> dict[str, Any]:
    """Where a run came closest to (or into) the obstacles, per obstacle, from its recording.

    Returns a dict with ``tip_path_min_clearance_m`` (exact minimum over the
    straight tip segments between samples; a plate crossed between samples
    gives 0), ``tip_collision`` (that minimum <= :data:`TOUCH_M`, or a sampled
    tip point inside a solid), ``body_collision``, ``body_collision_at``
    (``"tip_end"`` when the deepest body penetration is at the last backbone
    sample, else ``"shaft"``), ``body_collision_sample`` (that sample, 0 = base),
    ``collided_with`` (the classes hit, ``";"``-joined), ``first_collision_s``
    and, at the deepest tip or body penetration, ``worst_time_s``,
    ``worst_tip_speed_m_s`` and ``worst_obstacle``.
    """
    out: dict[str, Any] = {"tip_path_min_clearance_m": None, "tip_collision": False, "body_collision": False,
                           "body_collision_at": None, "body_collision_sample": None, "collided_with": "",
                           "first_collision_s": None, "worst_time_s": None, "worst_tip_speed_m_s": None, "worst_obstacle": None}
    sc = outcome.scenario
    res = outcome.result
    rec = res.rec
    if not sc.obstacles or rec.n == 0 or res.plant is None:
        return out
    r = float(res.plant.r)
    x = np.asarray(rec.x_tip, dtype=float)
    body = np.asarray(rec.body, dtype=float)
    n = len(x)
    hit_kinds: list[str] = []
    first: float | None = None
    tip_path_min = math.inf
    body_worst = (math.inf, -1)  # (clearance, backbone index)
    tip_hit = body_hit = False
    per = getattr(outcome, "obstacle_distances", None)
    body_ps = getattr(outcome, "obstacle_body_min", None) if per is not None else None
    if per is None:
        per = obstacle_clearances(rec, sc.obstacles, r)
    # every obstacle's path segments in one compiled call where it applies (the same numbers)
    segs = distance_kernel.path_segments(sc.obstacles, x, per[0], TOUCH_M, SEGMENT_SLACK) if n > 1 else None
    # the minima of all obstacles at once: each sample's closest backbone point per obstacle, and the
    # deepest tip or body sample (np.argmin's first in (obstacle, sample) order, as a loop over the
    # obstacles keeping the first strictly smaller one finds it)
    if body_ps is None:
        body_ps = distance_kernel.row_min(per[1])  # per[1].min(axis=2), compiled
    tip_mins, body_mins = per[0].min(axis=1).tolist(), body_ps.min(axis=1).tolist()
    cand = np.minimum(per[0], body_ps)
    j_w, k_w = divmod(int(np.argmin(cand)), n)
    worst = (float(cand[j_w, k_w]), k_w, j_w)
    for j, ob in enumerate(sc.obstacles):
        tip_min = tip_mins[j]
        if segs is not None:
            seg_min, touch = float(segs[0][j]), segs[1][j]
        elif n > 1:
            seg_min, touch = path_segment_distance(ob, x, per[0][j])
        else:
            seg_min, touch = tip_min, np.zeros(0, dtype=bool)
        tip_path_min = min(tip_path_min, seg_min, tip_min)
        t_hit = bool(tip_min < 0.0 or seg_min <= TOUCH_M)
        b_hit = bool(body_mins[j] < 0.0)
        if t_hit or b_hit:
            hit_kinds.append(kinds[j] if j < len(kinds) else type(ob).__name__.lower())
            k_first = int(np.flatnonzero((body_ps[j] < 0.0) | (per[0][j] < 0.0) | np.r_[touch, False])[0])
            first = k_first * res.dt if first is None else min(first, k_first * res.dt)
        tip_hit |= t_hit
        body_hit |= b_hit
        if b_hit:
            d_body = per[1][j]
            k, i = np.unravel_index(int(np.argmin(d_body)), d_body.shape)
            if d_body[k, i] < body_worst[0]:
                body_worst = (float(d_body[k, i]), int(i))
    out["tip_path_min_clearance_m"] = float(tip_path_min)
    out["tip_collision"] = tip_hit
    out["body_collision"] = body_hit
    if body_hit:
        out["body_collision_at"] = "tip_end" if body_worst[1] == body.shape[1] - 1 else "shaft"
        out["body_collision_sample"] = body_worst[1]
    out["collided_with"] = ";".join(hit_kinds)
    out["first_collision_s"] = first
    if tip_hit or body_hit:
        k, j = worst[1], worst[2]
        kk = min(k, n - 2)
        out["worst_time_s"] = float(k * res.dt)
        out["worst_tip_speed_m_s"] = float(np.linalg.norm(x[kk + 1] - x[kk]) / res.dt) if n > 1 else 0.0
        out["worst_obstacle"] = f"{j}:{kinds[j] if j < len(kinds) else type(sc.obstacles[j]).__name__.lower()}"
    return out


def failure_cause(row: dict[str, Any]) -> str | None:
    """The failure cause of a row (see the module docstring), ``None`` for a success."""
    if row.get("error"):
        return "error"
    tip = bool(row.get("tip_collision")) or (row.get("min_tip_clearance_m") not in (None, "")
                                              and float(row["min_tip_clearance_m"]) < 0.0)
    if tip:
        return "tip_collision"
    body = bool(row.get("body_collision")) or (row.get("min_body_clearance_m") not in (None, "")
                                                and float(row["min_body_clearance_m"]) < 0.0)
    if body or row.get("collision"):
        return "body_collision"
    if row.get("goals_reached", 0) != row.get("goals_total", -1):
        if row.get("stalled"):
            return "stall"
        v, e = row.get("final_speed_m_s"), row.get("final_error_m")
        if v not in (None, "") and e not in (None, "") and float(v) < STALL_SPEED_M_S and float(e) <= R_GL:
            return "stopped_short"
        return "timeout"
    return None


def run_one(task: Sequence[Any]) -> dict[str, Any]:
    """Run one environment in this (worker) process; one CSV row.

    ``task`` is ``(seed, controller[, duration[, distribution[, avoidance[, engine]]]])``;
    ``duration`` ``None`` is the environment's own, ``distribution`` defaults to
    ``"paper"``, ``avoidance`` to ``"tip"`` (the paper's; ``"body"``: whole-body
    avoidance, docs/body_avoidance.md), ``engine`` to ``"python"`` (``"c"``: the controller
    FMU SoftArmNav, loaded by the worker's initialiser, in place of the Python controller,
    under the same master, recording and metrics, both FMUs stepped from C:
    :func:`~softarm_fmu.sim.pair.compiled_loop`).  The
    controller :data:`REFERENCE` runs MFI with the obstacles removed (tip mode: nothing to avoid).
    """
    from ..world.scenario import Scenario

    seed, controller = int(task[0]), str(task[1])
    duration = task[2] if len(task) > 2 else None
    dist = str(task[3]) if len(task) > 3 and task[3] is not None else "paper"
    avoidance = str(task[4]) if len(task) > 4 and task[4] is not None else "tip"
    engine = str(task[5]) if len(task) > 5 and task[5] is not None else "python"
    env = _environment(seed, dist, duration)
    sc = env.scenario
    kind = controller
    if controller == REFERENCE:
        sc = Scenario(name=sc.name + "-free", duration=sc.duration, q_start=sc.q_start, goals=sc.goals,
                      obstacles=[], source=None, description=sc.description + ", obstacles removed")
        kind = "mfi"
        avoidance = "tip"
    row: dict[str, Any] = {
        "seed": seed, "distribution": env.distribution, "controller": controller, "avoidance": avoidance,
        "n_obstacles": len(env.scenario.obstacles), "kinds": "+".join(env.kinds),
        **{f"n_{k}": env.kinds.count(k) for k in KINDS},
        "goal_distance_m": float(np.linalg.norm(sc.goals[0].position[:2] - sc.q_start[:2])),
        "goal_height_m": float(sc.goals[0].position[2]),
    }
    outcome, m = run_guarded(engine, sc, kind, _WORKER["params"], avoidance)
    m["controller"] = controller
    m["avoidance"] = avoidance
    row.update(m)
    row["reached_all"] = bool(m.get("goals_reached", 0) == m.get("goals_total", -1))
    if outcome is not None and getattr(outcome, "result", None) is not None:
        row.update(collision_details(outcome, env.kinds if controller != REFERENCE else ()))
        if row.get("collision_part") == "tip":
            row["tip_collision"] = True
        elif row.get("collision_part") == "body":
            row["body_collision"] = True
        co = m.get("closest_obstacle")
        row["closest_obstacle_kind"] = (env.kinds[co] if isinstance(co, int) and controller != REFERENCE
                                        and co < len(env.kinds) else "")
        row["final_speed_m_s"] = final_speed(outcome.result)
    row.setdefault("collision_part", "none")
    row["failure"] = failure_cause(row)
    if row["failure"] is not None:
        row["success"] = False
    return row


# --------------------------------------------------------------------------- summary


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"runs": n, "successes": k, "success_rate": k / n if n else None, "wilson95": [lo, hi]}


def _mode(r: dict[str, Any]) -> str:
    return str(r.get("avoidance") or "tip")


def _stats(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success with its Wilson interval, failure causes, collisions by part, per obstacle class."""
    n = len(rs)
    k = sum(bool(r.get("success")) for r in rs)
    causes = [r.get("failure", failure_cause(r)) for r in rs]
    succ_t = [r["time_to_goals_s"][-1] for r in rs
              if r.get("success") and r.get("time_to_goals_s") and r["time_to_goals_s"][-1] is not None]
    jerks = [r["jerk_integral"] for r in rs if r.get("jerk_integral") is not None]
    by_kind = {}
    for kind in KINDS:
        sub = [r for r in rs if int(r.get(f"n_{kind}") or 0) > 0]
        if sub:
            by_kind[kind] = _rate(sum(bool(r.get("success")) for r in sub), len(sub))
    parts = [str(r.get("collision_part") or "none") for r in rs]
    return {
        **_rate(k, n),
        "failures": {f: causes.count(f) for f in FAILURE_CAUSES},
        "collision_part": {p: parts.count(p) for p in ("tip", "body")},
        "body_collision_tip_end": sum(f == "body_collision" and r.get("body_collision_at") == "tip_end"
                                      for f, r in zip(causes, rs)),
        "body_collision_shaft": sum(f == "body_collision" and r.get("body_collision_at") == "shaft"
                                    for f, r in zip(causes, rs)),
        "reached_all_goals": sum(bool(r.get("reached_all")) for r in rs),
        "collisions": sum(f in ("tip_collision", "body_collision") for f in causes),
        "reached_but_collided": sum(bool(r.get("reached_all")) and f in ("tip_collision", "body_collision")
                                    for f, r in zip(causes, rs)),
        "success_with_collision": sum(bool(r.get("success")) and (bool(r.get("collision"))
                                                                  or (r.get("collision_part") or "none") != "none")
                                      for r in rs),
        "stalled_flag": sum(bool(r.get("stalled")) for r in rs),
        "actuator_saturation_runs": sum((r.get("actuator_saturation_s") or 0) > 0 for r in rs),
        "median_time_to_goal_s": float(np.median(succ_t)) if succ_t else None,
        "median_jerk_integral": float(np.median(jerks)) if jerks else None,
        "by_kind": by_kind,
    }


def paired(rows: Sequence[dict[str, Any]], a: tuple[str, str], b: tuple[str, str]) -> dict[str, Any] | None:
    """Paired comparison of two (avoidance, controller) arms on the seeds both ran.

    Counts of seeds where both, only A, only B or neither succeeded, and the exact
    two-sided sign-test p-value of the discordant pairs (:func:`~softarm_fmu.evaluation.metrics.sign_test`).
    ``None`` when the two arms share no seed.
    """
    from ..evaluation.metrics import sign_test

    sa = {int(r["seed"]): bool(r.get("success")) for r in rows if (_mode(r), r["controller"]) == a}
    sb = {int(r["seed"]): bool(r.get("success")) for r in rows if (_mode(r), r["controller"]) == b}
    common = sorted(set(sa) & set(sb))
    if not common:
        return None
    both = sum(sa[s] and sb[s] for s in common)
    a_only = sum(sa[s] and not sb[s] for s in common)
    b_only = sum(sb[s] and not sa[s] for s in common)
    return {"a": f"{a[1]} {a[0]}", "b": f"{b[1]} {b[0]}", "seeds": len(common), "both": both,
            "a_only": a_only, "b_only": b_only, "neither": len(common) - both - a_only - b_only,
            "sign_test_p": sign_test(a_only, b_only)}


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per avoidance mode and controller: success with Wilson 95 % interval, failures, collisions by part.

    ``summary["by_mode"][mode][controller]`` for every mode in the rows; the top-level
    ``summary[controller]`` is that of the *primary* mode (``summary["mode"]``: the first of
    :data:`MODES` present among the controllers' rows; rows without ``avoidance`` are tip
    mode) and of the reference runs.  ``paired`` (MFI vs EFP in the primary mode, counts) as
    before, and ``comparisons``: :func:`paired` of body vs tip mode per controller and of MFI
    vs EFP per mode, each with its sign-test p-value.
    """
    out: dict[str, Any] = {}
    main = [r for r in rows if r["controller"] != REFERENCE]
    modes = [m for m in (*MODES, *sorted({_mode(r) for r in main} - set(MODES))) if any(_mode(r) == m for r in main)]
    primary = modes[0] if modes else "tip"
    out["mode"] = primary
    by_mode: dict[str, dict[str, Any]] = {}
    for mode in modes:
        for c in sorted({r["controller"] for r in main if _mode(r) == mode}):
            by_mode.setdefault(mode, {})[c] = _stats([r for r in main if _mode(r) == mode and r["controller"] == c])
    for c, d in by_mode.get(primary, {}).items():
        out[c] = d
    ref = [r for r in rows if r["controller"] == REFERENCE]
    if ref:
        out[REFERENCE] = _stats(ref)
    out["by_mode"] = by_mode
    by_seed: dict[int, dict[str, bool]] = {}
    for r in main:
        if r["controller"] in CONTROLLERS and _mode(r) == primary:
            by_seed.setdefault(int(r["seed"]), {})[r["controller"]] = bool(r.get("success"))
    if by_seed and all(len(v) == 2 for v in by_seed.values()):
        out["paired"] = {
            "both": sum(v["mfi"] and v["efp"] for v in by_seed.values()),
            "mfi_only": sum(v["mfi"] and not v["efp"] for v in by_seed.values()),
            "efp_only": sum(v["efp"] and not v["mfi"] for v in by_seed.values()),
            "neither": sum(not v["mfi"] and not v["efp"] for v in by_seed.values()),
        }
    comps = []
    for c in CONTROLLERS:
        if len(modes) > 1:
            for m2 in modes[1:]:
                pc = paired(main, (modes[0], c), (m2, c))
                if pc is not None:
                    comps.append(pc)
    for mode in modes:
        pc = paired(main, (mode, "mfi"), (mode, "efp"))
        if pc is not None:
            comps.append(pc)
    out["comparisons"] = comps
    return out


_CSV_SKIP = {"outputs", "params", "fmu"}


def _csv_value(v: Any) -> Any:
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    if v is None:
        return ""
    return v


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """One row per run; lists are JSON-encoded, ``None`` is empty."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys and k not in _CSV_SKIP:
                keys.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k)) for k in keys})


def _label(c: str) -> str:
    return "MFI, obstacles removed" if c == REFERENCE else c.upper()


def _format_stats(name: str, d: dict[str, Any]) -> list[str]:
    lo, hi = d["wilson95"]
    f = d["failures"]
    cp = d.get("collision_part", {})
    lines = [
        f"{name}: success {d['successes']}/{d['runs']} = {100 * (d['success_rate'] or 0):.1f} % "
        f"(Wilson 95 %: {100 * lo:.1f}-{100 * hi:.1f} %); failures: tip collision {f['tip_collision']}, "
        f"body collision {f['body_collision']} (tip end {d['body_collision_tip_end']}, "
        f"shaft {d['body_collision_shaft']}), stall {f['stall']}, stopped short {f['stopped_short']}, "
        f"timeout {f['timeout']}, "
        f"error {f['error']}; contact by part (whole tube): tip {cp.get('tip', 0)}, body {cp.get('body', 0)}; "
        f"reached the goal but collided: {d['reached_but_collided']}; median time to goal "
        f"{'-' if d['median_time_to_goal_s'] is None else format(d['median_time_to_goal_s'], '.2f')} s"]
    if d.get("by_kind"):
        lines.append("    success with a " + ", ".join(
            f"{k}: {v['successes']}/{v['runs']}" for k, v in d["by_kind"].items()))
    return lines


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable lines of :func:`summarise`."""
    lines = []
    by_mode = s.get("by_mode") or {}
    several = len(by_mode) > 1
    if by_mode:
        for mode, per in by_mode.items():
            for c in CONTROLLERS:
                if c in per:
                    lines += _format_stats(f"{_label(c)}" + (f" ({mode} avoidance)" if several or mode != "tip"
                                                               else ""), per[c])
    else:  # a summary without modes (older): the controllers at the top level
        for c in CONTROLLERS:
            if c in s:
                lines += _format_stats(_label(c), s[c])
    if REFERENCE in s:
        lines += _format_stats(_label(REFERENCE), s[REFERENCE])
    if "paired" in s:
        p = s["paired"]
        lines.append(f"paired by environment: both {p['both']}, MFI only {p['mfi_only']}, "
                     f"EFP only {p['efp_only']}, neither {p['neither']}")
    for pc in s.get("comparisons") or []:
        lines.append(f"paired {pc['a']} vs {pc['b']} on {pc['seeds']} seeds: both {pc['both']}, "
                     f"only {pc['a']} {pc['a_only']}, only {pc['b']} {pc['b_only']}, neither {pc['neither']}; "
                     f"exact sign test p = {pc['sign_test_p']:.3g}")
    return "\n".join(lines)


def effective_workers(workers: int, runs: int) -> int:
    """Processes a bench uses: ``min(workers, runs, CPUs)`` (at least 1)."""
    import os

    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(int(workers), int(runs), cpus))


def run_bench(seeds: Iterable[int], fmu: str | Path, params: Sequence[str] = (), workers: int = 1,
              progress: bool = True, controllers: Sequence[str] = CONTROLLERS,
              duration: float | None = None, distribution: str = "paper",
              reference: bool = False, dask: Any = None,
              modes: Sequence[str] = ("tip",), engine: str = "python",
              nav_fmu: str | Path | None = None) -> list[dict[str, Any]]:
    """Run every (seed, avoidance mode, controller); rows sorted by seed, then mode, then controller.

    ``modes``: the avoidance modes (``"tip"``, the paper's, by default; ``"body"``; both
    give paired rows on the same seeds).
    ``engine``: ``"python"`` (the Python controller) or ``"c"`` (the controller FMU
    SoftArmNav in its place, :func:`check_engine`; ``nav_fmu`` that FMU, default the built
    one of the plant's FMI version; with ``dask`` shipped to the workers with the plant's).
    The C controller repeats the Python one's arithmetic, so in tip mode the rows are the same.
    ``reference=True`` adds a :data:`REFERENCE` run per seed (MFI, obstacles
    removed: is the goal reachable at all?).  ``workers > 1`` runs them in a
    pool of spawned processes (:func:`effective_workers`: no more than runs or
    CPUs), each loading the FMU once; the rows do not depend on the number of
    workers.  Ctrl-C in the parent stops the pool (the workers ignore SIGINT and
    are terminated) and propagates as ``KeyboardInterrupt``.  Every executor runs the tasks
    through :func:`softarm_fmu.studies.executors.run_tasks`: a run that raises (anything but
    Ctrl-C) is a row with its error (:func:`~softarm_fmu.studies.executors.bench_error_row`).

    Raises
    ------
    ParameterError
        For an unknown distribution, controller, mode or engine, ``workers < 1``, the ``c``
        engine in a mode SoftArmNav lacks, a seed that is not an integer >= 0 or a duration
        that is not positive.
    """
    resolve_spec(distribution)
    seeds = [check_seed(s) for s in seeds]  # before any run: not one error row per run
    duration = check_duration(duration)
    check_engine(engine, modes)
    nav_path = None
    if engine == "c":
        nav_path = str(nav_fmu) if nav_fmu is not None else str(default_nav_fmu(fmu))
    if not isinstance(workers, numbers.Integral) or workers < 1:
        raise ParameterError(f"workers = {workers!r}: expected an integer >= 1")
    bad = [c for c in controllers if c not in (*CONTROLLERS, REFERENCE)]
    if bad:
        raise ParameterError(f"controllers {bad}: expected some of {[*CONTROLLERS, REFERENCE]}")
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise ParameterError(f"avoidance modes {list(modes)}: expected some of {list(MODES)}")
    modes = list(dict.fromkeys(modes))
    main = [c for c in controllers if c != REFERENCE]
    with_ref = reference or REFERENCE in controllers
    tasks = []
    eng: tuple[str, ...] = () if engine == "python" else (engine,)  # the python engine's tasks as before
    for s in seeds:
        tasks += [(s, c, duration, distribution, m, *eng) for m in modes for c in main]
        if with_ref:
            tasks.append((s, REFERENCE, duration, distribution, "tip", *eng))
    order = {(m, c): i for i, (m, c) in enumerate([(m, c) for m in modes for c in main] + [("tip", REFERENCE)])}

    def key(r: dict[str, Any]) -> tuple[Any, ...]:
        return (r["seed"] if isinstance(r["seed"], int) else -1,
                order.get((str(r.get("avoidance") or "tip"), r["controller"]), 99))

    per_seed = len(modes) * len(main) + (1 if with_ref else 0)
    from ..world import tube_kernel
    from .executors import bench_error_row, run_tasks

    tube_kernel.library()  # compiled here once, not by every worker at the same time
    n_w = 1 if workers <= 1 else effective_workers(workers, len(tasks))
    # a seed's runs to one worker (one environment generation per seed): on Dask (the same run_one
    # through dask.distributed) always, in a pool when there are enough seeds to keep it busy
    chunk = per_seed if dask is not None or len(tasks) >= 4 * n_w * per_seed else 1
    rows = run_tasks(run_one, tasks, fmu, params, init=_init_worker, error_row=bench_error_row, workers=n_w,
                     dask=dask, progress=progress, desc=f"bench ({distribution})", granule=chunk,
                     files=() if nav_path is None else (nav_path,))
    rows.sort(key=key)
    return rows


def default_nav_fmu(fmu: str | Path) -> Path:
    """The built SoftArmNav FMU of the FMI version of the plant FMU ``fmu`` (built if needed)."""
    from ..fmi import load_fmu
    from ..fmu.nav_build import build_nav_fmu

    return build_nav_fmu(int(load_fmu(fmu).fmi_version))


#: The files a bench writes into its folder (the last three unless ``plots=False``: bench_figures.py).
BENCH_FILES = frozenset({"environments.json", "runs.csv", "summary.json", "outcomes.png", "failures.png",
                         "failures.json"})


def bench_to_dir(n: int, out: Path, fmu: str | Path, params: Sequence[str] = (), workers: int = 1,
                 fmi: int = 2, distribution: str = "paper", progress: bool = True, dask: Any = None,
                 modes: Sequence[str] = ("tip",), controllers: Sequence[str] = CONTROLLERS,
                 engine: str = "python", nav_fmu: str | Path | None = None, plots: bool = True) -> dict[str, Any]:
    """Run seeds ``0..n-1`` (the controllers in each avoidance mode, and the reference) and write
    the three tables into ``out``, and with ``plots`` the pictures of
    :mod:`softarm_fmu.studies.bench_figures` (every run's outcome; a gallery of MFI's failures).

    ``out`` is checked first and replaced as a whole once all files are written
    (:func:`softarm_fmu.outdir.staged_dir`): an interrupted or failed bench leaves it as it was.
    ``engine``, ``nav_fmu``: see :func:`run_bench`.  Returns the summary (also written as
    ``summary.json``).
    """
    from ..outdir import check_out_dir, json_safe, staged_dir
    from .executors import describe_executor

    out = Path(out)
    check_out_dir(out, allowed=BENCH_FILES)
    seeds = range(n)
    with staged_dir(out) as stage:
        t0 = time.perf_counter()
        rows = run_bench(seeds, fmu, params, workers, progress=progress, distribution=distribution,
                         reference=True, dask=dask, modes=modes, controllers=controllers, engine=engine,
                         nav_fmu=nav_fmu)
        wall = time.perf_counter() - t0
        envs = []  # after the runs: a serial bench generated them already (_environment)
        for s in seeds:
            e = _environment(s, distribution)
            envs.append({"seed": s, "distribution": e.distribution, "kinds": list(e.kinds),
                         "scenario": environment_dict(e.scenario)})
        (stage / "environments.json").write_text(json.dumps(json_safe(envs), indent=1, allow_nan=False) + "\n")
        write_csv(rows, stage / "runs.csv")
        summary = summarise(rows)
        used = 1 if workers <= 1 else effective_workers(workers, len(rows))
        summary.update(seeds=n, distribution=distribution, workers=workers, modes=list(modes), engine=engine,
                       executor=describe_executor(dask, used), workers_used=None if dask is not None else used,
                       fmi=int(fmi), params=list(params), wall_time_s=wall,
                       steps_total=int(sum(int(r.get("steps") or 0) for r in rows)))
        (stage / "summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
        if plots:
            from .bench_figures import write_bench_figures

            write_bench_figures(rows, summary, stage, distribution=distribution, fmu=fmu, params=params,
                                engine=engine, nav_fmu=nav_fmu)
    return summary


def cli_bench(args: argparse.Namespace) -> int:
    """``softarm bench --seeds N --workers K``: write runs.csv, environments.json, summary.json."""
    from ..fmu.build import build_fmu
    from ..fmi import load_fmu
    from ..controller.gains import gains_from_overrides
    from ..outdir import check_out_dir
    from ..sim.params import check_plant_parameters
    from ..sim.run import parse_params, resolve_avoidance
    from .executors import dask_options

    n = int(args.seeds)
    if n < 1:
        raise ParameterError(f"--seeds {n}: expected at least 1 environment")
    workers = int(args.workers)
    if workers < 1:
        raise ParameterError(f"--workers {workers}: expected at least 1")
    distribution = str(getattr(args, "env", None) or "mixed")
    resolve_spec(distribution)
    params = list(getattr(args, "param", []) or [])
    g, plant = parse_params(params)
    gains_from_overrides(g)  # fail early on a bad gain
    fmu = build_fmu(int(args.fmi))
    f = load_fmu(fmu)
    check_plant_parameters(f, plant)  # and on a bad plant parameter (name, value, range)
    requested = getattr(args, "avoidance", None)
    mode, note = resolve_avoidance(f, "body" if requested == "both" else requested)
    if note:
        print(f"softarm bench: {note}", file=sys.stderr)
    modes = ["body", "tip"] if requested == "both" else [mode]
    engine = str(getattr(args, "engine", None) or "python")
    check_engine(engine, modes)  # before building the controller FMU or running anything
    nav = None
    if engine == "c":
        from ..fmu.nav_build import build_nav_fmu

        nav = build_nav_fmu(int(args.fmi))
    which = str(getattr(args, "controller", None) or "both")
    controllers = list(CONTROLLERS) if which == "both" else [which]
    out = Path(args.out) if getattr(args, "out", None) else Path("out") / "bench"
    check_out_dir(out, allowed=BENCH_FILES)
    runs = n * (len(modes) * len(controllers) + 1)
    requested_w, workers = workers, (1 if workers <= 1 else effective_workers(workers, runs))
    if workers != requested_w:
        print(f"workers: {requested_w} requested, using {workers} (no more than the {runs} runs "
              f"or the {effective_workers(10**9, 10**9)} CPUs)")
    # imported now, not in the summary after the runs: a Ctrl-C that lands in a C extension's
    # import turns into an ImportError ("initialization failed"), not a KeyboardInterrupt
    import scipy.stats  # noqa: F401

    dask = dask_options(args)  # --dask / --scheduler, else None
    try:
        summary = bench_to_dir(n, out, fmu, params, workers, int(args.fmi), distribution,
                               progress=sys.stderr.isatty(),  # a bar only for a person watching
                               dask=dask, modes=modes, controllers=controllers, engine=engine, nav_fmu=nav,
                               plots=not getattr(args, "no_plots", False))
    except (KeyboardInterrupt, RunInterrupted):
        raise RunInterrupted(f"the workers were stopped; {out} is as it was", None) from None
    try:
        print(f"environments: {distribution} distribution, seeds 0-{n - 1}; avoidance: {', '.join(modes)}"
              + ("; controller: the SoftArmNav FMU (--engine c)" if engine == "c" else ""))
        print(format_summary(summary))
        print(f"{runs} runs, {summary['steps_total']} steps in {summary['wall_time_s']:.1f} s "
              f"({summary['executor']})")
        print(f"per-run metrics: {out / 'runs.csv'}; summary: {out / 'summary.json'}; "
              f"environments: {out / 'environments.json'}")
        if not getattr(args, "no_plots", False):
            print(f"pictures: {out / 'outcomes.png'} (every run's outcome), {out / 'failures.png'} "
                  f"(MFI's failures, listed in {out / 'failures.json'})")
    except KeyboardInterrupt:
        raise RunInterrupted(f"the bench had finished: its results are in {out}", None) from None
    return 0

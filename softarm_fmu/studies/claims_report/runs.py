"""The runs behind ``docs/claims.md``: the claims matrix per mode, the sensitivity variants,
the bench (rows in memory) and the traces of defective bench environments."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..claims import BODY, TIP, ClaimResult, Mode, RunCache, evaluate_claims, matrix_keys

__all__ = ["CLAIM_MODES", "SENSITIVITY", "BenchResult", "ReportData", "collect", "bench_modes", "run_benches",
           "trace_run", "pick_traces"]

#: Avoidance modes the claims are measured in: the paper's tip avoidance, whole-body avoidance.
CLAIM_MODES: tuple[Mode, ...] = (TIP, BODY)
#: Decisions the sensitivity section varies (tip mode): the project's, a unit current, the
#: first author's head-on rule, both.
SENSITIVITY: tuple[Mode, ...] = (TIP, Mode(mfi_current="unit"), Mode(head_on="author"),
                                 Mode(mfi_current="unit", head_on="author"))


@dataclass
class BenchResult:
    """One distribution's bench: its rows, their summary and the obstacle kinds of each seed."""

    distribution: str
    modes: list[str]
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    kinds: list[list[str]]


@dataclass
class ReportData:
    """Everything the document and its figures are made from."""

    cache: RunCache
    claims: dict[Mode, list[ClaimResult]]
    sensitivity: dict[Mode, list[ClaimResult]]
    benches: dict[str, BenchResult]
    traces: list[dict[str, Any]]
    seeds: int
    steps: dict[Mode, int] = field(default_factory=dict)
    #: Why a mode of :data:`CLAIM_MODES` was not measured (mode label -> reason).
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def tip_passed(self) -> bool:
        """Every claim holds in tip mode (the paper's avoidance)."""
        return all(r.passed for r in self.claims[TIP])

    def claims_dict(self) -> list[dict[str, Any]]:
        """Every claim result of every mode and decision, JSON-ready."""
        seen = {**self.claims, **self.sensitivity}
        return [r.as_dict() for rs in seen.values() for r in rs]


def evaluate_modes(cache: RunCache, modes: Sequence[Mode], progress: bool = True) -> dict[Mode, list[ClaimResult]]:
    """:func:`~softarm_fmu.studies.claims.evaluate_claims` in each mode (runs shared through ``cache``)."""
    return {m: evaluate_claims(cache, progress=progress, mode=m) for m in modes}


def bench_modes(fmu: Any) -> list[str]:
    """The avoidance modes the bench can compare on ``fmu``: those of
    :data:`softarm_fmu.studies.bench.MODES` (tip only for a bench without modes), body mode only
    on a plant with the body Jacobians ``J_body``."""
    from .. import bench
    from ...fmi import load_fmu

    modes = list(getattr(bench, "MODES", ("tip",)))
    return [m for m in modes if m != "body" or load_fmu(fmu).has("J_body")]


def run_benches(seeds: int, fmu: Any, workers: int = 1, distributions: Sequence[str] | None = None,
                modes: Sequence[str] | None = None, progress: bool = True) -> dict[str, BenchResult]:
    """Seeds ``0..seeds-1`` of every distribution, both controllers in every avoidance mode
    (default :func:`bench_modes`) and the reference, through :func:`softarm_fmu.studies.bench.run_bench`."""
    from .. import bench
    from ...evaluation import environments

    dists = list(distributions or environments.SPECS)
    modes = list(modes or bench_modes(fmu))
    by_mode = {} if modes == ["tip"] else {"modes": modes}  # a bench without modes is tip mode
    out = {}
    for d in dists:
        rows = bench.run_bench(range(seeds), fmu, workers=workers, progress=progress, distribution=d,
                               reference=True, **by_mode)
        kinds = [list(environments.generate(s, d).kinds) for s in range(seeds)]
        out[d] = BenchResult(d, modes, rows, bench.summarise(rows), kinds)
    return out


def collect(seeds: int, workers: int = 1, cache: RunCache | None = None,
            traces: Sequence[tuple[str, int]] | None = None, distributions: Sequence[str] | None = None,
            progress: bool = True, fmu_paths: Mapping[int, Any] | None = None) -> ReportData:
    """Run the claims in :data:`CLAIM_MODES`, the :data:`SENSITIVITY` variants, the bench and the traces.

    ``fmu_paths``: ``{2: path, 3: path}`` (default :func:`~softarm_fmu.fmu.build.build_fmu` of each).
    """
    from ...fmu.build import build_fmu
    from ...fmi import load_fmu

    paths = dict(fmu_paths) if fmu_paths is not None else {v: build_fmu(v) for v in (2, 3)}
    cache = cache or RunCache(paths)
    fmu2 = load_fmu(paths[2])
    skipped = {} if fmu2.has("J_body") else {
        BODY.label(): "the plant FMU has no `J_body` output (the backbone Jacobians body mode reads)"}
    modes = [m for m in CLAIM_MODES if m.label() not in skipped]
    claims = evaluate_modes(cache, modes, progress)
    sens = {**{TIP: claims[TIP]}, **evaluate_modes(cache, [m for m in SENSITIVITY if m != TIP], progress)}
    steps = {m: sum(int(cache.metrics(k)["steps"]) for k in matrix_keys(m)) for m in modes}
    benches = run_benches(seeds, paths[2], workers, distributions, progress=progress)
    if traces is None:
        traces = ([("clutter", 73)] if seeds > 73 and "clutter" in benches else []) + \
            (pick_traces(benches["paper"].rows) if "paper" in benches else [])
    traced = [trace_run(fmu2, s, d) for d, s in traces]
    return ReportData(cache, claims, sens, benches, traced, seeds, steps, skipped)


# --------------------------------------------------------------------------- defect traces


def trace_run(fmu: Any, seed: int, distribution: str, controller: str = "mfi", mode: Mode = TIP) -> dict[str, Any]:
    """Re-run one bench environment and measure where and how it touched an obstacle.

    At the deepest contact (tip point or body, whichever is deeper relative to its own limit:
    the tip's clearance, or the backbone's clearance minus ``r``) it records the time, the
    backbone sample, both clearances, the tip's actual and commanded speed, the arm length
    against the shortest length at the lowest pressure with the tendons of that moment, and the
    pressure set-point against its range; for a run that did not reach the goal, the last 10 s:
    distance to the goal, the tip's height range and mean speed, and the trend of the clearance.
    """
    from ..claims import controller_factory
    from ...controller.gains import Gains
    from ...controller.redundancy import arm_length
    from ...evaluation import environments
    from ...sim.run import execute

    env = environments.generate(seed, distribution)
    sc = env.scenario
    o = execute(sc, controller, fmu=fmu, make_controller=controller_factory(sc, controller, Gains(), mode))
    rec, p, dt = o.result.rec, o.result.plant, o.result.dt
    x, body = np.asarray(rec.x_tip), np.asarray(rec.body)
    n = len(x)
    d_tip = np.array([ob.signed_distance(x) for ob in sc.obstacles])                      # (nob, n)
    d_body = np.array([ob.signed_distance(body.reshape(-1, 3)).reshape(body.shape[:2])
                       for ob in sc.obstacles]) - p.r                                         # (nob, n, M)
    j, k, i = np.unravel_index(int(np.argmin(d_body)), d_body.shape)
    kk = min(k, n - 2)
    f = np.asarray(rec.q)[k, 2:5]
    l_floor = arm_length(p.q_min[5], float(np.sum(f)), p.r, p.E, p.p0, p.l0)
    l_abs = arm_length(p.q_min[5], 3 * p.q_max[2], p.r, p.E, p.p0, p.l0)
    u = np.asarray(rec.q_cmd)
    below = u[:-1, 5] < p.q_min[5]
    inside_tip = np.flatnonzero(np.min(d_tip, axis=0) < 0)
    k0 = max(0, k - int(round(1.0 / dt)))
    goal = np.asarray(sc.goals[0].position)
    ob = sc.obstacles[j]
    tr: dict[str, Any] = {
        "seed": seed, "distribution": distribution, "controller": controller, "mode": mode.label(),
        "kinds": list(env.kinds), "obstacle": f"{j}: {env.kinds[j]}", "obstacle_type": type(ob).__name__,
        "obstacle_center_m": [float(v) for v in ob.center],
        "obstacle_radius_m": float(getattr(ob, "radius", 0.0) or 0.0),
        "obstacle_size_m": [float(v) for v in getattr(ob, "size", ())],
        "obstacle_normal": [float(v) for v in getattr(ob, "normal", ())],
        "goals_reached": o.metrics["goals_reached"], "goals_total": o.metrics["goals_total"],
        "t_s": float(rec.t[k]), "backbone_index": int(i), "n_backbone": int(body.shape[1]),
        "body_clearance_m": float(d_body[j, k, i]), "tip_clearance_m": float(d_tip[j, k]),
        "min_tip_clearance_m": float(np.min(d_tip)),
        "tip_inside_s": [float(rec.t[inside_tip[0]]), float(rec.t[inside_tip[-1]])] if inside_tip.size else None,
        "tip_speed_m_s": float(np.linalg.norm(x[kk + 1] - x[kk]) / dt),
        "commanded_speed_m_s": float(np.linalg.norm(rec.xdot[k])),
        "commanded_vz_1s_before_m_s": float(rec.xdot[k0, 2]),
        "actual_vz_m_s": float((x[kk + 1, 2] - x[kk, 2]) / dt),
        "tip_z_m": float(x[k, 2]), "base_xy_m": [float(rec.q[k, 0]), float(rec.q[k, 1])],
        "tendons_N": f.tolist(), "length_m": float(rec.length[k]),
        "l_floor_m": float(l_floor), "l_shortest_m": float(l_abs),
        "p_cmd_Pa": float(u[kk, 5]), "p_Pa": float(rec.q[k, 5]), "p_min_Pa": float(p.q_min[5]),
        "p_cmd_below_range_s": float(np.count_nonzero(below) * dt),
        "first_p_cmd_below_s": float(rec.t[np.flatnonzero(below)[0]]) if below.any() else None,
        "end": None,
    }
    if o.metrics["goals_reached"] < o.metrics["goals_total"]:
        m = max(1, int(round(10.0 / dt)))
        last = slice(max(0, n - m), n)
        sp = np.linalg.norm(np.diff(x[last], axis=0), axis=1) / dt
        clr = np.min(d_tip[:, last], axis=0)
        tr["end"] = {
            "duration_s": float(sc.duration), "goal_distance_m": float(np.linalg.norm(x[-1] - goal)),
            "start_goal_distance_m": float(np.linalg.norm(x[0] - goal)),
            "min_goal_distance_m": float(np.min(np.linalg.norm(x - goal, axis=1))),
            "z_range_m": [float(np.min(x[last, 2])), float(np.max(x[last, 2]))],
            "mean_speed_m_s": float(np.mean(sp)) if sp.size else 0.0,
            "tip_clearance_first_last_m": [float(clr[0]), float(clr[-1])],
            "path_length_m": float(np.sum(np.linalg.norm(np.diff(x[last], axis=0), axis=1))),
            "net_displacement_m": float(np.linalg.norm(x[-1] - x[last][0])),
        }
    return tr


def pick_traces(rows: Sequence[dict[str, Any]], mode: str = "tip") -> list[tuple[str, int]]:
    """The paper-distribution MFI failures (in avoidance ``mode``) to trace, one per mechanism.

    * deepest tip-end contact with a hanging plate in a run whose pressure set-point left its range
      (the length floor);
    * deepest shaft contact with a wall in a run that still reached the goal (cutting the edge);
    * a run that never reached the goal, fewest obstacles first (trapped).
    """
    mf = [r for r in rows if r["controller"] == "mfi" and r["failure"] and (r.get("avoidance") or "tip") == mode]
    picks: list[int] = []
    floor = [r for r in mf if r.get("body_collision_at") == "tip_end" and (r["actuator_saturation_s"] or 0) > 0
             and "plate" in str(r.get("collided_with"))]
    if floor:
        picks.append(min(floor, key=lambda r: r["min_body_clearance_m"])["seed"])
    edge = [r for r in mf if r.get("body_collision_at") == "shaft" and "wall" in str(r.get("collided_with"))
            and r["reached_all"]]
    if edge:
        picks.append(min(edge, key=lambda r: r["min_body_clearance_m"])["seed"])
    trapped = [r for r in mf if not r["reached_all"]]
    if trapped:
        picks.append(min(trapped, key=lambda r: (r["n_obstacles"], r["seed"]))["seed"])
    return [("paper", int(s)) for s in dict.fromkeys(picks)]

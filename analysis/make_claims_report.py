#!/usr/bin/env python3
"""Regenerate ``docs/claims.md``: the paper's claims measured (issue 3), the lambda = 0 comparison, the bench.

Usage::

    python analysis/make_claims_report.py [--seeds 100] [--workers 1] [--docs docs] [--out out/claims]

1. co-simulates the claims matrix (:func:`softarm_fmu.studies.claims.evaluate_claims`: fig5-fig7, MFI and
   EFP, FMI 2.0 and 3.0, default and ideal actuators, and MFI with ``lambda = 0``);
2. runs ``softarm bench --seeds N`` (the ``paper`` distribution, through the CLI verb) and the same
   seeds of the ``clutter`` distribution (:func:`softarm_fmu.studies.bench.bench_to_dir`), into ``--out``;
3. re-runs the bench environments that expose controller defects and traces them;
4. writes the figures (``docs/img/*.png``, 80 dpi) and ``docs/claims.md``.

Every number in ``docs/claims.md`` comes from these runs; the text around them is this script's.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DPI = 80


# --------------------------------------------------------------------------- formatting


def _f(x: Any, digits: int = 3, scale: float = 1.0, unit: str = "") -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    try:
        v = float(x) * scale
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "–"
    return f"{v:.{digits}g}{unit}"


def _mm(x: Any, digits: int = 3) -> str:
    return _f(x, digits, 1e3)


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    out = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _pct(k: int, n: int, ci: Sequence[float]) -> str:
    return f"{k}/{n} = {100 * k / n:.0f} % ({100 * ci[0]:.1f}–{100 * ci[1]:.1f} %)"


def _times(ts: Sequence[Any] | None) -> str:
    return ", ".join(_f(t, 4) for t in (ts or [])) or "–"


def _ok(b: bool) -> str:
    return "**pass**" if b else "**FAIL**"


# --------------------------------------------------------------------------- figures


def _draw_obstacles(ax: Any, obstacles: Sequence[Any]) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    for ob in obstacles:
        kind = type(ob).__name__.lower()
        if kind == "rectangle":
            ax.add_collection3d(Poly3DCollection([ob.corners()], facecolor="0.2", edgecolor="k", alpha=0.45))
        elif kind == "box":
            c = ob.corners()
            faces = [[c[i] for i in f] for f in ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6),
                                                  (0, 2, 6, 4), (1, 3, 7, 5))]
            ax.add_collection3d(Poly3DCollection(faces, facecolor="0.3", edgecolor="k", alpha=0.4))
        elif kind == "sphere":
            u, v = np.mgrid[0:2 * np.pi:20j, 0:np.pi:11j]
            c, R = ob.center, ob.radius
            ax.plot_surface(c[0] + R * np.cos(u) * np.sin(v), c[1] + R * np.sin(u) * np.sin(v),
                            c[2] + R * np.cos(v), color="0.3", alpha=0.45, linewidth=0)


def _draw_run(ax: Any, o: Any, count: int = 6, view: tuple[float, float] = (20.0, -60.0),
              lims: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    from softarm_fmu.evaluation.plots import snapshot_indices, tube_surface

    rec = o.result.rec
    body, tip = np.asarray(rec.body), np.asarray(rec.x_tip)
    goals = np.array([g.position for g in o.scenario.goals])
    reach = [int(round(t / o.result.dt)) for t in (o.metrics.get("time_to_goals_s") or []) if t is not None]
    idx = snapshot_indices(len(tip), count, reach)
    cmap = __import__("matplotlib.pyplot", fromlist=["get_cmap"]).get_cmap("Blues")
    _draw_obstacles(ax, o.scenario.obstacles)
    for m, k in enumerate(idx):
        X, Y, Z = tube_surface(body[k], o.result.plant.r, 10)
        ax.plot_surface(X, Y, Z, color=cmap(0.35 + 0.6 * m / max(len(idx) - 1, 1)), alpha=0.8, linewidth=0)
    ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], color="tab:orange", lw=1.2)
    ax.plot(body[:, 0, 0], body[:, 0, 1], np.zeros(len(tip)), color="0.4", lw=0.8, ls="--")
    ax.scatter(goals[:, 0], goals[:, 1], goals[:, 2], color="red", edgecolor="k", s=30, depthshade=False)
    if lims is None:
        pts = np.concatenate([body.reshape(-1, 3), goals])
        lo, hi = pts.min(axis=0) - 0.03, pts.max(axis=0) + 0.03
        lo[2] = 0.0
    else:
        lo, hi = lims
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)))
    ax.view_init(elev=view[0], azim=view[1])
    ax.tick_params(labelsize=6)
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.set_zlabel("z [m]", fontsize=7)


def fig5_figure(cache: Any, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from softarm_fmu.studies.claims import RunKey

    oe, om = cache.outcome(RunKey("fig5", "efp")), cache.outcome(RunKey("fig5", "mfi"))
    lo, hi = np.array([-0.06, -0.16, 0.0]), np.array([0.24, 0.16, 0.32])
    fig = plt.figure(figsize=(9.0, 4.0))
    for j, (o, name) in enumerate(((oe, "EFP"), (om, "MFI"))):
        ax = fig.add_subplot(1, 2, j + 1, projection="3d")
        _draw_run(ax, o, view=(32.0, -125.0), lims=(lo, hi))
        m = o.metrics
        ax.set_title(f"fig5, {name}: goals {m['goals_reached']}/{m['goals_total']}, "
                     f"stalled {'yes' if m['stalled'] else 'no'}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig7_figure(cache: Any, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon
    from softarm_fmu.studies.claims import RunKey

    o = cache.outcome(RunKey("fig7", "mfi"))
    fig = plt.figure(figsize=(9.0, 4.0))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _draw_run(ax, o, count=7, view=(22.0, -70.0))
    m = o.metrics
    ax.set_title(f"fig7, MFI: goals {m['goals_reached']}/{m['goals_total']} at {_times(m['time_to_goals_s'])} s",
                 fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    for ob in o.scenario.obstacles:
        kind = type(ob).__name__.lower()
        if kind == "rectangle":
            ax2.add_patch(Polygon(ob.corners()[:, :2], closed=True, facecolor="0.2", edgecolor="k", alpha=0.6))
        elif kind == "sphere":
            ax2.add_patch(Circle(tuple(ob.center[:2]), ob.radius, facecolor="0.3", edgecolor="k", alpha=0.5))
        else:
            c = ob.corners()[:, :2]
            ax2.add_patch(Polygon([c[0], c[2], c[6], c[4]], closed=True, facecolor="0.3", edgecolor="k", alpha=0.5))
    rec = o.result.rec
    ax2.plot(rec.x_tip[:, 0], rec.x_tip[:, 1], color="tab:orange", lw=1.2, label="tip")
    ax2.plot(rec.body[:, 0, 0], rec.body[:, 0, 1], color="0.4", lw=0.8, ls="--", label="base")
    goals = np.array([g.position for g in o.scenario.goals])
    ax2.scatter(goals[:, 0], goals[:, 1], color="red", edgecolor="k", s=30, zorder=5, label="goals")
    for i, g in enumerate(goals):
        ax2.annotate(str(i + 1), g[:2], textcoords="offset points", xytext=(4, 3), fontsize=7, color="red")
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]", fontsize=7)
    ax2.set_ylabel("y [m]", fontsize=7)
    ax2.set_title("view from above", fontsize=8)
    ax2.tick_params(labelsize=7)
    ax2.legend(fontsize=7, loc="lower right")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def actuator_figure(cache: Any, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from softarm_fmu.studies.claims import RunKey

    runs = [(cache.outcome(RunKey("fig7", "mfi")), "fig7 MFI, null-space targets (lambda = 1)"),
            (cache.outcome(RunKey("fig7", "mfi", lam=0.0)), "fig7 MFI, lambda = 0")]
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 4.4), sharex="col")
    for j, (o, title) in enumerate(runs):
        rec, p = o.result.rec, o.result.plant
        t = rec.t
        ax = axes[0, j]
        ax.plot(t, rec.q_cmd[:, 5] / 1e5, "--", color="tab:blue", lw=1.0, label="set-point sent")
        ax.plot(t, rec.q[:, 5] / 1e5, color="tab:green", lw=1.2, label="state")
        for lim in (p.q_min[5], p.q_max[5]):
            ax.axhline(lim / 1e5, color="red", lw=0.8)
        ax.set_ylabel("pressure [bar]", fontsize=7)
        ax.set_title(title, fontsize=8)
        ax = axes[1, j]
        for i in range(3):
            ax.plot(t, rec.q[:, 2 + i], lw=1.0, label=f"f{i + 1}")
        for lim in (p.q_min[2], p.q_max[2]):
            ax.axhline(lim, color="red", lw=0.8)
        ax.set_ylabel("tendon tension [N]", fontsize=7)
        ax.set_xlabel("t [s]", fontsize=7)
        for a in axes[:, j]:
            a.tick_params(labelsize=7)
            a.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6)
    axes[1, 0].legend(fontsize=6, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def bench_figure(summaries: dict[str, dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from softarm_fmu.studies.bench import FAILURE_CAUSES

    cats = ["success", *[c for c in FAILURE_CAUSES if c != "error"], "error"]
    colors = {"success": "tab:green", "tip_collision": "tab:red", "body_collision": "salmon",
              "stall": "tab:purple", "stopped_short": "orchid", "timeout": "tab:gray", "error": "k"}
    labels, data = [], []
    for dist, s in summaries.items():
        for c in ("mfi", "efp"):
            labels.append(f"{dist}: {c.upper()}")
            d = s[c]
            data.append([d["successes"], *[d["failures"][k] for k in cats[1:]]])
    data = np.array(data, dtype=float)
    fig, ax = plt.subplots(figsize=(8.0, 2.6))
    left = np.zeros(len(labels))
    for i, cat in enumerate(cats):
        ax.barh(labels, data[:, i], left=left, color=colors[cat], label=cat.replace("_", " "))
        left += data[:, i]
    ax.invert_yaxis()
    ax.set_xlabel("environments", fontsize=8)
    ax.tick_params(labelsize=8)
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.3))
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- defect traces


def trace_run(fmu: Any, seed: int, distribution: str, controller: str = "mfi") -> dict[str, Any]:
    """Re-run one bench environment and measure where and how it touched an obstacle.

    At the deepest contact (tip point or body, whichever is deeper relative to its own limit:
    the tip's clearance, or the backbone's clearance minus ``r``) it records the time, the
    backbone sample, both clearances, the tip's actual and commanded speed, the arm length
    against the shortest length at the lowest pressure with the tendons of that moment, and the
    pressure set-point against its range; for a run that did not reach the goal, the last 10 s:
    distance to the goal, the tip's height range and mean speed, and the trend of the clearance.
    """
    from softarm_fmu.evaluation import environments
    from softarm_fmu.controller.redundancy import arm_length
    from softarm_fmu.sim.run import execute

    env = environments.generate(seed, distribution)
    sc = env.scenario
    o = execute(sc, controller, fmu=fmu)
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
    tr: dict[str, Any] = {
        "seed": seed, "distribution": distribution, "controller": controller, "kinds": list(env.kinds),
        "obstacle": f"{j}: {env.kinds[j]}", "obstacle_desc": _obstacle_desc(sc.obstacles[j], env.kinds[j]),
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


def pick_traces(rows: Sequence[dict[str, Any]]) -> list[tuple[str, int]]:
    """The paper-distribution MFI failures to trace, one per mechanism (where there is one).

    * deepest tip-end contact with a hanging plate in a run whose pressure set-point left its range
      (the length floor);
    * deepest shaft contact with a wall in a run that still reached the goal (cutting the edge);
    * a run that never reached the goal, fewest obstacles first (trapped).
    """
    mf = [r for r in rows if r["controller"] == "mfi" and r["failure"]]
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


def trace_markdown(tr: dict[str, Any]) -> str:
    """One paragraph of measured facts about a traced run."""
    b = tr["backbone_index"]
    where = ("the tip end (backbone sample N-1)" if b == tr["n_backbone"] - 1
             else "the base (backbone sample 0, z = 0)" if b == 0
             else f"the shaft (backbone sample {b} of 0..{tr['n_backbone'] - 1})")
    s = (f"**{tr['distribution']} seed {tr['seed']}** ({', '.join(tr['kinds'])}; goals "
         f"{tr['goals_reached']}/{tr['goals_total']}). "
         f"{'Deepest contact with' if tr['body_clearance_m'] < 0 else 'Closest approach to'} obstacle {tr['obstacle']} "
         f"({tr['obstacle_desc']}) at t = {tr['t_s']:.2f} s, at {where}: body clearance "
         f"{_mm(tr['body_clearance_m'])} mm, tip-point clearance then {_mm(tr['tip_clearance_m'])} mm "
         f"(smallest in the run {_mm(tr['min_tip_clearance_m'])} mm"
         + (f"; the tip point is inside from {tr['tip_inside_s'][0]:.2f} to {tr['tip_inside_s'][1]:.2f} s"
            if tr["tip_inside_s"] else "")
         + f"). Tip speed {_mm(tr['tip_speed_m_s'])} mm/s, commanded {_mm(tr['commanded_speed_m_s'])} mm/s; "
         f"base at ({tr['base_xy_m'][0]:.3f}, {tr['base_xy_m'][1]:.3f}) m, tip at z = {_mm(tr['tip_z_m'], 4)} mm. "
         f"Arm length {_mm(tr['length_m'], 4)} mm; the shortest arm at p_min with the tendons of that moment "
         f"({', '.join(f'{v:.2f}' for v in tr['tendons_N'])} N) is {_mm(tr['l_floor_m'], 4)} mm (with all tendons "
         f"at 5 N: {_mm(tr['l_shortest_m'])} mm). Pressure set-point sent {tr['p_cmd_Pa']:.0f} Pa (p_min "
         f"{tr['p_min_Pa']:.0f} Pa); in the whole run it was below its range for {tr['p_cmd_below_range_s']:.2f} s"
         + (f" from t = {tr['first_p_cmd_below_s']:.2f} s" if tr["first_p_cmd_below_s"] is not None else "")
         + f". Commanded vertical tip velocity one second earlier {_mm(tr['commanded_vz_1s_before_m_s'])} mm/s, "
         f"actual vertical velocity at the contact {_mm(tr['actual_vz_m_s'], 2)} mm/s.")
    e = tr.get("end")
    if e:
        s += (f" Over the last 10 s of its {e['duration_s']:.0f} s the tip stays "
              f"{_mm(e['goal_distance_m'])} mm from the goal (it started {_mm(e['start_goal_distance_m'])} mm away, "
              f"came within {_mm(e['min_goal_distance_m'])} mm), moves at {_mm(e['mean_speed_m_s'])} mm/s on "
              f"average over {_mm(e['path_length_m'])} mm of path for a net {_mm(e['net_displacement_m'])} mm, "
              f"between z = {_mm(e['z_range_m'][0])} and {_mm(e['z_range_m'][1])} mm, its clearance going from "
              f"{_mm(e['tip_clearance_first_last_m'][0])} to {_mm(e['tip_clearance_first_last_m'][1])} mm.")
    return s + "\n"


def _obstacle_desc(ob: Any, kind: str) -> str:
    c = ", ".join(f"{v:.3f}" for v in ob.center)
    if type(ob).__name__ == "Sphere":
        return f"centre ({c}) m, radius {ob.radius * 1e3:.1f} mm"
    if type(ob).__name__ == "Rectangle":
        z0, z1 = ob.center[2] - ob.size[1] / 2, ob.center[2] + ob.size[1] / 2
        return (f"centre ({c}) m, {ob.size[0] * 1e3:.0f} mm wide, z from {z0 * 1e3:.0f} to {z1 * 1e3:.0f} mm, "
                f"normal ({ob.normal[0]:.2f}, {ob.normal[1]:.2f}, {ob.normal[2]:.2f})")
    return f"centre ({c}) m"


# --------------------------------------------------------------------------- markdown


def _claim_rows(results: Sequence[Any], claim: str) -> list[Any]:
    return [r for r in results if r.claim == claim]


def _run(r: Any, controller: str, scenario: str | None = None, lam: float = 1.0) -> dict[str, Any]:
    return next(x for x in r.runs if x["controller"] == controller and x["lambda"] == lam
                and (scenario is None or x["scenario"] == scenario))


def claims_markdown(results: Sequence[Any]) -> str:
    from softarm_fmu.studies.claims import SCENARIOS

    c1, c2, c3 = (_claim_rows(results, k) for k in ("1", "2", "3"))
    c4 = _claim_rows(results, "4")[0]
    c5 = _claim_rows(results, "5")
    L = []
    L.append("## Summary\n")
    L.append(_table(["claim (issue 3)", "measured on", "verdict"], [
        ["1. fig5: EFP stalls short of the goal; MFI reaches it with no collision",
         f"{sum(r.passed for r in c1)}/{len(c1)} variants", _ok(all(r.passed for r in c1))],
        ["2. fig6: both reach the goal; MFI's jerk integral < EFP's",
         f"{sum(r.passed for r in c2)}/{len(c2)} variants", _ok(all(r.passed for r in c2))],
        ["3. fig7: MFI reaches every goal in order, no collision (tip or body)",
         f"{sum(r.passed for r in c3)}/{len(c3)} variants", _ok(all(r.passed for r in c3))],
        ["4. 1–3 with default and ideal actuators, FMI 2.0 and FMI 3.0",
         f"{sum(c.passed for c in c4.checks)}/{len(c4.checks)} checks", _ok(c4.passed)],
        ["5. null-space targets: no set-point out of range, length in a band; λ = 0 shows what goes wrong",
         f"{sum(r.passed for r in c5)}/{len(c5)} variants", _ok(all(r.passed for r in c5))],
    ]))
    L.append("\nA *variant* is one of FMI 2.0 / FMI 3.0 × default actuator dynamics / ideal actuators "
             "(`--ideal`, all τ = 0). Every check of every claim is listed in "
             "`out/claims/claims.json`; the tables below show the values they test.\n")

    L.append("## 1. fig5: one planar obstacle between tip and goal\n")
    rows = []
    for r in c1:
        e, m = _run(r, "efp"), _run(r, "mfi")
        rows.append([r.variant, _f(e["stalled"]), f"{e['goals_reached']}/{e['goals_total']}",
                     _f(e["stall_start_s"]), _mm(e["final_error_m"]),
                     f"{m['goals_reached']}/{m['goals_total']}", _times(m["time_to_goals_s"]),
                     _mm(m["final_error_m"], 2), _mm(m["min_tip_clearance_m"]), _mm(m["tip_path_min_clearance_m"]),
                     _mm(m["min_body_clearance_m"]), _ok(r.passed)])
    L.append(_table(["variant", "EFP stalled", "EFP goals", "EFP stall from [s]", "EFP final dist. [mm]",
                     "MFI goals", "MFI at [s]", "MFI final err. [mm]", "MFI tip clr. [mm]",
                     "MFI tip-path clr. [mm]", "MFI body clr. [mm]", "claim"], rows))
    L.append("\nClearances are signed distances to the nearest obstacle: the tip point at the samples, the "
             "straight tip path between samples (exact minimum, so a plate crossed between two samples "
             "shows as 0), and the backbone samples minus the arm radius r = 15 mm. EFP's final distance "
             "must exceed r_gl = 50 mm (it never enters the goal region).\n")
    L.append("![fig5: EFP (left) stalls in front of the plate, MFI (right) goes round its edge]"
             "(img/fig5.png)\n")

    L.append("## 2. fig6: several planar and spherical obstacles\n")
    rows = []
    for r in c2:
        e, m = _run(r, "efp"), _run(r, "mfi")
        rows.append([r.variant, f"{e['goals_reached']}/{e['goals_total']}", _times(e["time_to_goals_s"]),
                     _f(e["jerk_integral"], 4), _f(e["actuator_saturation_s"]),
                     f"{m['goals_reached']}/{m['goals_total']}", _times(m["time_to_goals_s"]),
                     _f(m["jerk_integral"], 4), _f(m["jerk_integral"] / e["jerk_integral"], 3),
                     _mm(m["min_body_clearance_m"]), _ok(r.passed)])
    L.append(_table(["variant", "EFP goals", "EFP at [s]", "EFP jerk [m²/s⁵]", "EFP saturation [s]",
                     "MFI goals", "MFI at [s]", "MFI jerk [m²/s⁵]", "MFI/EFP jerk", "MFI body clr. [mm]",
                     "claim"], rows))
    L.append("\nThe jerk integral is ∫|d³x_tip/dt³|² dt from third differences of the sampled tip path, "
             "over each run until its goal is reached (plus 0.5 s). Ideal actuators pass every set-point "
             "step straight to the tip, hence the larger values.\n")

    L.append("## 3. fig7: four goals in succession in clutter (MFI)\n")
    rows = []
    for r in c3:
        m = _run(r, "mfi")
        rows.append([r.variant, f"{m['goals_reached']}/{m['goals_total']}", _times(m["time_to_goals_s"]),
                     ", ".join(_mm(d, 2) for d in m["min_goal_distance_m"]),
                     _mm(m["min_tip_clearance_m"]), _mm(m["tip_path_min_clearance_m"]),
                     _mm(m["min_body_clearance_m"]), _ok(r.passed)])
    L.append(_table(["variant", "goals", "reached at [s]", "closest approach to each goal [mm]",
                     "tip clr. [mm]", "tip-path clr. [mm]", "body clr. [mm]", "claim"], rows))
    L.append("\nIn order means the controller's reach times increase and, independently, the tip first "
             "comes within each goal's tolerance (2 mm) in that order.\n")
    L.append("![fig7: MFI reaches the four goals in order](img/fig7.png)\n")

    L.append("## 4. Cross product and FMI 2.0 = FMI 3.0\n")
    rows = [[c.what, _f(c.measured, 3) if not isinstance(c.measured, str) else c.measured, c.expected,
             _ok(c.passed)] for c in c4.checks]
    L.append(_table(["check", "measured", "expected", "verdict"], rows))
    L.append("")

    L.append("## 5. Null-space targets, and λ = 0\n")
    rows = []
    for r in c5:
        for sc in SCENARIOS:
            w, z = _run(r, "mfi", sc, 1.0), _run(r, "mfi", sc, 0.0)
            wrong = next(c.measured for c in r.checks if c.what == f"{sc} MFI, lambda = 0: what goes wrong")
            rows.append([r.variant, sc, _f(w["actuator_saturation_s"]), f"{w['goals_reached']}/{w['goals_total']}",
                         f"{_mm(w['length_min_m'], 4)}–{_mm(w['length_max_m'], 4)}",
                         _f(z["actuator_saturation_s"], 4), f"{z['goals_reached']}/{z['goals_total']}",
                         f"{_mm(z['length_min_m'], 4)}–{_mm(z['length_max_m'], 4)}", wrong])
    L.append(_table(["variant", "scenario", "saturation [s]", "goals", "length band [mm]",
                     "λ = 0: saturation [s]", "λ = 0: goals", "λ = 0: length band [mm]", "λ = 0: what goes wrong"],
                    rows))
    w7, z7 = _run(c5[0], "mfi", "fig7", 1.0), _run(c5[0], "mfi", "fig7", 0.0)
    w6, z6 = _run(c5[0], "mfi", "fig6", 1.0), _run(c5[0], "mfi", "fig6", 0.0)
    L.append(
        "\n*Saturation* is the time any set-point the controller sent was outside its range "
        "(`actuator_saturation_s`). With the targets it is 0 in every run. The length band is what the "
        "arm's length spanned; it follows the heights the goals and the detours need (fig7: "
        f"goals from 80 to 170 mm high, band {_mm(w7['length_min_m'], 4)}–{_mm(w7['length_max_m'], 4)} mm). "
        "The targets do **not** narrow the band: they pull the tendons to their mid-range (2.5 N), which "
        "lets the arm shorten further at the lowest pressure, so fig6's MFI run dips to "
        f"{_mm(w6['length_min_m'], 3)} mm with the targets against {_mm(z6['length_min_m'], 3)} mm without "
        "them. What they buy is the range: with λ = 0 the pressure set-point runs below its lower limit "
        f"(fig6 for {_f(z6['actuator_saturation_s'])} s, fig7 for {_f(z7['actuator_saturation_s'])} s) and in "
        f"fig7 the tip stays short of goal 2 ({z7['goals_reached']}/{z7['goals_total']} goals). In fig5 λ = 0 "
        "changes nothing that matters.\n")
    L.append("![fig7 actuators: pressure and tendons with the targets (left) and with λ = 0 (right); "
             "red lines are the ranges](img/actuators.png)\n")
    return "\n".join(L)


def _spec_table(spec: Any) -> str:
    rows = []
    for f in dataclasses.fields(spec):
        v = getattr(spec, f.name)
        if f.name in ("yaw", "rect_yaw"):
            v = f"{math.degrees(v):.0f} deg"
        rows.append([f"`{f.name}`", v if not isinstance(v, tuple) else " – ".join(str(x) for x in v)])
    return _table(["field", "value"], rows)


def _doc_section(doc: str, start: str, end: str | None) -> str:
    a = doc.index(start)
    b = doc.index(end, a) if end else len(doc)
    import re

    text = re.sub(r":(?:data|func|meth|class|mod):`~?(?:[\w.]*\.)?(\w+)`", r"`\1`", doc[a:b].strip())
    return "\n".join(line[4:] if line.startswith("    ") else line for line in text.splitlines())


def bench_markdown(summaries: dict[str, dict[str, Any]], rows: dict[str, list[dict[str, Any]]],
                   envs: dict[str, list[dict[str, Any]]], traces: list[dict[str, Any]], n: int) -> str:
    from softarm_fmu.studies import bench
    from softarm_fmu.evaluation import environments

    env_doc = environments.__doc__ or ""
    doc = bench.__doc__ or ""
    L = ["## 7. Randomised environments (`softarm bench --seeds %d`)\n" % n]
    L.append("The environment generator (`softarm_fmu/environments.py`, from its docstring):\n")
    L.append(_doc_section(env_doc, "``paper`` (the default)", "``clutter``:"))
    L.append("")
    L.append(_doc_section(env_doc, "``clutter``:", None))
    L.append("")
    L.append(_doc_section(doc, "Both controllers run", None))
    L.append("\nParameters of the two distributions:\n")
    L.append("<details><summary>paper</summary>\n\n" + _spec_table(environments.PaperSpec()) + "\n\n</details>\n")
    L.append("<details><summary>clutter</summary>\n\n" + _spec_table(environments.ClutterSpec()) + "\n\n</details>\n")

    L.append("### Composition of the environments drawn\n")
    crow = []
    for dist, es in envs.items():
        kinds = [k for e in es for k in e["kinds"]]
        nob = [len(e["kinds"]) for e in es]
        crow.append([dist, len(es), *(kinds.count(k) for k in ("wall", "plate", "sphere")),
                     *(nob.count(i) for i in (1, 2, 3))])
    L.append(_table(["distribution", "environments", "walls", "plates", "spheres", "with 1 obstacle",
                     "with 2", "with 3"], crow))
    L.append("")

    L.append("### Results\n")
    head = ["distribution", "controller", "success (Wilson 95 %)", "tip collision", "body collision (tip end / shaft)",
            "stall", "stopped short", "timeout", "error", "reached the goal but collided", "median time to goal [s]"]
    trow = []
    for dist, s in summaries.items():
        for c in ("mfi", "efp", bench.REFERENCE):
            d = s[c]
            fl = d["failures"]
            trow.append([dist, "MFI, obstacles removed" if c == bench.REFERENCE else c.upper(),
                         _pct(d["successes"], d["runs"], d["wilson95"]), fl["tip_collision"],
                         f"{fl['body_collision']} ({d['body_collision_tip_end']} / {d['body_collision_shaft']})",
                         fl["stall"], fl["stopped_short"], fl["timeout"], fl["error"], d["reached_but_collided"],
                         _f(d["median_time_to_goal_s"])])
    L.append(_table(head, trow))
    L.append("\n![bench outcomes by cause](img/bench.png)\n")
    L.append("Success by obstacle class (environments containing at least one obstacle of the class):\n")
    krow = []
    for dist, s in summaries.items():
        for c in ("mfi", "efp"):
            bk = s[c]["by_kind"]
            krow.append([dist, c.upper(), *(_pct(bk[k]["successes"], bk[k]["runs"], bk[k]["wilson95"])
                                             if k in bk else "–" for k in ("wall", "plate", "sphere"))])
    L.append(_table(["distribution", "controller", "with a wall", "with a plate", "with a sphere"], krow))
    L.append("\nPaired by environment:\n")
    L.append(_table(["distribution", "both succeed", "MFI only", "EFP only", "neither"],
                    [[d, s["paired"]["both"], s["paired"]["mfi_only"], s["paired"]["efp_only"], s["paired"]["neither"]]
                     for d, s in summaries.items()]))

    p = summaries["paper"]
    for dist, s in summaries.items():
        a, b = s["mfi"], s["efp"]
        pr = s["paired"]
        k, m = min(pr["mfi_only"], pr["efp_only"]), pr["mfi_only"] + pr["efp_only"]
        p_mc = min(1.0, 2.0 * sum(math.comb(m, i) for i in range(k + 1)) / 2 ** m) if m else 1.0
        overlap = a["wilson95"][0] <= b["wilson95"][1] and b["wilson95"][0] <= a["wilson95"][1]
        better = "MFI" if a["successes"] > b["successes"] else ("EFP" if b["successes"] > a["successes"] else None)
        L.append(f"\n*{dist}*: MFI {a['successes']}/{a['runs']}, EFP {b['successes']}/{b['runs']}; the Wilson "
                 f"intervals {'overlap' if overlap else 'do not overlap'}; of the {m} environments where exactly "
                 f"one controller succeeds, {pr['mfi_only']} are MFI's and {pr['efp_only']} EFP's (exact two-sided "
                 f"sign test on them: p = {p_mc:.2g})"
                 + (f", so {better} does better here" if better and p_mc < 0.05 else
                    ", no significant difference at the 5 % level") + ".")
        rs = [r for r in rows[dist] if r["controller"] == "mfi" and r["failure"] == "body_collision"]
        if rs:
            tc = [r["min_tip_clearance_m"] for r in rs]
            L.append(f"In the {len(rs)} MFI body collisions the tip point kept {_mm(min(tc))}–{_mm(max(tc))} mm "
                     f"from every obstacle, less than the arm radius r = 15 mm in "
                     f"{sum(t < 0.015 for t in tc)} of them.")
        walls = [r for r in rows[dist] if r["controller"] == "efp" and int(r.get("n_wall") or 0) > 0]
        if walls:
            L.append(f"EFP stalled (the fig5 trap) in {sum(r['failure'] == 'stall' for r in walls)} and stopped "
                     f"short or timed out in {sum(r['failure'] in ('stopped_short', 'timeout') for r in walls)} of "
                     f"the {len(walls)} environments with a wall.")
    L.append("\n### Point 7: \"MFI never collides where it reports success\"\n")
    mf = [r for r in rows["paper"] if r["controller"] == "mfi"]
    rbc = [r for r in mf if r["reached_all"] and r["failure"] in ("tip_collision", "body_collision")]
    L.append(
        f"`success` is defined as all goals reached *and* no collision, so no run counts as a success with a "
        f"collision ({p['mfi']['success_with_collision']} in the paper distribution). The stronger reading "
        f"— MFI reaches the goal only without touching anything — does **not** hold: {len(rbc)} of the "
        f"{sum(bool(r['reached_all']) for r in mf)} paper-distribution MFI runs that reached the goal collided "
        f"on the way (seeds {', '.join(str(r['seed']) for r in rbc) or '–'}), all of them body collisions "
        f"({sum(r['failure'] == 'body_collision' for r in rbc)}) "
        f"with the tip point itself clear ({sum(r['failure'] == 'tip_collision' for r in rbc)} tip collisions). "
        f"Where those runs touched: "
        f"{sum(r.get('body_collision_at') == 'tip_end' for r in rbc)} at the tip end (the tip point passed "
        f"closer than the arm radius r = 15 mm), {sum(r.get('body_collision_at') == 'shaft' for r in rbc)} on the "
        "shaft. Both fields act on the clearance of the tip's cross-section (the sensed distance minus the "
        "arm radius, `softarm_fmu.controller.avoidance`), so they keep the tip's tube off the obstacles; nothing steers "
        "the rest of the body.\n")

    L.append("### MFI failures in the paper distribution\n")
    frow = []
    for r in mf:
        if r["failure"]:
            at = r.get("body_collision_at")
            frow.append([r["seed"], r["kinds"], r["failure"].replace("_", " "),
                         f"{at.replace('_', ' ')} ({r.get('body_collision_sample')})" if at else "–",
                         r.get("collided_with") or "–", _f(r.get("first_collision_s")), _f(r.get("worst_time_s")),
                         _mm(r.get("worst_tip_speed_m_s")), _mm(r["min_tip_clearance_m"]),
                         _mm(r["min_body_clearance_m"]), f"{r['goals_reached']}/{r['goals_total']}",
                         _f(r["actuator_saturation_s"]), _mm(r["length_min_m"])])
    L.append(_table(["seed", "obstacles", "cause", "where (backbone sample, 0 = base)", "hit", "first contact [s]", "deepest at [s]",
                     "tip speed there [mm/s]", "tip clr. [mm]", "body clr. [mm]", "goals",
                     "p set-point out of range [s]", "shortest length [mm]"], frow))
    fails = [r for r in mf if r["failure"] == "body_collision"]
    if fails:
        nb = len(fails)
        base = [r for r in fails if r.get("body_collision_sample") == 0]
        tip_end = [r for r in fails if r.get("body_collision_at") == "tip_end"]
        other = [r for r in fails if r not in base and r not in tip_end]

        def hits(rs: list[dict[str, Any]]) -> str:
            ks = [k for r in rs for k in str(r.get("collided_with") or "").split(";") if k]
            return ", ".join(f"{ks.count(k)} {k}" for k in ("wall", "plate", "sphere") if ks.count(k)) or "none"

        L.append(f"\nWhere the {nb} MFI body collisions are: at the **base** (backbone sample 0, z = 0) in "
                 f"{len(base)} (obstacles hit: {hits(base)}); at the **tip end** in {len(tip_end)} ({hits(tip_end)}; "
                 f"{sum((r['actuator_saturation_s'] or 0) > 0 for r in tip_end)} of them with the pressure "
                 f"set-point out of range); elsewhere on the shaft in {len(other)} ({hits(other)}). "
                 f"{sum(not r['reached_all'] for r in fails)} of the {nb} never reached the goal.")
    n_sat = sum((r["actuator_saturation_s"] or 0) > 0 for r in mf if r["failure"])
    L.append(f"\n{n_sat} of these {len(frow)} runs also sent pressure set-points out of range: the shortest "
             "length there is the length at the lowest pressure with the tendons at their null-space target.\n")
    L.append("### Defects traced (re-runs of bench environments)\n")
    for tr in traces:
        L.append(trace_markdown(tr))
    return "\n".join(L)


# --------------------------------------------------------------------------- main


def _git_head() -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "softarm_fmu", "models", "fmu_src"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        return sha + (" (with uncommitted changes in softarm_fmu/, models/ or fmu_src/)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100, help="bench environments per distribution (default 100)")
    ap.add_argument("--workers", type=int, default=1, help="bench worker processes (default 1)")
    ap.add_argument("--docs", default=str(ROOT / "docs"), help="where claims.md and img/ go (default docs/)")
    ap.add_argument("--out", default=str(ROOT / "out" / "claims"), help="bench and JSON outputs (default out/claims)")
    ap.add_argument("--trace", action="append", default=None, metavar="DIST:SEED",
                    help="bench environment to trace with MFI (default: clutter:73 and one paper-distribution "
                         "MFI failure per mechanism, see pick_traces)")
    args = ap.parse_args(argv)

    from softarm_fmu.studies import bench, claims
    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.cli import main as softarm
    from softarm_fmu.fmi import load_fmu

    t0 = time.perf_counter()
    docs, out = Path(args.docs), Path(args.out)
    img = docs / "img"
    img.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    paths = {v: build_fmu(v) for v in (2, 3)}

    cache = claims.RunCache(paths)
    results = claims.evaluate_claims(cache, progress=True)
    (out / "claims.json").write_text(json.dumps([r.as_dict() for r in results], indent=1) + "\n")
    steps = sum(int(cache.metrics(k)["steps"]) for k in claims.matrix_keys())

    bench_dirs = {"paper": out / "bench-paper", "clutter": out / "bench-clutter"}
    rc = softarm(["bench", "--seeds", str(args.seeds), "--workers", str(args.workers),
                  "--out", str(bench_dirs["paper"])])
    if rc != 0:
        print(f"make_claims_report: softarm bench exited with {rc}", file=sys.stderr)
        return rc
    bench.bench_to_dir(args.seeds, bench_dirs["clutter"], paths[2], workers=args.workers, distribution="clutter")
    summaries, rows, envs = {}, {}, {}
    for dist, d in bench_dirs.items():
        summaries[dist] = json.loads((d / "summary.json").read_text())
        envs[dist] = json.loads((d / "environments.json").read_text())
        rows[dist] = _read_rows(d / "runs.csv")  # the per-run rows as the bench wrote them

    fmu2 = load_fmu(paths[2])
    if args.trace is None:
        trace_specs = ([("clutter", 73)] if args.seeds > 73 else []) + pick_traces(rows["paper"])
    else:
        trace_specs = [(t.split(":")[0], int(t.split(":")[1])) for t in args.trace]
    traces = [trace_run(fmu2, s, d) for d, s in trace_specs]

    figs = [fig5_figure(cache, img / "fig5.png"), fig7_figure(cache, img / "fig7.png"),
            actuator_figure(cache, img / "actuators.png"), bench_figure(summaries, img / "bench.png")]

    head = [
        "# The paper's claims, measured",
        "",
        "Generated by `python analysis/make_claims_report.py` (do not edit by hand) from code at commit "
        f"{_git_head()}. The claims of issue 3 (\"What must hold\" 1–5 and 7) are evaluated by "
        "`softarm_fmu/claims.py` on co-simulated runs of the plant FMU (fmpy) and asserted by "
        f"`tests/test_claims.py`; the claims matrix is {len(claims.matrix_keys())} runs, {steps} closed-loop "
        "steps. The bench is `softarm bench` (`softarm_fmu/bench.py`, asserted by `tests/test_bench.py`).",
        "",
        "",
    ]
    text = "\n".join(head) + claims_markdown(results) + "\n" + bench_markdown(summaries, rows, envs, traces,
                                                                               args.seeds)
    (docs / "claims.md").write_text(text.rstrip() + "\n")
    (out / "traces.json").write_text(json.dumps(traces, indent=1) + "\n")
    for p in [docs / "claims.md", *figs]:
        print(p)
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0 if all(r.passed for r in results) else 1


def _read_rows(path: Path) -> list[dict[str, Any]]:
    import csv

    def conv(v: str) -> Any:
        if v == "":
            return None
        if v in ("True", "False"):
            return v == "True"
        try:
            return json.loads(v)
        except ValueError:
            return v

    with open(path) as fh:
        return [{k: conv(v) for k, v in r.items()} for r in csv.DictReader(fh)]


if __name__ == "__main__":
    sys.exit(main())

"""The pictures of ``docs/claims.md`` (``docs/img/*.png``), drawn from the runs."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..claims import TIP, RunKey

__all__ = ["DPI", "write_all", "fig5_figure", "fig7_figure", "actuator_figure", "bench_figure"]

DPI = 80


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_run(ax: Any, o: Any, count: int = 6, view: tuple[float, float] = (20.0, -60.0),
              lims: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    from ...evaluation.plots import draw_obstacles, snapshot_indices, tube_surface

    rec = o.result.rec
    body, tip = np.asarray(rec.body), np.asarray(rec.x_tip)
    goals = np.array([g.position for g in o.scenario.goals])
    reach = [int(round(t / o.result.dt)) for t in (o.metrics.get("time_to_goals_s") or []) if t is not None]
    idx = snapshot_indices(len(tip), count, reach)
    cmap = _pyplot().get_cmap("Blues")
    draw_obstacles(ax, o.scenario.obstacles)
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


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def fig5_figure(cache: Any, path: Path) -> Path:
    """fig5 in tip mode: EFP stalls in front of the plate, MFI goes round its edge."""
    plt = _pyplot()
    oe, om = cache.outcome(RunKey("fig5", "efp")), cache.outcome(RunKey("fig5", "mfi"))
    lo, hi = np.array([-0.06, -0.16, 0.0]), np.array([0.24, 0.16, 0.32])
    fig = plt.figure(figsize=(9.0, 4.0))
    for j, (o, name) in enumerate(((oe, "EFP"), (om, "MFI"))):
        ax = fig.add_subplot(1, 2, j + 1, projection="3d")
        _draw_run(ax, o, view=(32.0, -125.0), lims=(lo, hi))
        m = o.metrics
        ax.set_title(f"fig5, {name}: goals {m['goals_reached']}/{m['goals_total']}, "
                     f"stalled {'yes' if m['stalled'] else 'no'}", fontsize=8)
    return _save(fig, path)


def fig7_figure(cache: Any, path: Path) -> Path:
    """fig7 in tip mode: the four goals in order, in 3-D and from above."""
    from ...evaluation.formatting import fmt
    from ...evaluation.plots import draw_footprints

    plt = _pyplot()
    o = cache.outcome(RunKey("fig7", "mfi"))
    fig = plt.figure(figsize=(9.0, 4.0))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    _draw_run(ax, o, count=7, view=(22.0, -70.0))
    m = o.metrics
    ax.set_title(f"fig7, MFI: goals {m['goals_reached']}/{m['goals_total']} at "
                 f"{', '.join(fmt(t, digits=4) for t in m['time_to_goals_s'])} s", fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    draw_footprints(ax2, o.scenario.obstacles)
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
    return _save(fig, path)


def actuator_figure(cache: Any, path: Path) -> Path:
    """fig7 MFI pressure and tendons with the null-space targets and with lambda = 0."""
    plt = _pyplot()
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
    return _save(fig, path)


def bench_figure(benches: dict[str, Any], path: Path) -> Path:
    """Outcomes by cause per distribution, avoidance mode and controller (stacked bars,
    :func:`softarm_fmu.evaluation.bench_plots.plot_outcomes`, as ``softarm bench`` draws its own)."""
    from ...evaluation.bench_plots import plot_outcomes
    from ..bench import CONTROLLERS
    from .markdown import bench_arms

    bars = [(f"{dist}, {mode}: {c.upper()}", d) for dist, b in benches.items()
            for mode, c, d in bench_arms(b.summary) if c in CONTROLLERS]
    return plot_outcomes(bars, path, title="the randomised bench: the outcome of every run")


def write_all(data: Any, img: Path) -> list[Path]:
    """Every figure of the document into ``img``."""
    cache = data.cache
    assert TIP in data.claims
    return [fig5_figure(cache, img / "fig5.png"), fig7_figure(cache, img / "fig7.png"),
            actuator_figure(cache, img / "actuators.png"), bench_figure(data.benches, img / "bench.png")]

"""Pictures of a run (matplotlib, Agg backend, PNG).

* :func:`plot_snapshots` — 3-D snapshots of the arm body (a tube of radius ``r``
  around the backbone) at several instants, lighter to darker in time, with the
  obstacles (rectangles as polygons, spheres, boxes), the goals (red dots) and
  the tip path, from one or two viewpoints, in the style of the paper's Fig. 5–7; in body
  mode the body points that avoided (telemetry ``body_point``) in magenta, large at a snapshot.
* :func:`plot_actuators` — the six actuator traces (set-point sent ``q_cmd`` and
  state ``q``) against their limits ``q_min`` / ``q_max``.
* :func:`plot_timeseries` — distance to the current goal, tip and body clearance,
  tip speed and arm length over time.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

__all__ = ["plot_snapshots", "plot_actuators", "plot_timeseries", "snapshot_indices", "tube_surface",
           "draw_obstacles", "draw_footprints", "avoiding_body_points"]

_ACT_LABELS = ("base x [m]", "base y [m]", "tendon f1 [N]", "tendon f2 [N]", "tendon f3 [N]", "pressure p [Pa]")


def snapshot_indices(n: int, count: int, extra: Sequence[int] = ()) -> list[int]:
    """``count`` sample indices spread evenly over ``0..n-1``, merged with ``extra``."""
    if n <= 0:
        return []
    base = np.linspace(0, n - 1, max(count, 1)).round().astype(int).tolist()
    return sorted({int(i) for i in base} | {int(i) for i in extra if 0 <= i < n})


def tube_surface(points: np.ndarray, radius: float, n_around: int = 14) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mesh ``(X, Y, Z)`` of shape ``(len(points), n_around)`` of a tube around a polyline.

    Cross-sections are circles in the planes normal to the local tangent, with
    parallel-transported frames (no twist).
    """
    p = np.asarray(points, dtype=float)
    n = len(p)
    t = np.gradient(p, axis=0) if n > 1 else np.array([[0.0, 0.0, 1.0]])
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-15)
    ref = np.array([1.0, 0.0, 0.0]) if abs(t[0, 0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(t[0], ref)
    u /= np.linalg.norm(u)
    us = [u]
    for k in range(1, n):
        u = us[-1] - (us[-1] @ t[k]) * t[k]
        nu = np.linalg.norm(u)
        u = u / nu if nu > 1e-12 else us[-1]
        us.append(u)
    U = np.array(us)
    V = np.cross(t, U)
    a = np.linspace(0.0, 2.0 * np.pi, n_around)
    ring = np.cos(a)[None, :, None] * U[:, None, :] + np.sin(a)[None, :, None] * V[:, None, :]
    surf = p[:, None, :] + radius * ring
    return surf[..., 0], surf[..., 1], surf[..., 2]


def draw_obstacles(ax: Any, obstacles: Sequence[Any]) -> None:
    """The obstacles on a 3-D axis: rectangles as polygons, boxes as six faces, spheres as surfaces."""
    for ob in obstacles:
        kind = type(ob).__name__.lower()
        if kind == "rectangle":
            poly = Poly3DCollection([ob.corners()], facecolor="0.15", edgecolor="k", alpha=0.55)
            ax.add_collection3d(poly)
        elif kind == "box":
            c = np.asarray(ob.center)
            h = 0.5 * np.asarray(ob.size)
            faces = []
            for axis in range(3):
                for s in (-1.0, 1.0):
                    others = [i for i in range(3) if i != axis]
                    quad = []
                    for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                        v = np.empty(3)
                        v[axis] = s * h[axis]
                        v[others[0]] = a * h[others[0]]
                        v[others[1]] = b * h[others[1]]
                        quad.append(c + v)
                    faces.append(quad)
            ax.add_collection3d(Poly3DCollection(faces, facecolor="0.3", edgecolor="k", alpha=0.45))
        elif kind == "sphere":
            uu, vv = np.mgrid[0:2 * np.pi:24j, 0:np.pi:13j]
            c = np.asarray(ob.center)
            R = float(ob.radius)
            ax.plot_surface(c[0] + R * np.cos(uu) * np.sin(vv), c[1] + R * np.sin(uu) * np.sin(vv),
                            c[2] + R * np.cos(vv), color="0.25", alpha=0.5, linewidth=0, shade=True)


def _limits(points: np.ndarray, obstacles: Sequence[Any], pad: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    pts = [np.asarray(points).reshape(-1, 3)]
    for ob in obstacles:
        c = np.asarray(ob.center, dtype=float)
        r = float(getattr(ob, "bounding_radius", 0.0))
        pts.append(np.array([c - r, c + r]))
    allp = np.concatenate(pts)
    lo = np.nanmin(allp, axis=0) - pad
    hi = np.nanmax(allp, axis=0) + pad
    lo[2] = min(lo[2], 0.0)
    return lo, hi


def plot_snapshots(
    rec: Any,
    obstacles: Sequence[Any],
    goals: np.ndarray,
    r: float,
    path: str | Path,
    *,
    title: str = "",
    count: int = 6,
    extra_indices: Sequence[int] = (),
    views: Sequence[tuple[float, float]] = ((22.0, -60.0), (22.0, 30.0)),
    top_view: bool = True,
) -> Path:
    """3-D snapshots of the arm with obstacles, goals and tip path; save a PNG.

    Parameters
    ----------
    rec : Recording
        ``body`` (N, M, 3), ``x_tip`` (N, 3), ``t`` (N,).
    obstacles : sequence
        :mod:`softarm_fmu.world.obstacles` objects.
    goals : (G, 3) array
    r : float
        Arm radius (tube radius).
    path : path
        Output PNG.
    count : int
        Number of evenly spaced snapshots (goal-reach samples may be added via ``extra_indices``).
    views : sequence of (elev, azim)
        One 3-D subplot per viewpoint.
    top_view : bool
        Add a 2-D view from above (obstacles projected on the ground plane).
    """
    body = np.asarray(rec.body)
    tip = np.asarray(rec.x_tip)
    n = len(tip)
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    idx = snapshot_indices(n, count, extra_indices)
    lo, hi = _limits(np.concatenate([body.reshape(-1, 3), goals]) if n else goals, obstacles)
    n_panels = len(views) + (1 if top_view else 0)
    fig = plt.figure(figsize=(6.0 * n_panels, 6.6))
    cmap = plt.get_cmap("Blues")
    for j, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, n_panels, j + 1, projection="3d")
        draw_obstacles(ax, obstacles)
        for m, k in enumerate(idx):
            shade = 0.35 + 0.6 * (m / max(len(idx) - 1, 1))
            X, Y, Z = tube_surface(body[k], r)
            ax.plot_surface(X, Y, Z, color=cmap(shade), alpha=0.85, linewidth=0, shade=True)
            ax.scatter(*body[k, 0], color="k", s=12, marker="s")
        if n:
            ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], color="tab:orange", lw=1.4, label="tip path")
            ax.plot(body[:, 0, 0], body[:, 0, 1], np.zeros(n), color="0.4", lw=1.0, ls="--", label="base path")
        bp = avoiding_body_points(rec)
        if bp is not None:
            pts, at = bp
            if len(pts):
                ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], color="magenta", s=4, alpha=0.5, depthshade=False,
                           label="body point avoiding")
            for k in idx:  # at a snapshot: the body point that avoids there, marked large
                if at[k]:
                    p = np.asarray(rec.channels["body_point"][k], dtype=float)
                    ax.scatter([p[0]], [p[1]], [p[2]], color="magenta", edgecolor="k", s=60, marker="X",
                               depthshade=False, zorder=11)
        ax.scatter(goals[:, 0], goals[:, 1], goals[:, 2], color="red", edgecolor="k", s=50, depthshade=False,
                   label="goals", zorder=10)
        for g, gp in enumerate(goals):
            ax.text(gp[0], gp[1], gp[2] + 0.01, str(g + 1), color="red", fontsize=8)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.view_init(elev=elev, azim=azim)
        if j == 0:
            ax.legend(loc="upper left", fontsize=7)
    if top_view:
        ax2 = fig.add_subplot(1, n_panels, n_panels)
        _draw_top_view(ax2, rec, obstacles, goals, r, idx, lo, hi, cmap)
    times = ", ".join(f"{rec.t[k]:.1f}" for k in idx) if n else ""
    fig.suptitle((title + "\n" if title else "") + f"snapshots at t = {times} s (light to dark)", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def avoiding_body_points(rec: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Body mode: the recorded body points that avoided (telemetry ``body_point``).

    Returns ``(points (K, 3), mask (N,))`` -- the finite samples of ``body_point`` and
    which samples have one -- or ``None`` when the recording has no such channel (tip mode).
    """
    ch = getattr(rec, "channels", None)
    if ch is None or "body_point" not in ch:
        return None
    bp = np.asarray(ch["body_point"], dtype=float).reshape(-1, 3)
    mask = np.all(np.isfinite(bp), axis=1)
    return bp[mask], mask


def draw_footprints(ax: Any, obstacles: Sequence[Any]) -> None:
    """The obstacles' footprints on a 2-D axis seen from above (x, y)."""
    from matplotlib.patches import Circle, Polygon

    for ob in obstacles:
        kind = type(ob).__name__.lower()
        if kind == "rectangle":
            ax.add_patch(Polygon(ob.corners()[:, :2], closed=True, facecolor="0.2", edgecolor="k", alpha=0.6))
        elif kind == "box":
            c, h = np.asarray(ob.center), 0.5 * np.asarray(ob.size)
            ax.add_patch(Polygon([[c[0] - h[0], c[1] - h[1]], [c[0] + h[0], c[1] - h[1]], [c[0] + h[0], c[1] + h[1]],
                                  [c[0] - h[0], c[1] + h[1]]], closed=True, facecolor="0.3", edgecolor="k", alpha=0.5))
        elif kind == "sphere":
            ax.add_patch(Circle(tuple(np.asarray(ob.center)[:2]), float(ob.radius), facecolor="0.25",
                                edgecolor="k", alpha=0.5))


def _draw_top_view(ax: Any, rec: Any, obstacles: Sequence[Any], goals: np.ndarray, r: float,
                   idx: Sequence[int], lo: np.ndarray, hi: np.ndarray, cmap: Any) -> None:
    """View from above: obstacles' footprints, body snapshots (width 2r), tip and base paths, goals."""
    draw_footprints(ax, obstacles)
    body = np.asarray(rec.body)
    # line width of 2 r in data units -> points
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    fig = ax.figure
    fig.canvas.draw()
    bbox = ax.get_window_extent()
    pts_per_m = bbox.width / max(hi[0] - lo[0], 1e-9) * 72.0 / fig.dpi
    for m, k in enumerate(idx):
        shade = 0.35 + 0.6 * (m / max(len(idx) - 1, 1))
        ax.plot(body[k, :, 0], body[k, :, 1], color=cmap(shade), lw=max(2 * r * pts_per_m, 1.0),
                solid_capstyle="round", alpha=0.8)
    if len(body):
        ax.plot(rec.x_tip[:, 0], rec.x_tip[:, 1], color="tab:orange", lw=1.4, label="tip path")
        ax.plot(body[:, 0, 0], body[:, 0, 1], color="0.4", lw=1.0, ls="--", label="base path")
    ax.scatter(goals[:, 0], goals[:, 1], color="red", edgecolor="k", s=50, zorder=10, label="goals")
    for g, gp in enumerate(goals):
        ax.annotate(str(g + 1), gp[:2], textcoords="offset points", xytext=(4, 4), color="red", fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("view from above", fontsize=9)
    ax.grid(alpha=0.3)


def plot_actuators(rec: Any, q_min: np.ndarray, q_max: np.ndarray, path: str | Path, *, title: str = "") -> Path:
    """Six subplots: ``q_cmd`` (sent set-point) and ``q`` (state) against ``q_min``/``q_max``."""
    t = np.asarray(rec.t)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for j, ax in enumerate(axes.ravel()):
        ax.plot(t, rec.q_cmd[:, j], color="tab:blue", lw=1.0, ls="--", label="q_cmd (sent)")
        ax.plot(t, rec.q[:, j], color="tab:green", lw=1.4, label="q (state)")
        ax.axhline(q_min[j], color="red", lw=1.0, label="q_min / q_max")
        ax.axhline(q_max[j], color="red", lw=1.0)
        ax.set_ylabel(_ACT_LABELS[j])
        ax.grid(alpha=0.3)
        span = float(q_max[j] - q_min[j])
        data = np.concatenate([rec.q[:, j], rec.q_cmd[np.isfinite(rec.q_cmd[:, j]), j]])
        lo = min(float(np.min(data)) if data.size else q_min[j], q_min[j]) - 0.05 * span
        hi = max(float(np.max(data)) if data.size else q_max[j], q_max[j]) + 0.05 * span
        ax.set_ylim(lo, hi)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title or "actuators", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def plot_timeseries(rec: Any, goals: np.ndarray, goal_index: np.ndarray, d_tip: np.ndarray | None,
                    d_body: np.ndarray | None, dt: float, r_gl: float, path: str | Path, *, title: str = "") -> Path:
    """Distance to the current goal, clearances, tip speed and arm length over time."""
    t = np.asarray(rec.t)
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    gi = np.clip(np.asarray(goal_index), 0, max(len(goals) - 1, 0))
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    if len(goals):
        axes[0].plot(t, np.linalg.norm(rec.x_tip - goals[gi], axis=1), color="tab:blue")
    axes[0].axhline(r_gl, color="0.5", ls=":", label="r_gl")
    axes[0].set_ylabel("|x_g - x_tip| [m]")
    axes[0].legend(fontsize=7)
    if d_tip is not None:
        axes[1].plot(t, d_tip, label="tip", color="tab:orange")
        axes[1].plot(t, d_body, label="body (- r)", color="tab:purple")
        axes[1].axhline(0.0, color="red", lw=1.0)
        axes[1].legend(fontsize=7)
    axes[1].set_ylabel("clearance [m]")
    if len(t) > 1:
        axes[2].plot(t[1:], np.linalg.norm(np.diff(rec.x_tip, axis=0), axis=1) / dt, color="tab:green")
    axes[2].axhline(1e-3, color="0.5", ls=":", label="stall speed 1 mm/s")
    axes[2].set_ylabel("tip speed [m/s]")
    axes[2].legend(fontsize=7)
    axes[3].plot(t, rec.length, color="tab:brown")
    axes[3].set_ylabel("length [m]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out

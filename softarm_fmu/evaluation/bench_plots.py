"""Pictures of a bench (matplotlib, Agg backend, PNG): every run's outcome, and the failures seen.

* :func:`plot_outcomes` -- one bar per controller and avoidance mode: the share of runs
  that succeeded and, stacked after it, the share of each failure cause, with the success
  rate's Wilson 95 % interval and ``k/n`` on each bar; the failures as prominent as the
  successes.
* :func:`plot_failure_gallery` -- 3-D panels of failed runs: the obstacles, the tip path,
  the base path, the goal and the arm (a tube of radius ``r``) at the moment that decided
  the run (the deepest contact, or the end of a run that stopped or timed out).
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .plots import _limits, draw_obstacles, plt, tube_surface

__all__ = ["OUTCOME_COLOURS", "FailureCase", "outcome_bars", "plot_outcomes", "plot_failure_gallery"]

#: Bar colour of each outcome (success, then the failure causes in their order of precedence).
OUTCOME_COLOURS: dict[str, str] = {
    "success": "tab:green", "error": "black", "tip_collision": "tab:red", "body_collision": "tab:purple",
    "stall": "tab:orange", "stopped_short": "gold", "timeout": "tab:gray",
}


def _label(controller: str, mode: str) -> str:
    return f"{controller.upper()} ({mode})" if controller != "mfi_free" else "MFI, obstacles removed (tip)"


def outcome_bars(by_mode: Mapping[str, Mapping[str, Mapping[str, Any]]],
                 reference: Mapping[str, Any] | None = None) -> list[tuple[str, Mapping[str, Any]]]:
    """The bars of :func:`plot_outcomes` for one bench: ``(label, stats)`` per mode and controller of
    ``by_mode`` (``summary["by_mode"]`` of :func:`softarm_fmu.studies.bench.summarise`), and the
    obstacle-free reference runs last."""
    bars: list[tuple[str, Mapping[str, Any]]] = [(_label(c, m), s) for m, per in by_mode.items()
                                                  for c, s in per.items()]
    if reference is not None:
        bars.append((_label("mfi_free", "tip"), reference))
    return bars


def plot_outcomes(bars: Sequence[tuple[str, Mapping[str, Any]]], path: str | Path, *, title: str = "") -> Path:
    """The outcome of every run, one stacked bar per ``(label, stats)``; save a PNG.

    ``stats`` as :func:`softarm_fmu.studies.bench.summarise` gives them per controller and mode:
    ``runs``, ``successes``, ``wilson95`` and ``failures`` (a count per cause).  Each bar is the
    share of runs that succeeded, then of each failure cause, with the success rate's Wilson
    95 % interval and ``successes/runs``.
    """
    fig, ax = plt.subplots(figsize=(9.0, 1.6 + 0.55 * max(len(bars), 1)), layout="constrained")
    causes = [c for c in OUTCOME_COLOURS if c != "success"]
    drawn: set[str] = set()
    for y, (label, s) in enumerate(bars):
        n = max(int(s.get("runs") or 0), 1)
        left = 0.0
        parts = [("success", int(s.get("successes") or 0))] + [(c, int((s.get("failures") or {}).get(c, 0)))
                                                               for c in causes]
        for cause, count in parts:
            if count == 0:
                continue
            w = count / n
            ax.barh(y, w, left=left, color=OUTCOME_COLOURS[cause], edgecolor="white",
                    label=cause.replace("_", " ") if cause not in drawn else None)
            if w >= 0.06:
                ax.text(left + w / 2, y, f"{count}", ha="center", va="center", fontsize=8,
                        color="white" if cause not in ("stopped_short",) else "black")
            drawn.add(cause)
            left += w
        lo, hi = (s.get("wilson95") or [None, None])[:2]
        if lo is not None and hi is not None:
            rate = int(s.get("successes") or 0) / n
            # the interval holds the rate; max(., 0): its rounding at rate 0 or 1
            # drawn along the bar's upper edge, clear of the counts written in its middle
            ax.errorbar(rate, y - 0.28, xerr=[[max(rate - lo, 0.0)], [max(hi - rate, 0.0)]], fmt="none",
                        ecolor="k", capsize=3, lw=1.2)
        ax.text(1.01, y, f"{int(s.get('successes') or 0)}/{int(s.get('runs') or 0)}", va="center", fontsize=9)
    ax.set_yticks(range(len(bars)), [b[0] for b in bars])
    ax.invert_yaxis()
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("share of runs (success first, then each failure cause; bar: success rate's Wilson 95 % interval)")
    fig.legend(loc="outside lower center", ncol=7, fontsize=8, frameon=False)
    ax.set_title(title or "outcome of every run", fontsize=10)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


@dataclass(frozen=True)
class FailureCase:
    """One failed run to draw: its recording, scene and the sample that decided it.

    Attributes
    ----------
    title : str
        Panel title (seed, controller, mode, cause, detail).
    rec : Recording
        ``x_tip`` (N, 3) and ``body`` (N, M, 3).
    obstacles : sequence
    goals : (G, 3) array
    sample : int
        The sample at which the arm is drawn.
    """

    title: str
    rec: Any
    obstacles: Sequence[Any]
    goals: np.ndarray
    sample: int


def plot_failure_gallery(cases: Sequence[FailureCase], r: float, path: str | Path, *, title: str = "",
                         columns: int = 4) -> Path:
    """3-D panels of failed runs (see the module docstring); save a PNG.

    ``r`` is the arm radius (the tube drawn).  With no case, one panel says that no run failed.
    """
    n = max(len(cases), 1)
    cols = min(columns, n)
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(4.2 * cols, 4.3 * rows))
    if not cases:
        ax = fig.add_subplot(1, 1, 1)
        ax.axis("off")
        ax.text(0.5, 0.5, "no run failed", ha="center", va="center", fontsize=12)
    for i, case in enumerate(cases):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        body = np.asarray(case.rec.body, dtype=float)
        tip = np.asarray(case.rec.x_tip, dtype=float)
        goals = np.asarray(case.goals, dtype=float).reshape(-1, 3)
        k = min(max(int(case.sample), 0), len(tip) - 1)
        draw_obstacles(ax, case.obstacles)
        ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], color="tab:orange", lw=1.2, label="tip path")
        ax.plot(body[:, 0, 0], body[:, 0, 1], np.zeros(len(body)), color="0.4", lw=0.9, ls="--", label="base path")
        X, Y, Z = tube_surface(body[k], r)
        ax.plot_surface(X, Y, Z, color="tab:blue", alpha=0.85, linewidth=0, shade=True)
        ax.scatter(*tip[0], color="k", s=14, marker="o", depthshade=False, label="tip start")
        ax.scatter(goals[:, 0], goals[:, 1], goals[:, 2], color="red", edgecolor="k", s=40, depthshade=False,
                   label="goal", zorder=10)
        lo, hi = _limits(np.concatenate([body.reshape(-1, 3), goals]), case.obstacles)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)))
        ax.view_init(elev=24.0, azim=-60.0)
        ax.tick_params(labelsize=6)
        ax.set_title(case.title, fontsize=8)
        if i == 0:
            ax.legend(loc="upper left", fontsize=6)
    if title:  # wrapped to the figure's width (a gallery of one panel is narrow)
        fig.suptitle(textwrap.fill(title, 48 * cols), fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out

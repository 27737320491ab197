"""Stability maps over the gain planes (K_P, K_D) and (K_Pz, K_Dz) for several lambda.

Each grid point is the worst of the SISO loops (the three task axes, or the three null
directions) at the operating point: the smallest gain margin, phase margin and delay
margin, and stability from the closed-loop poles.  A point is *acceptable* when it is
stable with GM >= 6 dB, PM >= 45 deg and a delay margin >= 2 samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .loops import DiscretePlant, NullGains, PDGains, null_loop_direction, pd_loop_axis
from .margins import frequency_grid, siso_margins

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from matplotlib.axes import Axes

__all__ = ["GainMap", "pd_map", "null_map", "plot_map", "REQUIRED"]

#: The design requirement (docs/gains.md): GM [dB], PM [deg], delay margin [samples].
REQUIRED = {"gm_db": 6.0, "pm_deg": 45.0, "delay_samples": 2.0}


@dataclass
class GainMap:
    """Worst-loop margins on a gain grid (arrays of shape ``(len(y), len(x))``)."""

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    gm_db: np.ndarray
    pm_deg: np.ndarray
    delay_samples: np.ndarray
    stable: np.ndarray
    title: str
    marks: dict

    @property
    def acceptable(self) -> np.ndarray:
        """Stable with GM >= 6 dB, PM >= 45 deg, delay margin >= 2 samples."""
        return (self.stable & (self.gm_db >= REQUIRED["gm_db"]) & (self.pm_deg >= REQUIRED["pm_deg"])
                & (self.delay_samples >= REQUIRED["delay_samples"]))

    def as_dict(self) -> dict:
        """JSON-ready summary (the grids as nested lists)."""
        def clean(a: np.ndarray) -> list:
            return [[(float(v) if math.isfinite(v) else None) for v in row] for row in a]
        return {"x_name": self.x_name, "y_name": self.y_name, "x": self.x.tolist(), "y": self.y.tolist(),
                "gm_db": clean(self.gm_db), "pm_deg": clean(self.pm_deg),
                "delay_samples": clean(self.delay_samples), "stable": self.stable.tolist(),
                "acceptable": self.acceptable.tolist(), "title": self.title, "marks": self.marks}


def _worst(loops) -> tuple[float, float, float, bool]:
    gm, pm, dm, st = math.inf, math.inf, math.inf, True
    for L, w in loops:
        m = siso_margins(L, w, disk=False)
        gm, pm, dm = min(gm, m.gm_db), min(pm, m.pm_deg), min(dm, m.delay_margin_samples)
        st = st and m.stable
    return gm, pm, dm, st


def _grid(xs: Sequence[float], ys: Sequence[float], fn) -> tuple[np.ndarray, ...]:
    shape = (len(ys), len(xs))
    out = [np.full(shape, np.nan) for _ in range(3)] + [np.zeros(shape, bool)]
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            gm, pm, dm, st = fn(float(xv), float(yv))
            out[0][i, j], out[1][i, j], out[2][i, j], out[3][i, j] = gm, pm, dm, st
    return tuple(out)


def pd_map(plant: DiscretePlant, K_P: Sequence[float], K_D: Sequence[float], marks: dict | None = None,
           n_freq: int = 600) -> GainMap:
    """Worst task-axis PD-stop margins over the ``(K_P, K_D)`` grid."""
    w = frequency_grid(plant.dt, n_freq)

    def fn(kp: float, kd: float):
        g = PDGains(kp, kd)
        return _worst((pd_loop_axis(plant, g, i), w) for i in range(3))

    gm, pm, dm, st = _grid(K_P, K_D, fn)
    return GainMap("K_P", "K_D", np.asarray(K_P, float), np.asarray(K_D, float), gm, pm, dm, st,
                   "PD stop (worst task axis)", dict(marks or {}))


def null_map(plant: DiscretePlant, K_Pz: Sequence[float], K_Dz: Sequence[float], lam: float,
             marks: dict | None = None, T: np.ndarray | None = None, n_freq: int = 600) -> GainMap:
    """Worst null-direction margins over the ``(K_Pz, K_Dz)`` grid at ``lambda = lam``."""
    w = frequency_grid(plant.dt, n_freq)

    def fn(kp: float, kd: float):
        g = NullGains(kp, kd, lam)
        return _worst((null_loop_direction(plant, g, i, T), w) for i in range(3))

    gm, pm, dm, st = _grid(K_Pz, K_Dz, fn)
    return GainMap("K_Pz", "K_Dz", np.asarray(K_Pz, float), np.asarray(K_Dz, float), gm, pm, dm, st,
                   f"null space (worst direction), lambda = {lam:g}", dict(marks or {}))


def plot_map(m: GainMap, ax: Axes) -> None:
    """Draw a map on a matplotlib axis: acceptable region shaded, contours, marks."""
    X, Y = np.meshgrid(m.x, m.y)
    ax.contourf(X, Y, m.acceptable.astype(float), levels=[0.5, 1.5], colors=["#b7e4c7"])
    ax.contour(X, Y, m.stable.astype(float), levels=[0.5], colors="k", linewidths=1.5)
    # margins of unstable loops mean nothing: mask them
    gm = np.where(m.stable, np.where(np.isfinite(m.gm_db), m.gm_db, 60.0), np.nan)
    pm = np.where(m.stable, np.where(np.isfinite(m.pm_deg), m.pm_deg, 90.0), np.nan)
    cs = ax.contour(X, Y, gm, levels=[6, 12, 20], colors="tab:blue", linewidths=0.8)
    ax.clabel(cs, fmt="GM %g dB", fontsize=7)
    cs = ax.contour(X, Y, pm, levels=[30, 45, 60], colors="tab:red", linewidths=0.8, linestyles="--")
    ax.clabel(cs, fmt="PM %g°", fontsize=7)
    styles = {"defaults": ("*", "k"), "recommended": ("o", "tab:purple")}
    for name, (xv, yv) in m.marks.items():
        mk, col = styles.get(name, ("x", "tab:gray"))
        ax.plot([xv], [yv], mk, color=col, markersize=11 if mk == "*" else 8, label=name,
                markerfacecolor=col if mk == "*" else "none", markeredgewidth=1.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(m.x_name)
    ax.set_ylabel(m.y_name)
    ax.set_title(m.title + "\nshaded: GM ≥ 6 dB, PM ≥ 45°, delay ≥ 2 samples; black: stability limit",
                 fontsize=8)
    if m.marks:
        ax.legend(fontsize=7, loc="lower right")

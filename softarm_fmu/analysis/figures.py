"""Figures of the analysis report (matplotlib, Agg backend)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .loops import closed_loop_matrix, null_loop_direction, pd_loop_axis
from .maps import REQUIRED, plot_map
from .margins import critical_gain, freqresp, frequency_grid, siso_margins

if TYPE_CHECKING:  # pragma: no cover - annotations only (report imports this module)
    from .report import Analysis

__all__ = ["make_all"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, dpi: int = 110) -> Path:
    """Lay out ``fig``, write it to ``path`` and close it; return ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return path


def _worst_loops(a: Analysis):
    P, pd, ns = a.model.plant, a.model.pd, a.model.ns
    w = frequency_grid(P.dt, 1500)
    pls = [pd_loop_axis(P, pd, i) for i in range(3)]
    nls = [null_loop_direction(P, ns, i) for i in range(3)]
    pm = [siso_margins(L, w, disk=False) for L in pls]
    nm = [siso_margins(L, w, disk=False) for L in nls]
    i = int(np.argmin([m.delay_margin_samples for m in pm]))
    j = int(np.argmin([m.delay_margin_samples for m in nm]))
    return [(f"PD stop, axis {'xyz'[i]}", pls[i], pm[i]), (f"null space, direction {j}", nls[j], nm[j])]


def bode(a: Analysis, out: Path) -> Path:
    """Bode plots of the worst SISO loops with the gain and phase margins marked."""
    plt = _plt()
    loops = _worst_loops(a)
    fig, axs = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    for c, (name, L, m) in enumerate(loops):
        w = frequency_grid(L.dt, 2000)
        H = freqresp(L, w)[:, 0, 0]
        mag = 20 * np.log10(np.abs(H))
        ph = np.degrees(np.unwrap(np.angle(H)))
        # shift the phase so that it starts in (-360, 0]
        ph -= 360.0 * math.ceil(ph[0] / 360.0)
        ax = axs[0, c]
        ax.semilogx(w, mag)
        ax.axhline(0, color="k", lw=0.6)
        if math.isfinite(m.gm):
            ax.vlines(m.w_gm, -m.gm_db, 0, color="tab:blue", lw=2)
            ax.annotate(f"GM {m.gm_db:.1f} dB @ {m.w_gm:.2f} rad/s", (m.w_gm, -m.gm_db / 2), fontsize=8)
        ax.set_ylabel("|L| [dB]")
        ax.set_title(name, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax = axs[1, c]
        ax.semilogx(w, ph)
        ax.axhline(-180, color="k", lw=0.6)
        if math.isfinite(m.pm_deg):
            ax.vlines(m.w_pm, -180, -180 + m.pm_deg, color="tab:red", lw=2)
            ax.annotate(f"PM {m.pm_deg:.1f}° @ {m.w_pm:.2f} rad/s\ndelay margin {m.delay_margin_samples:.1f} samples",
                        (m.w_pm, -180 + m.pm_deg / 2), fontsize=8)
        ax.axvline(math.pi / L.dt, color="gray", ls=":", lw=0.8)
        ax.set_xlabel("ω [rad/s] (Nyquist frequency dotted)")
        ax.set_ylabel("arg L [°]")
        ax.grid(True, which="both", alpha=0.3)
    return _save(fig, out / "bode.png")


def nyquist(a: Analysis, out: Path) -> Path:
    """Nyquist plots of the worst SISO loops near -1, with the 1/Ms circle."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    for ax, (name, L, m) in zip(axs, _worst_loops(a)):
        w = frequency_grid(L.dt, 4000)
        H = freqresp(L, w)[:, 0, 0]
        ax.plot(H.real, H.imag, "tab:blue", lw=1.2, label="L(e^{jωdt}), ω > 0")
        ax.plot(H.real, -H.imag, "tab:blue", lw=0.8, ls="--", label="ω < 0")
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k", lw=0.5)
        ax.plot(-1 + m.sm * np.cos(th), m.sm * np.sin(th), "tab:red", lw=0.8, label=f"1/Ms = {m.sm:.2f}")
        ax.plot([-1], [0], "r+", markersize=12)
        if math.isfinite(m.gm):
            ax.plot([-1 / m.gm], [0], "o", color="tab:green", label=f"phase crossover, GM {m.gm:.1f}")
        ax.set_xlim(-2.5, 1.0)
        ax.set_ylim(-2.0, 2.0)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
    return _save(fig, out / "nyquist.png")


def root_locus(a: Analysis, out: Path) -> Path:
    """Closed-loop poles of the exact loop against the gain multiplier k (K_P or K_Pz)."""
    plt = _plt()
    P, pd, ns = a.model.plant, a.model.pd, a.model.ns
    fig, axs = plt.subplots(1, 2, figsize=(11, 5.3))
    for ax, (name, mk) in zip(axs, (("PD stop: K_P × k", lambda k: closed_loop_matrix(P, pd.scaled(k), ns)),
                                    ("null space: K_Pz × k", lambda k: closed_loop_matrix(P, pd, ns.scaled(k))))):
        kc = critical_gain(lambda k: mk(k).max_pole_abs)
        ks = np.logspace(-1, math.log10(1.3 * kc if math.isfinite(kc) else 100.0), 160)
        pts = np.array([mk(k).poles for k in ks])
        sc = ax.scatter(pts.real.ravel(), pts.imag.ravel(), c=np.repeat(np.log10(ks), pts.shape[1]), s=2,
                        cmap="viridis")
        p1 = mk(1.0).poles
        ax.plot(p1.real, p1.imag, "kx", markersize=6, label="k = 1 (the gains analysed)")
        if math.isfinite(kc):
            pc = mk(kc).poles
            ax.plot(pc.real, pc.imag, "r+", markersize=8, label=f"k = {kc:.3g} (stability limit)")
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k", lw=0.6)
        ax.set_aspect("equal")
        ax.set_xlim(0.3, 1.1)
        ax.set_ylim(-0.45, 0.45)
        ax.grid(True, alpha=0.3)
        ax.set_title(name + " (colour: log10 k)", fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
        fig.colorbar(sc, ax=ax, shrink=0.7)
    return _save(fig, out / "root_locus.png")


def maps(a: Analysis, out: Path) -> Path:
    """The stability maps."""
    plt = _plt()
    n = len(a.maps)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.8 * rows), squeeze=False)
    for k, m in enumerate(a.maps):
        plot_map(m, axs[k // cols, k % cols])
    for k in range(n, rows * cols):
        axs[k // cols, k % cols].axis("off")
    return _save(fig, out / "maps.png", dpi=100)


def steps(a: Analysis, out: Path) -> Path:
    """Predicted against co-simulated small-step responses."""
    plt = _plt()
    if not a.steps:  # no loop was validated (unstable, or no finite critical gain): say why
        fig, ax = plt.subplots(1, 1, figsize=(7, 3))
        why = [f"{name}: {a.data.get(key, {}).get('validation', {}).get('skipped', 'not validated')}"
               for name, key in (("PD stop", "pd_stop"), ("null space", "nullspace"))]
        ax.text(0.5, 0.5, "no step response co-simulated\n" + "\n".join(why), ha="center", va="center",
                fontsize=9, transform=ax.transAxes)
        ax.set_axis_off()
        return _save(fig, out / "steps.png")
    fig, axs = plt.subplots(1, len(a.steps), figsize=(5.5 * len(a.steps), 4))
    for ax, s in zip(np.atleast_1d(axs), a.steps):
        ax.plot(s.t, s.simulated, "tab:blue", lw=2.5, alpha=0.6, label="co-simulated (FMU)")
        ax.plot(s.t, s.predicted, "k--", lw=1, label="predicted (linear analysis)")
        ax.axhspan(0.98, 1.02, color="gray", alpha=0.15)
        ax.set_title(f"{s.what}: overshoot {s.predicted_metrics.overshoot:.2%} / {s.simulated_metrics.overshoot:.2%}, "
                     f"settling {s.predicted_metrics.settling_s:.2f} / {s.simulated_metrics.settling_s:.2f} s", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("normalised response")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, out / "steps.png")


def tau(a: Analysis, out: Path) -> Path:
    """Margins against the common time-constant scale."""
    plt = _plt()
    sw = a.sweep
    s = np.array(sw["scale"])
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    for key, lab, req, ax in (("gm_db", "GM [dB]", REQUIRED["gm_db"], axs[0]), ("pm_deg", "PM [°]", REQUIRED["pm_deg"], axs[1]),
                              ("delay_margin_samples", "delay margin [samples]", REQUIRED["delay_samples"], axs[2])):
        for loop, col in (("pd", "tab:blue"), ("nullspace", "tab:orange")):
            y = np.array([r[key] for r in sw[loop]], float)
            ax.plot(s, y, "o-", color=col, label="PD stop" if loop == "pd" else "null space")
        ax.axhline(req, color="r", ls="--", lw=0.8, label="requirement")
        ax.axvline(1.0, color="k", ls=":", lw=0.8)
        if math.isfinite(sw["max_common_scale"]):
            ax.axvline(sw["max_common_scale"], color="r", ls=":", lw=0.8)
        ax.set_xscale("log")
        if key == "delay_margin_samples":
            ax.set_yscale("log")
        ax.set_xlabel("all tau × s")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, out / "tau_sweep.png")


def make_all(a: Analysis, out: Path) -> list[Path]:
    """All figures of the report."""
    out = Path(out)
    return [bode(a, out), nyquist(a, out), root_locus(a, out), maps(a, out), steps(a, out), tau(a, out)]

"""Design criteria for the PD-stop and null-space gains (the paper gives none), and a search.

The design requirement (docs/gains.md) is GM >= 6 dB, PM >= 45 deg and a delay margin >= 2 samples.
The gains are chosen to satisfy more, so that the requirement survives slower actuators
than modelled:

PD stop (worst task axis):
    * GM >= 12 dB, PM >= 60 deg, delay margin >= 10 samples;
    * the requirement still met with every time constant multiplied by 4;
    * small-step overshoot <= 1.5 % (inside the 2 % settling band, so that the settling
      time does not jump between peaks);
    * approach at ``r_gl`` with speed ``v_d``: peak commanded tip speed <= 0.6 x the base's
      rate limit (the base carries the horizontal task motion).
Null space (worst null direction), lambda = 1 (lambda < 1 makes ``z`` leak by
``1 - lambda`` per step, see :mod:`.loops`):
    * the same margin, time-constant and overshoot criteria;
    * settling time >= 2.5 x the PD stop's (time-scale separation: null-space motion
      through unequal lags disturbs the tip less and does not fight the task loop).

:func:`check` evaluates given gains against every criterion; :func:`fastest_pd` searches a
grid for the PD gains with the shortest settling time that meet them (for information:
how much faster the stop could be within the same criteria).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from .loops import DiscretePlant, NullGains, PDGains, closed_loop_matrix, null_loop_direction, pd_loop_axis
from .margins import frequency_grid, siso_margins
from .validation import StepMetrics

__all__ = ["Criteria", "Figures", "check", "fastest_pd", "pd_performance", "null_performance"]


@dataclass(frozen=True)
class Criteria:
    """Design criteria (see the module docstring)."""

    gm_db: float = 12.0
    pm_deg: float = 60.0
    delay_samples: float = 10.0
    tau_factor: float = 4.0
    max_overshoot: float = 0.015
    speed_fraction_of_base_rate: float = 0.6
    separation: float = 2.5


@dataclass
class Figures:
    """Worst-loop margins (nominal and with slow actuators) and small-step performance."""

    gains: tuple[float, ...]
    gm_db: float
    pm_deg: float
    delay_samples: float
    stable: bool
    gm_db_slow: float
    pm_deg_slow: float
    delay_samples_slow: float
    stable_slow: bool
    overshoot: float
    settling_s: float
    peak_speed: float = math.nan

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def _worst(loops, w) -> tuple[float, float, float, bool]:
    gm = pm = dm = math.inf
    st = True
    for L in loops:
        m = siso_margins(L, w, disk=False)
        gm, pm, dm, st = min(gm, m.gm_db), min(pm, m.pm_deg), min(dm, m.delay_margin_samples), st and m.stable
    return gm, pm, dm, st


def pd_performance(plant: DiscretePlant, g: PDGains, ns: NullGains, r_gl: float, v_d: float,
                   duration: float = 10.0) -> tuple[StepMetrics, float]:
    """Worst-axis small-step metrics and the peak commanded speed of the approach at ``r_gl``.

    The approach starts with the tip ``r_gl`` short of the goal along x, the actuators at
    rest and the commanded tip velocity ``v_d`` towards the goal (the hand-over from the
    speed controller), simulated with the exact linear closed loop.
    """
    cl = closed_loop_matrix(plant, g, ns)
    n = int(round(duration / plant.dt))
    t = np.arange(n + 1) * plant.dt
    worst = StepMetrics(0.0, 0.0)
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        y = cl.simulate(np.concatenate([e, np.zeros(6)]), n)[:, i]
        m = StepMetrics.of(t, y)
        worst = StepMetrics(max(worst.overshoot, m.overshoot), max(worst.settling_s, m.settling_s))
    xi = np.zeros(cl.Phi.shape[0])
    dq = plant.J_pinv @ np.array([-r_gl, 0.0, 0.0])
    xi[:6], xi[6:12], xi[12] = dq, dq, v_d
    vmax = 0.0
    for _ in range(n):
        xi = cl.Phi @ xi
        vmax = max(vmax, float(np.linalg.norm(xi[12:15])))
    return worst, vmax


def null_performance(plant: DiscretePlant, pd: PDGains, g: NullGains, duration: float = 30.0) -> StepMetrics:
    """Worst-direction metrics of a small null-space target step (exact linear closed loop)."""
    cl = closed_loop_matrix(plant, pd, g)
    W, W_L = plant.null_basis()
    n = int(round(duration / plant.dt))
    t = np.arange(n + 1) * plant.dt
    worst = StepMetrics(0.0, 0.0)
    for i in range(3):
        y = cl.simulate(np.concatenate([np.zeros(3), W[:, i]]), n)[:, 3:] @ W_L[i]
        m = StepMetrics.of(t, y)
        worst = StepMetrics(max(worst.overshoot, m.overshoot), max(worst.settling_s, m.settling_s))
    return worst


def _pd_figures(plant, slow, g, ns, r_gl, v_d, w) -> Figures:
    gm, pm, dm, st = _worst((pd_loop_axis(plant, g, i) for i in range(3)), w)
    gs, ps, ds, sts = _worst((pd_loop_axis(slow, g, i) for i in range(3)), w)
    m, vmax = pd_performance(plant, g, ns, r_gl, v_d)
    return Figures((g.K_P, g.K_D), gm, pm, dm, st, gs, ps, ds, sts, m.overshoot, m.settling_s, vmax)


def _pd_passes(f: Figures, crit: Criteria, base_rate: float) -> dict:
    return {
        "margins": bool(f.stable and f.gm_db >= crit.gm_db and f.pm_deg >= crit.pm_deg
                        and f.delay_samples >= crit.delay_samples),
        "requirement_with_slow_actuators": bool(f.stable_slow and f.gm_db_slow >= 6.0 and f.pm_deg_slow >= 45.0
                                                and f.delay_samples_slow >= 2.0),
        "overshoot": bool(f.overshoot <= crit.max_overshoot),
        "approach_speed": bool(f.peak_speed <= crit.speed_fraction_of_base_rate * base_rate),
    }


def check(plant: DiscretePlant, pd: PDGains, ns: NullGains, r_gl: float, v_d: float, base_rate: float,
          crit: Criteria = Criteria()) -> dict:
    """Every criterion for the given gains: figures and pass/fail per criterion."""
    w = frequency_grid(plant.dt, 800)
    slow = plant.with_tau(plant.tau * crit.tau_factor)
    fp = _pd_figures(plant, slow, pd, ns, r_gl, v_d, w)
    gm, pm, dm, st = _worst((null_loop_direction(plant, ns, i) for i in range(3)), w)
    gs, ps, ds, sts = _worst((null_loop_direction(slow, ns, i) for i in range(3)), w)
    m = null_performance(plant, pd, ns)
    fn = Figures((ns.K_Pz, ns.K_Dz, ns.lam), gm, pm, dm, st, gs, ps, ds, sts, m.overshoot, m.settling_s)
    pn = {
        "margins": bool(st and gm >= crit.gm_db and pm >= crit.pm_deg and dm >= crit.delay_samples),
        "requirement_with_slow_actuators": bool(sts and gs >= 6.0 and ps >= 45.0 and ds >= 2.0),
        "overshoot": bool(m.overshoot <= crit.max_overshoot),
        "separation": bool(m.settling_s >= crit.separation * fp.settling_s),
        "lambda_is_1": bool(ns.lam == 1.0),
    }
    pp = _pd_passes(fp, crit, base_rate)
    return {"criteria": asdict(crit), "base_rate_limit": base_rate,
            "pd": {"figures": fp.as_dict(), "passes": pp, "all": all(pp.values())},
            "nullspace": {"figures": fn.as_dict(), "passes": pn, "all": all(pn.values())}}


def fastest_pd(plant: DiscretePlant, K_P: Sequence[float], K_D: Sequence[float], ns: NullGains, r_gl: float,
               v_d: float, base_rate: float, crit: Criteria = Criteria()) -> tuple[Figures | None, int]:
    """The grid's PD gains with the shortest settling time meeting all PD criteria, and how many do."""
    w = frequency_grid(plant.dt, 600)
    slow = plant.with_tau(plant.tau * crit.tau_factor)
    ok: list[Figures] = []
    for kp in K_P:
        for kd in K_D:
            g = PDGains(float(kp), float(kd))
            gm, pm, dm, st = _worst((pd_loop_axis(plant, g, i) for i in range(3)), w)
            if not (st and gm >= crit.gm_db and pm >= crit.pm_deg and dm >= crit.delay_samples):
                continue
            f = _pd_figures(plant, slow, g, ns, r_gl, v_d, w)
            if all(_pd_passes(f, crit, base_rate).values()):
                ok.append(f)
    best = min(ok, key=lambda f: (round(f.settling_s, 6), -f.gm_db)) if ok else None
    return best, len(ok)

"""What the pneumatic supply changes against the arm's own pressure lag (docs/supply.md).

``python -m softarm_fmu.studies.supply --out docs/supply.md`` fills two tables:

* **step responses** of the pressure channel alone: the plant FMU's own first-order lag with
  its rate limit (``tau[6]`` = 0.1 s, ``rate_max[6]`` = 1e5 Pa/s) against SoftArmSupply (its
  defaults), for set-point steps held from t = 0: 10-90 % rise time, 2 % settling time,
  overshoot, and the time the channel was rate- / flow-limited;
* **fig7 closed loop** (MFI, FMI 2.0, Gauss-Seidel) with the arm's own lag, an ideal pressure
  channel (``tau[6] = 0``) and the supply (defaults and variants): time to each goal, the
  pressure tracking error ``p - u`` (``u`` the controller's set-point ``q_cmd[6]``, ``p`` the
  arm's pressure ``q[6]``: RMS, largest), the tracking lag (the delay ``D``, a multiple of
  the step, that minimises the RMS of ``p(t) - u(t - D)``, up to 1 s), the overshoot (the
  largest distance by which ``p`` ends a step beyond that step's set-point while still moving
  away from it; a first-order lag never does), and the time
  the channel was limited: for the arm's lag the exact time its rate limit was active plus
  the time its set-point was clamped, for the supply ``t_flow_limited`` and ``t_supply_limited``.

``tests/test_supply_report.py`` fails when the committed tables are not what this gives.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["COMMAND", "step_rows", "loop_rows", "tables", "update", "VARIANTS"]

COMMAND = "python -m softarm_fmu.studies.supply --out docs/supply.md"
BEGIN, END = "<!-- supply:begin -->", "<!-- supply:end -->"
#: Step responses: (start, set-point) [Pa].
STEPS: tuple[tuple[float, float], ...] = ((1.2e5, 1.3e5), (1.2e5, 2.0e5), (2.0e5, 1.2e5))
STEP_DT = 1e-3
STEP_T = 2.0
#: Largest tracking lag searched [s].
LAG_MAX_S = 1.0
#: fig7 variants of the supply: label -> SoftArmSupply parameters.
VARIANTS: dict[str, dict[str, float]] = {
    "supply, defaults": {},
    "supply, slow regulator (tau_reg = 0.3 s)": {"tau_reg": 0.3},
    "supply, small orifice (G = 2e-9 kg/(s Pa))": {"G": 2.0e-9},
    "supply, small valve (m_dot_max = 1e-5 kg/s)": {"m_dot_max": 1.0e-5},
    "supply, very small valve (m_dot_max = 3e-6 kg/s)": {"m_dot_max": 3.0e-6},
    "supply, low supply pressure (p_supply = 1.6e5 Pa)": {"p_supply": 1.6e5},
}


# --------------------------------------------------------------------------- metrics
def _step_metrics(t: np.ndarray, p: np.ndarray, p0: float, u: float) -> dict[str, float]:
    y = (p - p0) / (u - p0)
    i10 = int(np.argmax(y >= 0.1))
    i90 = int(np.argmax(y >= 0.9))
    out = np.abs(y - 1.0) > 0.02
    settle = float(t[np.nonzero(out)[0][-1] + 1]) if out.any() and out[-1] == 0 else (
        float("nan") if out.any() else 0.0)
    return {"rise": float(t[i90] - t[i10]) if y[-1] >= 0.9 else float("nan"), "settle": settle,
            "overshoot": float(max(0.0, np.max(y) - 1.0) * 100.0)}


def _own_lag_limited(q: np.ndarray, u: np.ndarray, dt: float, tau: float, rate: float,
                     lo: float, hi: float) -> tuple[float, float]:
    """Exact time the plant's rate limit was active and time its set-point was clamped.

    Per step (set-point held): with e0 = clamp(u) - q, the ramp at the rate limit lasts
    t1 = (|e0| - R tau) / R when |e0| > R tau (docs/model.md, Lag and rate limit).
    """
    uc = np.clip(u, lo, hi)
    e0 = np.abs(uc - q)
    t1 = np.where(e0 > rate * tau, (e0 - rate * tau) / rate, 0.0) if rate > 0 and tau > 0 else np.zeros_like(e0)
    return float(np.minimum(t1, dt).sum()), float(dt * np.count_nonzero((u < lo) | (u > hi)))


def step_rows() -> list[dict[str, Any]]:
    """Step responses of the arm's own pressure lag and of the supply."""
    from ..fmu.build import build_fmu
    from ..fmu.supply_build import build_supply_fmu
    from ..fmi import load_fmu
    from ..sim.supply import run_supply

    n = int(round(STEP_T / STEP_DT))
    plant = load_fmu(build_fmu(2))
    supply = build_supply_fmu(2)
    tau, rate = float(plant.variable("tau").start[5]), float(plant.variable("rate_max").start[5])
    rows = []
    for p0, u in STEPS:
        # the arm's own lag: the plant FMU with only its pressure set-point changed
        inst = plant.instantiate("step")
        try:
            q0 = np.array(plant.variable("q").start, dtype=float)
            q0[5] = p0
            inst.set_float64("q", q0)
            inst.set_float64("q_cmd", q0)
            inst.enter_initialization(0.0)
            inst.exit_initialization()
            qc = q0.copy()
            qc[5] = u
            p = np.empty(n + 1)
            p[0] = p0
            for k in range(n):
                inst.set_float64("q_cmd", qc)
                inst.do_step(k * STEP_DT, STEP_DT)
                p[k + 1] = float(inst.get_float64("q").reshape(-1)[5])
        finally:
            inst.free()
        t = np.arange(n + 1) * STEP_DT
        e0 = abs(u - p0)
        lim = max(0.0, (e0 - rate * tau) / rate)  # closed form: the ramp of the rate limit
        rows.append({"case": f"{p0 / 1e5:g} → {u / 1e5:g} bar", "model": "arm's own lag (tau 0.1 s, 1e5 Pa/s)",
                     **_step_metrics(t, p, p0, u), "limited": lim})
        s = run_supply(supply, u, STEP_DT, n, {"p_start": p0})
        rows.append({"case": f"{p0 / 1e5:g} → {u / 1e5:g} bar", "model": "supply (defaults)",
                     **_step_metrics(s["t"], s["p"], p0, u), "limited": float(s["t_flow_limited"][-1])})
    return rows


def _tracking(t: np.ndarray, p: np.ndarray, u: np.ndarray, dt: float) -> dict[str, float]:
    """p(t_k) against the set-point u_k held over [t_k, t_k+1]: error, lag, overshoot."""
    n = min(len(p), len(u)) - 1
    p1, u0 = p[1:n + 1], u[:n]  # the state at the end of each step against that step's set-point
    err = p1 - u0
    best, lag = np.inf, 0
    for d in range(0, min(int(round(LAG_MAX_S / dt)), n - 1) + 1):
        r = float(np.sqrt(np.mean((p1[d:] - u0[:n - d]) ** 2)))
        if r < best - 1e-12:
            best, lag = r, d
    # overshoot: p ends a step beyond that step's set-point while still moving away from it
    move = np.sign(p1 - p[:n])
    over = float(max(0.0, np.max(err * move))) if n else 0.0
    return {"rms": float(np.sqrt(np.mean(err ** 2))), "max": float(np.max(np.abs(err))), "lag": lag * dt,
            "overshoot": float(over)}


def loop_rows(scenario: str = "fig7") -> list[dict[str, Any]]:
    """fig7 (MFI, FMI 2.0) with the arm's own lag, an ideal pressure channel and the supply variants."""
    from ..sim.run import execute
    from ..sim.supply import supply_loop
    from ..sim.system import simulate_system

    rows = []
    for label, params in (("arm's own lag (tau[6] = 0.1 s, 1e5 Pa/s)", None),
                          ("ideal pressure channel (tau[6] = 0)", ["plant.tau[6]=0"])):
        o = execute(scenario, "mfi", fmi=2, params=params)
        r = o.result
        ch = r.rec.channels
        dt = r.dt
        q, u = ch["q"][:, 5], ch["q_cmd"][:, 5]
        plant = r.plant
        tau = 0.1 if params is None else 0.0
        lim, clamp = _own_lag_limited(q[:-1], u[:-1], dt, tau, 1e5, float(plant.q_min[5]), float(plant.q_max[5]))
        rows.append({"config": label, "goals": r.goals_reached_at, "done": r.done,
                     **_tracking(r.rec.t, q, u, dt), "limited": lim, "clamped": clamp})
    for label, sp in VARIANTS.items():
        s, _, g = supply_loop(scenario, "mfi", 2, supply_params=sp)
        r = simulate_system(s)
        ch = r.rec.channels
        dt = float(g.dt)
        rows.append({"config": label, "goals": r.goals_reached_at, "done": r.done,
                     **_tracking(r.rec.t, ch["q"][:, 5], ch["nav_q_cmd"][:, 5], dt),
                     "limited": float(ch["supply_t_flow_limited"][-1]),
                     "clamped": float(ch["supply_t_supply_limited"][-1])})
    return rows


# --------------------------------------------------------------------------- tables
def _ms(x: float) -> str:
    return "—" if not np.isfinite(x) else f"{x * 1e3:.0f}"


def tables() -> str:
    """Both markdown tables."""
    lines = ["**Step responses** of the pressure channel (set-point held from t = 0; 1 ms steps, exact "
             "for both models).", "",
             "| step | model | rise 10–90 % [ms] | settling 2 % [ms] | overshoot [%] | rate / flow limited [ms] |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in step_rows():
        lines.append(f"| {r['case']} | {r['model']} | {_ms(r['rise'])} | {_ms(r['settle'])} | "
                     f"{r['overshoot']:.2f} | {_ms(r['limited'])} |")
    lines += ["", "**fig7 closed loop** (MFI, FMI 2.0, Gauss-Seidel, dt = 0.02 s; `u` = the controller's "
              "pressure set-point, `p` = the arm's pressure).", "",
              "| configuration | time to goals 1–4 [s] | all reached | RMS \\|p − u\\| [Pa] | max \\|p − u\\| [Pa] "
              "| lag [ms] | overshoot [Pa] | rate / flow limited [s] | set-point clamped [s] |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in loop_rows():
        g = ", ".join("—" if x is None else f"{x:.2f}" for x in (r["goals"] or []))
        lag = f"{r['lag'] * 1e3:.0f}" if r["lag"] < LAG_MAX_S - 1e-9 else f"≥ {LAG_MAX_S * 1e3:.0f}"
        lines.append(f"| {r['config']} | {g} | {'yes' if r['done'] else 'no'} | {r['rms']:.0f} | {r['max']:.0f} | "
                     f"{lag} | {r['overshoot']:.0f} | {r['limited']:.2f} | {r['clamped']:.2f} |")
    return "\n".join(lines) + "\n"


def update(path: Path) -> None:
    from ..outdir import replace_section

    replace_section(path, BEGIN, END, tables())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/supply.md")
    update(Path(ap.parse_args(argv).out))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

"""The analysis report: every number computed here from the FMU and the controller code.

JSON has no infinity: an infinite value (a gain margin without phase crossover, a time
constant scale without limit) is written as 1e308; NaN (undefined) as null.

:func:`run_analysis` does the whole analysis and returns the ``report.json`` dict;
:func:`write_report` writes ``report.json``, ``report.md`` and the figures.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from ..errors import SoftArmError
from ..fmi import FMUFile, load_fmu
from ..controller.gains import Gains
from . import design as design_mod
from .loops import (DiscretePlant, NullGains, PDGains, closed_loop_matrix, combined_loop, controller_delay_samples,
                    null_controller, null_loop, null_loop_direction, pd_controller, pd_loop, pd_loop_axis,
                    plant_delay_samples)
from .maps import REQUIRED, GainMap, null_map, pd_map
from .margins import Margins, critical_gain, frequency_grid, mimo_margins, siso_margins
from .operating import LoopModel, loop_model, operating_point_at, rest_configuration
from .validation import validate

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ..controller.core import PlantInfo

__all__ = ["run_analysis", "write_report", "measure_delays", "tau_sweep", "configuration_sweep", "Analysis"]

#: Goal of the target-law study (x and y of the fig5 scenario's goal; lower, z = 0.10 m instead of the start tip height).
TARGET_LAW_GOAL = (0.19, 0.0, 0.10)


@dataclass
class Analysis:
    """Results kept in memory for the figures (the JSON dict is ``data``)."""

    data: dict
    model: LoopModel
    maps: list[GainMap] = field(default_factory=list)
    steps: list = field(default_factory=list)
    sweep: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- helpers


def _f(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else (None if math.isnan(x) else (1e308 if x > 0 else -1e308))


def _shown_path(path: str | Path) -> str:
    """``path`` relative to the working directory when it lies inside it (a report written in a
    checkout names the checkout's FMU, not the machine's folders), else as given."""
    p = Path(path)
    try:
        return p.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(p)


def _clean(obj: Any) -> Any:
    """JSON-safe: numpy to Python, inf to 1e308 (JSON has no inf), NaN to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _f(obj)
    return obj


def _loop_summary(worst: Margins, mimo, delay_samples: int, loop_delay: int, gains: dict, dt: float,
                  tau: np.ndarray) -> dict:
    d = {
        "gains": gains, "dt": dt, "tau": [float(t) for t in tau],
        "delay_samples": delay_samples, "loop_delay_samples": loop_delay,
        "gm": worst.gm, "gm_db": worst.gm_db, "w_gm": worst.w_gm, "gm_lower": worst.gm_lower,
        "pm_deg": worst.pm_deg, "w_pm": worst.w_pm,
        "delay_margin_s": worst.delay_margin_s, "delay_margin_samples": worst.delay_margin_samples,
        "sm": worst.sm, "w_sm": worst.w_sm,
        "disk_margin": mimo.disk_margin, "disk_gm_db": mimo.disk_gm_db, "disk_pm_deg": mimo.disk_pm_deg,
        "disk_margin_siso": worst.disk_margin,
        "mimo_sm": mimo.sm, "mimo_critical_gain": mimo.critical_gain,
        "max_pole_abs": mimo.max_pole_abs, "stable": bool(mimo.stable),
    }
    d["meets_requirement"] = bool(d["stable"] and d["gm_db"] >= REQUIRED["gm_db"] and d["pm_deg"] >= REQUIRED["pm_deg"]
                                  and d["delay_margin_samples"] >= REQUIRED["delay_samples"])
    return d


def _worst_channel(ms: Sequence[Margins]) -> Margins:
    """The channel with the smallest delay margin; its gm/pm replaced by the minima."""
    w = min(ms, key=lambda m: m.delay_margin_samples)
    g = min(ms, key=lambda m: m.gm)
    p = min(ms, key=lambda m: m.pm_deg)
    s = min(ms, key=lambda m: m.sm)
    out = Margins(**{**asdict(w), "poles": w.poles})
    out.gm, out.gm_db, out.w_gm, out.gm_lower = g.gm, g.gm_db, g.w_gm, max(m.gm_lower for m in ms)
    out.pm_deg, out.w_pm = p.pm_deg, p.w_pm
    out.sm, out.w_sm = s.sm, s.w_sm
    out.disk_margin = min(m.disk_margin for m in ms)
    out.stable = all(m.stable for m in ms)
    out.max_pole_abs = max(m.max_pole_abs for m in ms)
    return out


def loop_margins(plant: DiscretePlant, pd: PDGains, ns: NullGains, T: np.ndarray | None = None,
                 n_freq: int = 3000) -> dict:
    """Margins of both loops: SISO per axis / direction, MIMO, and the worst channel."""
    w = frequency_grid(plant.dt, n_freq)
    axes = [siso_margins(pd_loop_axis(plant, pd, i), w) for i in range(3)]
    dirs = [siso_margins(null_loop_direction(plant, ns, i, T), w) for i in range(3)]
    mpd = mimo_margins(pd_loop(plant, pd), w)
    mns = mimo_margins(null_loop(plant, ns, T), w)
    return {"axes": axes, "dirs": dirs, "pd_mimo": mpd, "ns_mimo": mns,
            "pd_worst": _worst_channel(mpd.channels), "ns_worst": _worst_channel(mns.channels)}


def _worst_quick(plant: DiscretePlant, pd: PDGains, ns: NullGains, T: np.ndarray | None = None) -> dict:
    w = frequency_grid(plant.dt, 800)
    out = {}
    for name, loops in (("pd", [pd_loop_axis(plant, pd, i) for i in range(3)]),
                        ("nullspace", [null_loop_direction(plant, ns, i, T) for i in range(3)])):
        ms = [siso_margins(L, w, disk=False) for L in loops]
        out[name] = {"gm_db": min(m.gm_db for m in ms), "pm_deg": min(m.pm_deg for m in ms),
                     "delay_margin_samples": min(m.delay_margin_samples for m in ms),
                     "stable": all(m.stable for m in ms)}
        out[name]["meets_requirement"] = bool(
            out[name]["stable"] and out[name]["gm_db"] >= REQUIRED["gm_db"]
            and out[name]["pm_deg"] >= REQUIRED["pm_deg"]
            and out[name]["delay_margin_samples"] >= REQUIRED["delay_samples"])
    cl = closed_loop_matrix(plant, pd, ns, T)
    out["combined_max_pole_abs"] = cl.max_pole_abs
    out["combined_stable"] = bool(cl.max_pole_abs < 1.0 - 1e-9)
    return out


# --------------------------------------------------------------------------- delays


def measure_delays(fmu: FMUFile, model: LoopModel) -> dict:
    """Measure the exchange order's delays in co-simulation and on the project's controller.

    * plant: a one-step impulse in ``q_cmd[j]`` sent at step ``k0`` (held over
      ``[t_k0, t_k0+1]``); the first sample of ``x_tip`` (or ``q``) that changes.
    * controller: two copies of :class:`softarm_fmu.controller.core.Controller` fed the same
      measurements except a perturbation of ``x_tip`` (PD path) or ``q`` (null path) at step
      ``k0``; the first step whose returned ``q_cmd`` differs.
    """
    from ..controller.core import Controller
    from ..sim.cosim import ControllerBase, simulate
    from ..world.scenario import Goal
    from ..controller.sensor import Sensor
    from .operating import plant_info

    q0 = model.op.q
    k0 = 3
    plant_lag = []
    for j in range(6):
        amp = 1e-3 * model.plant.scale[j]

        class Impulse(ControllerBase):
            def reset(self, q, x):
                self.k = 0

            def step(self, q, x, J, kappa):
                u = q0.copy()
                if self.k == k0:
                    u[j] += amp
                self.k += 1
                return u

        res = simulate(fmu, q0, 8 * model.plant.dt, model.plant.dt, lambda v: Impulse(), model.plant_params,
                       stop_when_done=False)
        dx = np.linalg.norm(res.rec.x_tip - res.rec.x_tip[0], axis=1)
        dq = np.abs(res.rec.q[:, j] - q0[j])
        first_x = int(np.argmax(dx > 0)) if np.any(dx > 0) else -1
        first_q = int(np.argmax(dq > 0)) if np.any(dq > 0) else -1
        plant_lag.append({"actuator": j, "x_tip_delay_samples": first_x - k0 if first_x >= 0 else None,
                          "q_delay_samples": first_q - k0 if first_q >= 0 else None})

    values = _plant_values(fmu, model)
    info = plant_info(values)
    g = model.gains
    goal = model.op.x_tip + np.array([2e-3, -1e-3, 1e-3])
    J = model.plant.J
    ctrl = {}
    for path in ("x_tip", "q"):
        a = Controller(g, info, [Goal(goal)], Sensor([], g.r_l))
        b = Controller(g, info, [Goal(goal)], Sensor([], g.r_l))
        a.reset(q0, model.op.x_tip)
        b.reset(q0, model.op.x_tip)
        first = None
        for k in range(6):
            qa = q0 + 1e-4 * np.sin(np.arange(6) + k) * model.plant.scale
            xa = model.op.x_tip + 1e-4 * np.cos(np.arange(3) + k)
            qb, xb = qa.copy(), xa.copy()
            if k == k0:
                if path == "x_tip":
                    xb = xb + 1e-5
                else:
                    qb = qb + 1e-5 * model.plant.scale
            ua = a.step(qa, xa, J, model.op.kappa)
            ub = b.step(qb, xb, J, model.op.kappa)
            if first is None and np.any(ua != ub):
                first = k
        ctrl[path] = None if first is None else first - k0
    return {
        "plant": plant_lag,
        "plant_delay_samples": max(p["x_tip_delay_samples"] for p in plant_lag),
        "controller_x_tip_to_q_cmd_samples": ctrl["x_tip"],
        "controller_q_to_q_cmd_samples": ctrl["q"],
        "analysis": {
            "plant_delay_samples": plant_delay_samples(model.plant),
            "pd_controller_delay_samples": controller_delay_samples(pd_controller(model.pd, model.plant.dt)),
            "null_controller_delay_samples": controller_delay_samples(null_controller(model.ns, model.plant.dt)),
        },
    }


def _plant_values(fmu: FMUFile, model: LoopModel) -> PlantInfo:
    """The plant values the master would read: start values with the model's parameter overrides."""
    from ..controller.core import PlantInfo

    res = fmu.resolve_parameters(model.plant_params)

    def value(name: str) -> np.ndarray:
        return np.asarray(res[name] if name in res else fmu.variable(name).start, float)

    return PlantInfo(r=float(value("r")[0]), E=float(value("E")[0]), p0=float(value("p0")[0]),
                       l0=float(value("l0")[0]), q_min=value("q_min"), q_max=value("q_max"))


# --------------------------------------------------------------------------- sweeps


def tau_sweep(model: LoopModel, scales: Sequence[float]) -> dict:
    """Worst margins of both loops with every time constant multiplied by ``s``."""
    out = {"scale": [float(s) for s in scales], "pd": [], "nullspace": []}
    for s in scales:
        P = model.plant.with_tau(model.plant.tau * s)
        w = _worst_quick(P, model.pd, model.ns)
        out["pd"].append(w["pd"])
        out["nullspace"].append(w["nullspace"])
    return out


def _ok_at(model: LoopModel, tau: np.ndarray) -> bool:
    w = _worst_quick(model.plant.with_tau(tau), model.pd, model.ns)
    return bool(w["pd"]["meets_requirement"] and w["nullspace"]["meets_requirement"])


def _bisect_up(ok, lo: float, hi: float, rtol: float) -> float:
    """Largest x in [lo, hi] with ok(x), assuming ok(lo) and monotone; inf if ok(hi)."""
    if ok(hi):
        return math.inf
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def tau_tolerance(model: LoopModel, rtol: float = 0.01, s_max: float = 100.0) -> dict:
    """Largest common scale of all tau, and the largest tau of each actuator alone, that keep
    the requirement for both loops."""
    tau0 = model.plant.tau
    s = _bisect_up(lambda x: _ok_at(model, tau0 * x), 1.0, s_max, rtol) if _ok_at(model, tau0) else 0.0
    per = []
    for j in range(6):
        def ok(x: float, j: int = j) -> bool:
            t = tau0.copy()
            t[j] = x
            return _ok_at(model, t)
        per.append(_bisect_up(ok, max(tau0[j], 1e-3), s_max * max(tau0[j], 1e-3), rtol) if ok(tau0[j]) else 0.0)
    at = [float(t * s) if t > 0 else 0.0 for t in tau0]
    return {"max_common_scale": s, "tau_at_max_common_scale": at,
            "max_tau_each_alone_s": per}


def _random_configs(n: int, q_min: np.ndarray, q_max: np.ndarray, seed: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = q_min + 0.05 * (q_max - q_min)
    hi = q_max - 0.05 * (q_max - q_min)
    return [lo + rng.random(6) * (hi - lo) for _ in range(n)]


def configuration_sweep(fmu: FMUFile, model: LoopModel, configs: Sequence[tuple[str, np.ndarray]]) -> list[dict]:
    """Worst margins of both loops (constant targets) at other configurations."""
    from .linearize import discrete_plant

    out = []
    for name, q in configs:
        P = discrete_plant(fmu, q, model.plant.dt, model.plant_params)
        w = _worst_quick(P, model.pd, model.ns)
        out.append({"name": name, "q": [float(x) for x in q], "x_tip": [float(x) for x in P.x_op],
                    "null_direction_tau": P.null_direction_tau().tolist(), **w})
    return out


def target_law_study(fmu: FMUFile, model: LoopModel, duration: float = 60.0) -> dict:
    """The null loop with the controller's own target law at its rest point (fig5 goal)."""
    from ..variables import Q_START_DEFAULT

    try:
        op = rest_configuration(fmu, TARGET_LAW_GOAL, model.gains, Q_START_DEFAULT, duration, model.plant_params,
                                tol_m=1e-5, tol_rate=1e-3)
    except SoftArmError as exc:
        return {"goal": list(TARGET_LAW_GOAL), "error": str(exc)}
    m = loop_model(fmu, op, model.gains, model.plant_params, with_targets=True)
    rho = float(np.hypot(*(op.q[:2] - op.goal[:2])))
    with_T = _worst_quick(m.plant, m.pd, m.ns, m.T)
    without = _worst_quick(m.plant, m.pd, m.ns)
    W, W_L = m.plant.null_basis()
    eff = np.diag(W_L @ (np.eye(6) - m.T) @ W)
    return {"goal": list(TARGET_LAW_GOAL), "q_rest": op.q.tolist(), "base_to_goal_planar_m": rho,
            "q_target": m.q_T.tolist(), "dqT_dq": m.T.tolist(), "null_direction_gain_factor": eff.tolist(),
            "with_target_law": with_T, "constant_targets": without, "note": op.note}


# --------------------------------------------------------------------------- main


def _gains_dict(g: Gains) -> dict:
    d = asdict(g)
    d["lambda"] = d.pop("lambda_")
    return d


#: Number of progress-bar stages of :func:`run_analysis`.
_N_STAGES = 10


def run_analysis(fmu: str | Path | FMUFile, gains: Gains, plant_params: Mapping[str, Any] | None = None,
                 quick: bool = False, q_op: Sequence[float] | None = None,
                 show_progress: bool = False) -> Analysis:
    """The whole analysis at the operating point ``q_op`` (default: the FMU's default start).

    ``show_progress`` shows a tqdm bar over the analysis stages (``softarm analyze`` does).
    """
    from ..variables import Q_START_DEFAULT

    from tqdm import tqdm

    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    params = dict(plant_params or {})
    progress = tqdm(total=_N_STAGES, desc="analysis", unit="stage", disable=not show_progress)
    q = np.asarray(Q_START_DEFAULT if q_op is None else q_op, float)
    op = operating_point_at(f, q, plant_params=params, note="the FMU's default start configuration, at rest, "
                            "tip = goal" if q_op is None else "given configuration, at rest, tip = goal")
    model = loop_model(f, op, gains, params, with_targets=False)
    P, pd, ns = model.plant, model.pd, model.ns
    dt = P.dt
    progress.set_postfix_str('margins', refresh=False)
    progress.update()
    lm = loop_margins(P, pd, ns, n_freq=1500 if quick else 3000)

    cl = model.closed
    k_pd = critical_gain(lambda k: closed_loop_matrix(P, pd.scaled(k), ns).max_pole_abs)
    k_ns = critical_gain(lambda k: closed_loop_matrix(P, pd, ns.scaled(k)).max_pole_abs)
    d_pd = controller_delay_samples(pd_controller(pd, dt))
    d_ns = controller_delay_samples(null_controller(ns, dt))
    d_pl = plant_delay_samples(P)

    pd_sum = _loop_summary(lm["pd_worst"], lm["pd_mimo"], d_pd, d_pd + d_pl, {"K_P": pd.K_P, "K_D": pd.K_D}, dt, P.tau)
    pd_sum["axes"] = [m.as_dict() for m in lm["axes"]]
    pd_sum["mimo"] = lm["pd_mimo"].as_dict()
    pd_sum["predicted_critical_gain"] = k_pd
    ns_sum = _loop_summary(lm["ns_worst"], lm["ns_mimo"], d_ns, d_ns + d_pl,
                           {"K_Pz": ns.K_Pz, "K_Dz": ns.K_Dz, "lambda": ns.lam}, dt, P.tau)
    ns_sum["directions"] = [m.as_dict() for m in lm["dirs"]]
    W, _ = P.null_basis()
    ns_sum["null_directions_q_units"] = W.T.tolist()
    ns_sum["null_direction_tau"] = P.null_direction_tau().tolist()
    ns_sum["mimo"] = lm["ns_mimo"].as_dict()
    ns_sum["predicted_critical_gain"] = k_ns

    progress.set_postfix_str('combined loop', refresh=False)
    progress.update()
    Lc = combined_loop(P, pd, ns)
    mc = mimo_margins(Lc, frequency_grid(dt, 800), n_disk=150 if quick else 300)
    combined = {"max_pole_abs": cl.max_pole_abs, "stable": bool(cl.max_pole_abs < 1 - 1e-9),
                "input_disk_margin": mc.disk_margin, "input_disk_gm_db": mc.disk_gm_db,
                "input_disk_pm_deg": mc.disk_pm_deg, "input_sm": mc.sm, "input_common_critical_gain": mc.critical_gain,
                "loop_at_a_time_gm_db": [m.gm_db for m in mc.channels],
                "loop_at_a_time_pm_deg": [m.pm_deg for m in mc.channels],
                "poles": [[float(p.real), float(p.imag)] for p in cl.poles]}

    progress.set_postfix_str('exchange delays (co-simulated)', refresh=False)
    progress.update()
    delays = measure_delays(f, model)

    steps = []
    progress.set_postfix_str("validation (co-simulated bisection)", refresh=False)
    progress.update()
    for s_, name, kc in ((pd_sum, "pd_stop", k_pd), (ns_sum, "nullspace", k_ns)):
        if cl.max_pole_abs < 1 - 1e-9 and math.isfinite(kc) and kc > 1.0:
            v, st = validate(f, model, name, kc, quick=quick)
            s_["validation"] = v.as_dict()
            steps.append(st)
        else:
            s_["validation"] = {k: None for k in ("predicted_overshoot", "simulated_overshoot", "predicted_settling_s",
                                                  "simulated_settling_s", "predicted_critical_gain",
                                                  "simulated_critical_gain")}
            s_["validation"]["skipped"] = ("the closed loop is unstable at these gains" if cl.max_pole_abs >= 1 - 1e-9
                                           else "no finite critical gain multiplier")

    progress.set_postfix_str('validation, bent arm (co-simulated)', refresh=False)
    progress.update()
    extra = _validation_extra(f, gains, params, quick)

    progress.set_postfix_str('tau sweep', refresh=False)
    progress.update()
    scales = [0.25, 0.5, 1, 2, 4, 8] if quick else [0.1, 0.25, 0.5, 0.75, 1, 1.5, 2, 3, 4, 5, 6, 8, 10, 15]
    sweep = tau_sweep(model, scales)
    sweep.update(tau_tolerance(model, rtol=0.05 if quick else 0.01))

    progress.set_postfix_str('configurations', refresh=False)
    progress.update()
    pv = _plant_values(f, model)
    qmin, qmax = np.asarray(pv.q_min), np.asarray(pv.q_max)
    configs = [("nominal", op.q), ("tendon 3 pulled", np.array([0, 0, 0.5, 0.5, 4.0, 1.2e5])),
               ("tendon 1 pulled, high pressure", np.array([0.1, -0.1, 4.5, 0.2, 0.2, 2.4e5])),
               ("slack, low pressure", np.array([0, 0, 0.1, 0.1, 0.1, 1.05e5])),
               ("all tendons high", np.array([0, 0, 4.0, 4.0, 4.0, 2.4e5]))]
    rnd = _random_configs(2 if quick else 10, qmin, qmax)
    configs += [(f"random {i}", q) for i, q in enumerate(rnd)]
    confs = configuration_sweep(f, model, configs)
    target = target_law_study(f, model)

    progress.set_postfix_str('stability maps', refresh=False)
    progress.update()
    maps: list[GainMap] = []
    n = 7 if quick else 28
    kp_axis = np.logspace(-0.5, 2.0, n)
    kd_axis = np.logspace(-0.5, 1.5, n)
    maps.append(pd_map(P, kp_axis, kd_axis, marks={"defaults": (pd.K_P, pd.K_D)}))
    lams = [0.5, 1.0] if quick else [0.5, 0.9, 1.0, 1.2]
    for lam in lams:
        marks = {"defaults": (ns.K_Pz, ns.K_Dz)} if abs(lam - ns.lam) < 1e-12 else {}
        maps.append(null_map(P, np.logspace(-1.0, 2.0, n), np.logspace(-1.0, 1.7, n), lam, marks=marks))

    progress.set_postfix_str('design criteria', refresh=False)
    progress.update()
    design_res = _design(f, P, model, gains, quick)
    best = design_res["fastest_pd_on_grid"].get("best")
    if best:
        maps[0].marks["fastest within the criteria"] = tuple(best["gains"])

    data = {
        "fmu": _shown_path(f.path), "fmi_version": f.fmi_version, "dt": dt, "tau": P.tau.tolist(),
        "plant_params": {k: (np.asarray(v).tolist()) for k, v in params.items()},
        "operating_point": {"q": op.q.tolist(), "x_tip": op.x_tip.tolist(), "goal": op.goal.tolist(),
                            "kappa": op.kappa, "note": op.note},
        "linearisation": {"J": P.J.tolist(), "Ad_diag": np.diag(P.Ad).tolist(), "Bd_diag": np.diag(P.Bd).tolist(),
                          "J_pinv": P.J_pinv.tolist()},
        "gains": _gains_dict(gains), "requirement": REQUIRED,
        "delays": delays, "pd_stop": pd_sum, "nullspace": ns_sum, "combined": combined,
        "validation_bent_underdamped": extra,
        "tau_sweep": sweep, "configurations": confs, "target_law": target,
        "maps": [m.as_dict() for m in maps], "design": design_res,
    }
    progress.update()
    progress.close()
    return Analysis(data=_clean(data), model=model, maps=maps, steps=steps, sweep=sweep)


#: Configuration and gains of the second validation: a strongly bent arm (kappa ~ 10 1/m)
#: and underdamped loops (15-30 % overshoot), where a wrong prediction would show.
BENT_Q = (0.05, -0.03, 0.5, 1.5, 4.0, 1.6e5)
BENT_GAINS = {"K_P": 12.0, "K_D": 4.0, "K_Pz": 2.0, "K_Dz": 1.2}


def _validation_extra(f: FMUFile, gains: Gains, params: dict, quick: bool) -> dict:
    from dataclasses import replace

    g = replace(gains, **BENT_GAINS)
    op = operating_point_at(f, BENT_Q, plant_params=params, note="bent validation configuration")
    m = loop_model(f, op, g, params, with_targets=False)
    out = {"q": list(BENT_Q), "gains": BENT_GAINS}
    for name, mk in (("pd_stop", lambda k: closed_loop_matrix(m.plant, m.pd.scaled(k), m.ns)),
                     ("nullspace", lambda k: closed_loop_matrix(m.plant, m.pd, m.ns.scaled(k)))):
        if mk(1.0).max_pole_abs >= 1 - 1e-9:
            out[name] = {"skipped": "unstable with these gains and plant parameters"}
            continue
        kc = critical_gain(lambda k: mk(k).max_pole_abs)
        v, _ = validate(f, m, name, kc, quick=quick)
        out[name] = v.as_dict()
    return out


def _design(f: FMUFile, P: DiscretePlant, model: LoopModel, gains: Gains, quick: bool) -> dict:
    res = f.resolve_parameters(model.plant_params)
    rate = np.asarray(res["rate_max"] if "rate_max" in res else f.variable("rate_max").start, float)
    base_rate = float(min(rate[0], rate[1])) if min(rate[0], rate[1]) > 0 else math.inf
    out = design_mod.check(P, model.pd, model.ns, gains.r_gl, gains.v_d, base_rate)
    if quick:
        out["fastest_pd_on_grid"] = {"skipped": "quick mode"}
    else:
        best, n_ok = design_mod.fastest_pd(P, np.arange(2.0, 12.01, 0.5), np.arange(2.0, 8.01, 0.25), model.ns,
                                           gains.r_gl, gains.v_d, base_rate)
        out["fastest_pd_on_grid"] = {"grid": "K_P 2..12 step 0.5, K_D 2..8 step 0.25",
                                     "meeting_all_criteria": n_ok, "best": None if best is None else best.as_dict()}
    return out


# --------------------------------------------------------------------------- output


def write_report(a: Analysis, out: str | Path) -> list[Path]:
    """Write ``report.json``, ``report.md`` and the figures; they replace ``out`` as a whole.

    Written into a temporary folder beside ``out`` that takes its place when all are
    written (:func:`softarm_fmu.outdir.staged_dir`): never a new report.json beside old
    pictures, nor a report without its report.md.  Returns the paths in ``out``.
    """
    from ..outdir import staged_dir
    from . import figures

    out = Path(out)
    with staged_dir(out) as stage:
        names = ["report.json"]
        (stage / "report.json").write_text(json.dumps(a.data, indent=1, allow_nan=False))
        figs = figures.make_all(a, stage)
        names += [f.name for f in figs]
        (stage / "report.md").write_text(markdown(a.data, [f.name for f in figs]))
        names.append("report.md")
    return [out / n for n in names]


def _n(x: Any, fmt: str = ".3g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        if abs(x) >= 1e300:
            return "∞"
        return format(x, fmt)
    return str(x)


def markdown(d: dict, figures: Sequence[str]) -> str:
    """``report.md`` from the report dict (nothing typed in by hand)."""
    L: list[str] = []
    add = L.append
    pd, ns, c = d["pd_stop"], d["nullspace"], d["combined"]
    g = d["gains"]
    add("# Stability analysis of the PD-stop and null-space loops\n")
    gen = d.get("generated") or {"command": "softarm analyze", "commit": "unknown"}
    add(f"Generated by `{gen['command']} --out DIR` at commit {gen['commit']} from `{Path(d['fmu']).name}` "
        f"(FMI {d['fmi_version']}) and the controller code (do not edit by hand; "
        "`tests/test_analysis_cli.py` fails when the margins here no longer match what the command gives). "
        "Plant linearised from the FMU's Model Exchange directional derivatives at "
        f"q = {_vec(d['operating_point']['q'])} ({d['operating_point']['note']}); dt = {d['dt']} s; "
        f"tau = {_vec(d['tau'])} s.\n")
    add(f"Gains analysed: K_P = {g['K_P']}, K_D = {g['K_D']}, K_Pz = {g['K_Pz']}, K_Dz = {g['K_Dz']}, "
        f"lambda = {g['lambda']}. Requirement: GM ≥ {d['requirement']['gm_db']} dB, PM ≥ "
        f"{d['requirement']['pm_deg']}°, delay margin ≥ {d['requirement']['delay_samples']} samples.\n")
    add("## Delays of the exchange order\n")
    de = d["delays"]
    add("| path | analysis | measured |\n| --- | --- | --- |")
    add(f"| q_cmd sent at t_k → x_tip read (plant, ZOH) | {de['analysis']['plant_delay_samples']} sample | "
        f"{de['plant_delay_samples']} sample (impulse in each q_cmd[j], co-simulated) |")
    add(f"| x_tip measured at t_k → q_cmd sent at t_k (PD stop) | {de['analysis']['pd_controller_delay_samples']} | "
        f"{de['controller_x_tip_to_q_cmd_samples']} (project's Controller) |")
    add(f"| q measured at t_k → q_cmd (null space: z is used before it is updated) | "
        f"{de['analysis']['null_controller_delay_samples']} | {de['controller_q_to_q_cmd_samples']} (project's Controller) |\n")
    add("## Margins\n")
    add("Worst channel, loop-at-a-time (each channel broken with the others closed); disk margin: simultaneous "
        "multi-loop (μ, skew 0); stability from the closed-loop poles.\n")
    add("| loop | GM | GM [dB] @ ω | PM [°] @ ω | delay margin | 1/Ms | disk margin α (GM dB / PM °) | max |pole| | stable | meets |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, s in (("PD stop", pd), ("null space", ns)):
        add(f"| {name} | {_n(s['gm'])} | {_n(s['gm_db'])} @ {_n(s['w_gm'])} rad/s | {_n(s['pm_deg'])} @ "
            f"{_n(s['w_pm'])} rad/s | {_n(s['delay_margin_s'])} s = {_n(s['delay_margin_samples'])} samples | "
            f"{_n(s['sm'])} | {_n(s['disk_margin'])} ({_n(s['disk_gm_db'])} / {_n(s['disk_pm_deg'])}) | "
            f"{_n(s['max_pole_abs'], '.6f')} | {_n(s['stable'])} | {_n(s['meets_requirement'])} |")
    add("")
    add("SISO loops per task axis (PD) and per null direction (null space; effective lag "
        f"{_vec(ns['null_direction_tau'])} s):\n")
    add("| loop | GM [dB] | PM [°] | delay margin [samples] | 1/Ms | disk α |")
    add("| --- | --- | --- | --- | --- | --- |")
    for i, m in enumerate(pd["axes"]):
        add(f"| PD axis {'xyz'[i]} | {_n(m['gm_db'])} | {_n(m['pm_deg'])} | {_n(m['delay_margin_samples'])} | "
            f"{_n(m['sm'])} | {_n(m['disk_margin'])} |")
    for i, m in enumerate(ns["directions"]):
        add(f"| null direction {i} | {_n(m['gm_db'])} | {_n(m['pm_deg'])} | {_n(m['delay_margin_samples'])} | "
            f"{_n(m['sm'])} | {_n(m['disk_margin'])} |")
    add("")
    add(f"Both loops together (exact closed loop of the contract): max |pole| = {_n(c['max_pole_abs'], '.6f')}, "
        f"stable: {_n(c['stable'])}; broken at the six actuator inputs: disk margin α = {_n(c['input_disk_margin'])} "
        f"({_n(c['input_disk_gm_db'])} dB / {_n(c['input_disk_pm_deg'])}°), common gain margin "
        f"× {_n(c['input_common_critical_gain'])}.\n")
    add("## Predicted against co-simulated (FMU in the loop, project's master)\n")
    add("| loop | step | overshoot pred / sim | settling [s] pred / sim | critical gain × pred / sim |")
    add("| --- | --- | --- | --- | --- |")
    for name, s in (("PD stop", pd), ("null space", ns)):
        v = s["validation"]
        if "skipped" in v:  # no co-simulated validation (unstable, or no finite critical gain)
            add(f"| {name} | skipped: {v['skipped']} | n/a | n/a | n/a |")
            continue
        add(f"| {name} | {v['step']} | {_n(v['predicted_overshoot'], '.4%')} / {_n(v['simulated_overshoot'], '.4%')} | "
            f"{_n(v['predicted_settling_s'])} / {_n(v['simulated_settling_s'])} | "
            f"{_n(v['predicted_critical_gain'], '.4g')} / {_n(v['simulated_critical_gain'], '.4g')} |")
    ex = d.get("validation_bent_underdamped", {})
    for name, key in (("PD stop", "pd_stop"), ("null space", "nullspace")):
        v = ex.get(key, {})
        if "predicted_overshoot" in v:
            add(f"| {name}, bent q = {_vec(ex['q'])}, gains {ex['gains']} | {v['step']} | "
                f"{_n(v['predicted_overshoot'], '.4%')} / {_n(v['simulated_overshoot'], '.4%')} | "
                f"{_n(v['predicted_settling_s'])} / {_n(v['simulated_settling_s'])} | "
                f"{_n(v['predicted_critical_gain'], '.4g')} / {_n(v['simulated_critical_gain'], '.4g')} |")
    add("")
    add("## Actuator time constants\n")
    sw = d["tau_sweep"]
    add("| tau scale | PD GM [dB] | PD PM [°] | PD delay [samples] | null GM [dB] | null PM [°] | null delay [samples] |")
    add("| --- | --- | --- | --- | --- | --- | --- |")
    for s, a, b in zip(sw["scale"], sw["pd"], sw["nullspace"]):
        add(f"| {_n(s)} | {_n(a['gm_db'])} | {_n(a['pm_deg'])} | {_n(a['delay_margin_samples'])} | "
            f"{_n(b['gm_db'])} | {_n(b['pm_deg'])} | {_n(b['delay_margin_samples'])} |")
    add("")
    add(f"The requirement holds for both loops up to all tau × {_n(sw['max_common_scale'])} "
        f"(tau = {_vec(sw['tau_at_max_common_scale'])} s); each actuator alone may be as slow as "
        f"{_vec(sw['max_tau_each_alone_s'])} s.\n")
    add("## Other configurations (constant targets)\n")
    add("| configuration | PD GM / PM / delay | null GM / PM / delay | both stable | meets |")
    add("| --- | --- | --- | --- | --- |")
    for r in d["configurations"]:
        a, b = r["pd"], r["nullspace"]
        add(f"| {r['name']} | {_n(a['gm_db'])} dB / {_n(a['pm_deg'])}° / {_n(a['delay_margin_samples'])} | "
            f"{_n(b['gm_db'])} dB / {_n(b['pm_deg'])}° / {_n(b['delay_margin_samples'])} | "
            f"{_n(r['combined_stable'])} | {_n(a['meets_requirement'] and b['meets_requirement'])} |")
    add("")
    t = d["target_law"]
    add("## The controller's target law (eq. 15-17) at its rest point\n")
    if "error" in t:
        add(f"Not available: {t['error']}\n")
    else:
        add(f"Rest of the controller at the goal {_vec(t['goal'])}: q = {_vec(t['q_rest'])}; the base ends "
            f"{_n(t['base_to_goal_planar_m'])} m (planar) from the goal, the targets are {_vec(t['q_target'])}. "
            f"The null directions' loop-gain factors (I - dq_T/dq projected) are {_vec(t['null_direction_gain_factor'])}. "
            f"With the target law the null loop has GM {_n(t['with_target_law']['nullspace']['gm_db'])} dB, "
            f"PM {_n(t['with_target_law']['nullspace']['pm_deg'])}°, max |pole| of both loops "
            f"{_n(t['with_target_law']['combined_max_pole_abs'], '.6f')} (constant targets: "
            f"{_n(t['constant_targets']['combined_max_pole_abs'], '.6f')}).\n")
    ds = d["design"]
    add("## Design criteria (softarm_fmu/analysis/design.py)\n")
    add("Criteria: " + ", ".join(f"{k} = {v}" for k, v in ds["criteria"].items())
        + f" (base rate limit {_n(ds['base_rate_limit'])} m/s).\n")
    add("| loop | GM [dB] | PM [°] | delay [samples] | with tau × 4: GM / PM / delay | overshoot | settling [s] | "
        "peak approach speed [m/s] | criteria met |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, key in (("PD stop", "pd"), ("null space", "nullspace")):
        fg, ps = ds[key]["figures"], ds[key]["passes"]
        add(f"| {name} {tuple(fg['gains'])} | {_n(fg['gm_db'])} | {_n(fg['pm_deg'])} | {_n(fg['delay_samples'])} | "
            f"{_n(fg['gm_db_slow'])} / {_n(fg['pm_deg_slow'])} / {_n(fg['delay_samples_slow'])} | "
            f"{_n(fg['overshoot'], '.2%')} | {_n(fg['settling_s'])} | {_n(fg['peak_speed'])} | "
            + ", ".join(f"{k}: {_n(v)}" for k, v in ps.items()) + " |")
    fp = ds["fastest_pd_on_grid"]
    if fp.get("best"):
        b_ = fp["best"]
        add(f"\nFor comparison, the fastest-settling PD gains on the grid ({fp['grid']}) that meet every PD criterion "
            f"({fp['meeting_all_criteria']} do): K_P = {b_['gains'][0]}, K_D = {b_['gains'][1]}, settling "
            f"{_n(b_['settling_s'])} s, overshoot {_n(b_['overshoot'], '.2%')}, GM {_n(b_['gm_db'])} dB, "
            f"PM {_n(b_['pm_deg'])}°, peak approach speed {_n(b_['peak_speed'])} m/s.\n")
    else:
        add(f"\nGrid search: {fp}\n")
    add("## Figures\n")
    for fn in figures:
        add(f"![{fn}]({fn})")
    return "\n".join(L) + "\n"


def _vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(_n(x, ".4g") for x in v) + ")"

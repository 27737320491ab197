"""The pneumatic supply (SoftArmSupply) in the loop: controller -> supply -> plant.

:func:`supply_loop` is the scenario's closed loop of three FMUs, in the Gauss-Seidel order
``controller`` (SoftArmNav), ``supply`` (SoftArmSupply), ``plant`` (SoftArm):

* ``controller.q_cmd[1..5] -> plant.q_cmd[1..5]`` (base and tendons as before);
* ``controller.q_cmd[6] -> supply.p_set`` and ``supply.p -> plant.q_cmd[6]`` with the
  plant's ``tau[6] = 0``: the arm's own first-order pressure lag (and its rate limit, which
  acts only together with the lag) is replaced by the supply's regulator, valve and volume;
* the plant's ``q``, ``x_tip``, ``J``, ``kappa`` back to the controller.

The supply starts at the scenario's start pressure (``p_start = p_set = q_start[6]``).  The
recording has the usual plant channels (``q_cmd`` is what the plant was sent: its element
6 is the supply's pressure), the controller's set-points ``nav_q_cmd`` and the supply's
``supply_p``, ``supply_p_reg``, ``supply_m_dot``, ``supply_t_flow_limited``,
``supply_t_supply_limited``.

:func:`load_system_file` reads the same system from a TOML file (``models/systems/``),
:func:`run_supply` steps the supply alone (step responses).
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError
from ..fmi import FMUFile, load_fmu
from .system import FMUComponent, System, SystemDefinitionError, connect, plant_values

__all__ = ["SUPPLY_RECORD", "supply_loop", "load_system_file", "run_supply", "supply_fmu_file"]

#: Recording channel -> SoftArmSupply output.
SUPPLY_RECORD: dict[str, str] = {
    "supply_p": "p", "supply_p_reg": "p_reg", "supply_m_dot": "m_dot",
    "supply_t_flow_limited": "t_flow_limited", "supply_t_supply_limited": "t_supply_limited",
}


def supply_fmu_file(fmi: int | str = 2, supply_fmu: str | Path | FMUFile | None = None) -> FMUFile:
    """The SoftArmSupply FMU (built if needed) as an :class:`FMUFile`."""
    if isinstance(supply_fmu, FMUFile):
        return supply_fmu
    if supply_fmu is None:
        from ..fmu.supply_build import build_supply_fmu

        supply_fmu = build_supply_fmu(int(fmi))
    return load_fmu(supply_fmu)


def _check_supply_params(f: FMUFile, params: Mapping[str, Any]) -> dict[str, float]:
    from ..fmu import supply_variables as sv

    out: dict[str, float] = {}
    for k, v in params.items():
        if k not in sv.BOUNDS:
            raise ParameterError(f"supply parameter {k!r} is not one of {sorted(sv.BOUNDS)}")
        x = float(v)
        lo, hi = sv.BOUNDS[k]
        if not (lo <= x <= hi):
            raise ParameterError(f"supply parameter {k} = {x:g} is outside its physical range [{lo:g}, {hi:g}]")
        out[k] = x
    return out


def supply_loop(scenario: Any, controller: str = "mfi", fmi: int | str = 2,
                params: Sequence[str] | Mapping[str, Any] | None = None,
                supply_params: Mapping[str, Any] | None = None,
                fmu: str | Path | FMUFile | None = None, nav_fmu: str | Path | FMUFile | None = None,
                supply_fmu: str | Path | FMUFile | None = None, *, algorithm: str = "gauss-seidel",
                stop_when_done: bool = True) -> tuple[System, Any, Any]:
    """controller -> supply -> plant for ``scenario``; returns ``(system, scenario, gains)``.

    ``params`` as for ``softarm run`` (gains, ``plant.NAME=VALUE``); ``supply_params``
    SoftArmSupply parameters by name (checked against their physical ranges here, and by
    the FMU).  ``p_start`` defaults to the scenario's start pressure.
    """
    from .pair import PLANT_OUTPUTS, nav_parameters
    from .run import resolve_inputs

    ri = resolve_inputs(scenario, params, fmu, fmi, False)
    sc, gains, f, plant = ri.scenario, ri.gains, ri.fmu, ri.plant_overrides
    if nav_fmu is None:
        from ..fmu.nav_build import build_nav_fmu

        nav_fmu = build_nav_fmu(int(fmi))
    nf = nav_fmu if isinstance(nav_fmu, FMUFile) else load_fmu(nav_fmu)
    sf = supply_fmu_file(fmi, supply_fmu)
    q0 = [float(x) for x in np.asarray(sc.q_start, dtype=float).reshape(-1)]
    plant_params: dict[str, Any] = dict(plant)
    tau = np.asarray(plant_params.get("tau", f.variable("tau").start), dtype=float).reshape(-1)
    tau = np.resize(tau, 6).copy()
    tau[5] = 0.0  # the supply's dynamics replace the arm's own pressure lag
    plant_params["tau"] = [float(x) for x in tau]
    info = plant_values(f, plant_params)
    nav = nav_parameters(gains, info, sc.goals, sc.obstacles, q0, kind=controller)
    sp = {"p_start": q0[5], **_check_supply_params(sf, supply_params or {})}
    comps = [
        FMUComponent("controller", nf, parameters=nav, done="done", goal_times="goal_time", n_goals="n_goals",
                     record={"xdot": "xdot", "r_o": "r_o", "nav_q_cmd": "q_cmd"}),
        FMUComponent("supply", sf, parameters=sp, starts={"p_set": sp["p_start"]}, record=dict(SUPPLY_RECORD)),
        FMUComponent("plant", f, parameters=plant_params, starts={"q": q0, "q_cmd": q0}, setpoints={"q": "q_cmd"}),
    ]
    conns = [connect(f"controller.q_cmd[{j}]", f"plant.q_cmd[{j}]") for j in range(1, 6)]
    conns += [connect("controller.q_cmd[6]", "supply.p_set"), connect("supply.p", "plant.q_cmd[6]")]
    conns += [connect(f"plant.{n}", f"controller.{n}") for n in PLANT_OUTPUTS]
    system = System(f"{sc.name}-{controller}-supply", comps, conns, float(gains.dt), float(sc.duration),
                    algorithm=algorithm, stop_when_done=stop_when_done)
    return system, sc, gains


# --------------------------------------------------------------------------- system files
_KNOWN_KEYS = {"name", "scenario", "controller", "fmi", "algorithm", "params", "supply", "description"}


def load_system_file(path: str | Path, fmi: int | str | None = None, **kw: Any) -> tuple[System, Any, Any]:
    """The system a TOML file under ``models/systems/`` declares (see ``fig7-supply.toml``).

    Keys: ``scenario`` (a built-in name or a path relative to the file), ``controller``
    (``mfi`` / ``efp``), ``fmi`` (2 / 3), ``algorithm``, ``params`` (a table of gains and
    ``plant.NAME`` values, as ``--param``), ``supply`` (a table of SoftArmSupply
    parameters).  An unknown key or a bad value is a :class:`SystemDefinitionError`
    naming the file and the key.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SystemDefinitionError(f"system file {str(p)!r}: {exc}") from None
    unknown = sorted(set(data) - _KNOWN_KEYS)
    if unknown:
        raise SystemDefinitionError(f"system file {p.name!r}: unknown key(s) {unknown}; known: {sorted(_KNOWN_KEYS)}")
    if "scenario" not in data:
        raise SystemDefinitionError(f"system file {p.name!r}: no 'scenario'")
    scn = str(data["scenario"])
    cand = (p.parent / scn)
    scenario: Any = cand if cand.suffix == ".toml" and cand.is_file() else scn
    params = data.get("params", {})
    supply = data.get("supply", {})
    if not isinstance(params, dict) or not isinstance(supply, dict):
        raise SystemDefinitionError(f"system file {p.name!r}: 'params' and 'supply' must be tables")
    try:
        system, sc, gains = supply_loop(scenario, str(data.get("controller", "mfi")),
                                        fmi if fmi is not None else int(data.get("fmi", 2)),
                                        {str(k): v for k, v in params.items()}, supply,
                                        algorithm=str(data.get("algorithm", "gauss-seidel")), **kw)
    except ParameterError as exc:
        raise SystemDefinitionError(f"system file {p.name!r}: {exc}") from None
    if "name" in data:
        system = System(str(data["name"]), system.components, system.connections, system.dt, system.duration,
                        algorithm=system.algorithm, primary=system.primary, monitor=system.monitor,
                        stop_when_done=system.stop_when_done, hold_s=system.hold_s)
    return system, sc, gains


# --------------------------------------------------------------------------- the supply alone
def run_supply(fmu: str | Path | FMUFile, p_set: float | Callable[[float], float], dt: float, n_steps: int,
               params: Mapping[str, Any] | None = None, steps_per_sample: int = 1) -> dict[str, np.ndarray]:
    """Step SoftArmSupply alone: ``n_steps`` samples ``dt`` apart, each ``steps_per_sample`` doSteps.

    ``p_set`` is a constant or ``p_set(t)`` sampled at the start of each sample interval
    (held over it).  Returns the arrays ``t``, ``p``, ``p_reg``, ``m_dot``, ``t_flow_limited``,
    ``t_supply_limited`` (``n_steps + 1`` rows, row 0 after initialisation), ``valve_state``
    and ``saturated`` (row 0: 0).
    """
    from .pair import _Typed

    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    inst = f.instantiate("supply")
    names = ("p", "p_reg", "m_dot", "t_flow_limited", "t_supply_limited")
    out = {n: np.zeros(n_steps + 1) for n in ("t", *names)}
    valve = np.zeros(n_steps + 1, dtype=int)
    sat = np.zeros(n_steps + 1, dtype=bool)
    try:
        typed = _Typed(inst)
        for k, v in (params or {}).items():
            inst.set_float64(k, float(v))
        fn = p_set if callable(p_set) else (lambda t, c=float(p_set): c)
        inst.set_float64("p_set", float(fn(0.0)))
        inst.enter_initialization(0.0)
        inst.exit_initialization()
        get_valve = typed.getter([f.variable("valve_state")], boolean=False)
        get_sat = typed.getter([f.variable("saturated")], boolean=True)
        for n in names:
            out[n][0] = float(inst.get_float64(n).reshape(-1)[0])
        h = dt / steps_per_sample
        for k in range(n_steps):
            t0 = k * dt
            inst.set_float64("p_set", float(fn(t0)))
            for j in range(steps_per_sample):
                inst.do_step(t0 + j * h, h)
            out["t"][k + 1] = (k + 1) * dt
            for n in names:
                out[n][k + 1] = float(inst.get_float64(n).reshape(-1)[0])
            valve[k + 1] = int(get_valve()[0])
            sat[k + 1] = bool(get_sat()[0])
    finally:
        inst.free()
    out["valve_state"] = valve
    out["saturated"] = sat
    return out

"""Model Exchange vs Co-Simulation, FMI 2.0 vs FMI 3.0.

* Model Exchange integrated by fmpy's CVode (``relative_tolerance = 1e-10``)
  and the FMU's own Co-Simulation give the same trajectory to 1e-6 for a
  set-point step (start values) followed by a second step through fmpy's
  ``input`` (at t = 1 s).  "1e-6" is relative to each actuator's range for
  ``q`` and absolute in metres for ``x_tip`` and ``body``.
* Both agree with the closed form of :mod:`reference_model` (CS to 1e-12,
  ME to 1e-6).
* FMI 2.0 and FMI 3.0 give the same outputs to 1e-12 for the same calls
  (Co-Simulation and Model Exchange).
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

import reference_model as ref
from fmu_harness import FLOAT_OUTPUTS, SoftArm, assert_close, open_fmu, q_cmd_input, q_cmd_start_values
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT, Q_START_DEFAULT, by_name

RANGE = np.array(Q_MAX_DEFAULT) - np.array(Q_MIN_DEFAULT)
#: First set-point (a start value): every actuator is rate-limited at first.
U0 = np.array([0.05, -0.03, 3.0, 0.2, 1.0, 2.0e5])
#: Second set-point, applied from T_SWITCH on (one of them outside the range).
U1 = np.array([-0.02, 0.04, 0.5, 4.5, 6.0, 1.1e5])
T_SWITCH = 1.0
T_END = 2.0
DT = 0.02
ME_TOL = 1e-6


def _names(version: int, name: str) -> list[str]:
    return by_name(name).element_names() if version == 2 else [name]






def _column(res: np.ndarray, version: int, name: str) -> np.ndarray:
    """A (n, size) array of variable ``name`` from an fmpy result."""
    if version == 2:
        return np.stack([res[n] for n in by_name(name).element_names()], axis=-1)
    return np.asarray(res[name]).reshape(len(res), -1)


def simulate_me(path, version: int) -> np.ndarray:
    """fmpy + CVode on the Model Exchange interface."""
    outputs = [n for name in ("q", "x_tip", "body") for n in _names(version, name)]
    return simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                        stop_time=T_END, output_interval=DT, start_values=q_cmd_start_values(version, U0),
                        input=q_cmd_input(version, [0.0, T_SWITCH, T_SWITCH, T_END], [U0, U0, U1, U1]), output=outputs, record_events=False)


def simulate_cs(path, version: int) -> dict[str, np.ndarray]:
    """The same experiment in Co-Simulation with the harness, one row per DT (incl. t = 0)."""
    rows = []
    with SoftArm(path, "CS", logging_on=False) as inst:
        inst.initialize({"q_cmd": U0})
        rows.append(inst.get_many(("q", "x_tip", "body")))
        n = int(round(T_END / DT))
        for k in range(n):
            t = k * DT
            inst.set("q_cmd", U0 if t < T_SWITCH - 1e-12 else U1)
            inst.do_step(t, DT)
            rows.append(inst.get_many(("q", "x_tip", "body")))
    return {n: np.array([r[n] for r in rows]) for n in rows[0]}


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_model_exchange_cvode_equals_co_simulation(fmu_paths, version: int) -> None:
    path = fmu_paths[version]
    me = simulate_me(path, version)
    cs = simulate_cs(path, version)
    t = DT * np.arange(len(cs["q"]))
    assert_close(me["time"], t, rtol=0, atol=1e-9)
    want = ref.actuator_trajectory(Q_START_DEFAULT, [(0.0, U0), (T_SWITCH, U1)], t, ref.Actuators())
    assert_close(cs["q"], want, rtol=1e-12, atol=1e-12 * RANGE)
    q_me = _column(me, version, "q")
    err_q = np.max(np.abs(q_me - cs["q"]) / RANGE)
    assert_close(q_me, cs["q"], rtol=0, atol=ME_TOL * RANGE)
    x_me = _column(me, version, "x_tip")
    err_x = np.max(np.abs(x_me - cs["x_tip"]))
    assert_close(x_me, cs["x_tip"], rtol=0, atol=ME_TOL)
    b_me = _column(me, version, "body").reshape(-1, 11, 3)
    assert_close(b_me, cs["body"], rtol=0, atol=ME_TOL)
    # the experiment is not trivial: the actuators move a lot, also after the switch
    assert np.all(np.abs(cs["q"][-1] - cs["q"][len(t) // 2]) > 0.01 * RANGE)
    print(f"FMI {version}: max |q_ME - q_CS|/range = {err_q:.2e}, max |x_ME - x_CS| = {err_x:.2e} m")


def _scripted_cs(path) -> list[dict]:
    rng = np.random.default_rng(41)
    lo = np.array(Q_MIN_DEFAULT)
    out = []
    with SoftArm(path, "CS", logging_on=False) as inst:
        inst.initialize({"tau": (0.2, 0.05, 0.05, 0.1, 0.02, 0.3)})
        t = 0.0
        for k in range(60):
            inst.set("q_cmd", lo - 0.1 * RANGE + 1.2 * RANGE * rng.random(6))
            h = 0.005 + 0.05 * rng.random()
            inst.do_step(t, h)
            t += h
            vals = inst.get_many(FLOAT_OUTPUTS)
            vals["saturated"] = inst.get_bool("saturated")
            out.append(vals)
    return out


def _scripted_me(path) -> list[dict]:
    rng = np.random.default_rng(43)
    lo = np.array(Q_MIN_DEFAULT)
    out = []
    with SoftArm(path, "ME", logging_on=False) as inst:
        inst.initialize()
        for k in range(60):
            inst.set_time(0.01 * k)
            inst.set_states(lo + RANGE * rng.random(6))
            inst.set("q_cmd", lo - 0.1 * RANGE + 1.2 * RANGE * rng.random(6))
            vals = inst.get_many(FLOAT_OUTPUTS + ("der(q)",))
            vals["derivatives"] = inst.get_derivatives()
            out.append(vals)
    return out


def test_fmi2_and_fmi3_give_the_same_outputs(fmu_paths) -> None:
    """The same calls on the FMI 2.0 and the FMI 3.0 FMU give the same outputs (1e-12)."""
    f2, f3 = open_fmu(fmu_paths[2]), open_fmu(fmu_paths[3])
    for run in (_scripted_cs, _scripted_me):
        a, b = run(f2), run(f3)
        for ra, rb in zip(a, b):
            for name in ra:
                va, vb = np.asarray(ra[name], dtype=float), np.asarray(rb[name], dtype=float)
                assert_close(va, vb, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(va)))),
                                           err_msg=f"{run.__name__}: {name}")

"""SoftArmSupply, the pneumatic supply FMU: its equations, its exact step, its interface, its errors.

* The step response against the model's equations written out here again and integrated by
  ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12, the flow-limit switches located as
  events): regulator step, filling and venting at the flow limit, a set-point beyond the
  supply, an ideal regulator, a piecewise-constant set-point sequence.
* Co-Simulation step-size independence: one long doStep equals many short ones.
* FMI 2.0 and FMI 3.0 give bit-identical results.
* The interface is generated from ``softarm_fmu/fmu/supply_variables.py`` (header and model
  descriptions); bad parameters are FMI errors whose messages name the variable.
* fmpy validate, fmutool -check and libcosim (FMI 2.0) accept it.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softarm_fmu.errors import FMUError
from softarm_fmu.fmi import load_fmu
from softarm_fmu.fmu import supply_build, supply_variables as sv
from softarm_fmu.resources import fmu_src_dir
from softarm_fmu.sim.supply import run_supply

DEFAULTS = sv.defaults()


@pytest.fixture(scope="session")
def supply_paths() -> dict[int, Path]:
    out = os.environ.get("SOFTARM_TEST_FMU_DIR") or None
    return {v: supply_build.build_supply_fmu(v, out) for v in (2, 3)}


# --------------------------------------------------------------------------- the equations, again
def reference(p_sets, dt: float, params: dict | None = None):
    """The supply's equations integrated by solve_ivp, the set-point held over each interval.

    Returns p, p_reg at the interval ends (row 0 = start) and the time spent at the flow limit.
    """
    c = {**DEFAULTS, **(params or {})}
    V = c["V_bladder"] + c["V_hose"]
    RT_V = c["R"] * c["T"] / V
    G, mmax, tau = c["G"], c["m_dot_max"], c["tau_reg"]
    p_reg, p = c["p_start"], c["p_start"]
    P, PR = [p], [p_reg]
    limited = 0.0
    for k, u in enumerate(p_sets):
        r = min(max(u, c["p_atm"]), c["p_supply"])
        if tau == 0:
            p_reg = r

        def flow(pr, pp):
            return min(max(G * (pr - pp), -mmax), mmax)

        def rhs(t, y):
            pr = r if tau == 0 else y[0]
            return [0.0 if tau == 0 else (r - y[0]) / tau, RT_V * flow(pr, y[1])]

        def ev_hi(t, y):
            return G * ((r if tau == 0 else y[0]) - y[1]) - mmax

        def ev_lo(t, y):
            return G * ((r if tau == 0 else y[0]) - y[1]) + mmax

        sol = solve_ivp(rhs, (0.0, dt), [p_reg, p], method="DOP853", rtol=1e-12, atol=1e-9,
                        events=(ev_hi, ev_lo), dense_output=True)
        assert sol.success
        # time at the flow limit: between the located switches, classified at the midpoints
        cuts = sorted([0.0, dt, *sol.t_events[0], *sol.t_events[1]])
        for a, b in zip(cuts[:-1], cuts[1:]):
            y = sol.sol(0.5 * (a + b))
            q = G * ((r if tau == 0 else y[0]) - y[1])
            if abs(q) >= mmax:
                limited += b - a
        p_reg, p = (r if tau == 0 else sol.y[0, -1]), sol.y[1, -1]
        P.append(p)
        PR.append(p_reg)
    return np.array(P), np.array(PR), limited


CASES = {
    "small step (linear orifice)": ({"p_start": 1.2e5}, [1.25e5] * 25),
    "filling at the flow limit": ({"p_start": 1.2e5}, [2.0e5] * 60),
    "venting at the flow limit": ({"p_start": 2.4e5}, [1.05e5] * 80),
    "beyond the supply": ({"p_start": 1.2e5}, [3.5e5] * 120),
    "ideal regulator": ({"p_start": 1.2e5, "tau_reg": 0.0}, [1.6e5] * 30),
    "set-point sequence": ({"p_start": 1.35e5}, list(np.repeat([1.5e5, 1.38e5, 2.2e5, 1.1e5, 1.41e5, 1.4e5], 8))),
}


@pytest.mark.parametrize("case", list(CASES))
def test_step_response_matches_the_equations(case, supply_paths):
    params, p_sets = CASES[case]
    dt = 0.02
    ref_p, ref_pr, ref_lim = reference(p_sets, dt, params)
    out = run_supply(supply_paths[2], lambda t: p_sets[int(round(t / dt))], dt, len(p_sets), params)
    scale = max(params["p_start"], 1e5)
    assert np.max(np.abs(out["p"] - ref_p)) / scale < 1e-9, case
    assert np.max(np.abs(out["p_reg"] - ref_pr)) / scale < 1e-9, case
    assert abs(out["t_flow_limited"][-1] - ref_lim) < 1e-8, case
    # the flow and the valve state are the orifice law of the states
    G, mmax = DEFAULTS["G"], DEFAULTS["m_dot_max"]
    m = np.clip(G * (out["p_reg"] - out["p"]), -mmax, mmax)
    assert np.allclose(out["m_dot"], m, rtol=0, atol=1e-12 * mmax)
    if case == "beyond the supply":
        assert out["t_supply_limited"][-1] == pytest.approx(len(p_sets) * dt, rel=1e-12)
        assert out["p"][-1] <= DEFAULTS["p_supply"] and out["saturated"][1:].all()
    else:
        assert out["t_supply_limited"][-1] == 0.0
    if case == "filling at the flow limit":
        assert ref_lim > 0.5 and (out["valve_state"] == 1).any()
    if case == "venting at the flow limit":
        assert ref_lim > 0.5 and (out["valve_state"] == -1).any()
    if case == "small step (linear orifice)":
        assert ref_lim == 0.0 and not out["saturated"].any()


def test_closed_form_of_the_linear_regime(supply_paths):
    """Below the flow limit the step response is the two-lag closed form (tau_reg != tau_valve)."""
    dt, n, dp = 0.01, 40, 4000.0
    out = run_supply(supply_paths[2], 1.2e5 + dp, dt, n, {"p_start": 1.2e5})
    a = 1.0 / DEFAULTS["tau_reg"]
    k = DEFAULTS["R"] * DEFAULTS["T"] * DEFAULTS["G"] / (DEFAULTS["V_bladder"] + DEFAULTS["V_hose"])
    t = out["t"]
    p = 1.2e5 + dp * (1 - (k * np.exp(-a * t) - a * np.exp(-k * t)) / (k - a))
    assert np.max(np.abs(out["p"] - p)) < 1e-9 * 1.2e5


# --------------------------------------------------------------------------- step size, versions
def test_step_size_independence(supply_paths):
    """One doStep of 1 s = 50 of 0.02 s = 1000 of 1 ms (set-point held), to rounding."""
    for u in (2.0e5, 1.25e5, 1.05e5, 3.5e5):
        params = {"p_start": 1.8e5}
        runs = [run_supply(supply_paths[2], u, 1.0, 1, params, steps_per_sample=n) for n in (1, 50, 1000)]
        for r in runs[1:]:
            for name, scale in (("p", 1e5), ("p_reg", 1e5), ("m_dot", DEFAULTS["m_dot_max"])):
                assert abs(r[name][-1] - runs[0][name][-1]) <= 1e-12 * scale, (u, name)
            assert abs(r["t_flow_limited"][-1] - runs[0]["t_flow_limited"][-1]) < 1e-12
            assert r["valve_state"][-1] == runs[0]["valve_state"][-1]


def test_fmi2_equals_fmi3(supply_paths):
    rng = np.random.default_rng(7)
    p_sets = rng.uniform(0.9e5, 3.2e5, 200)
    runs = [run_supply(supply_paths[v], lambda t: p_sets[int(round(t / 0.02))], 0.02, 200) for v in (2, 3)]
    for name in ("p", "p_reg", "m_dot", "t_flow_limited", "t_supply_limited", "valve_state", "saturated"):
        assert np.array_equal(runs[0][name], runs[1][name]), name


# --------------------------------------------------------------------------- declared once
def test_committed_header_matches_the_table():
    assert (fmu_src_dir(supply_build.MODEL) / supply_build.HEADER).read_text() == supply_build.vr_header()


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_description_is_generated_from_the_table(fmi, supply_paths):
    fmu = supply_paths[fmi]
    with zipfile.ZipFile(fmu) as zf:
        text = zf.read("modelDescription.xml").decode()
        c_names = sorted(n.split("/", 1)[1] for n in zf.namelist() if n.startswith("sources/") and n.endswith(".c"))
        header = zf.read(f"sources/{supply_build.HEADER}").decode()
    root = ET.fromstring(text)
    token = root.get("guid") if fmi == 2 else root.get("instantiationToken")
    assert text == supply_build.model_description(fmi, token, c_names if fmi == 2 else ())
    assert header == supply_build.vr_header()
    assert {"supply.c", "supply_fmu.c", "cs_fmu.c", f"fmi{fmi}Functions.c"} == set(c_names)
    f = load_fmu(fmu)
    for v in sv.VARIABLES:
        ref = f.variable(v.name)
        assert ref.type == v.type and ref.causality == v.causality and ref.vrs == (v.vr,), v.name
        if v.name in sv.BOUNDS:  # the physical range is declared as min / max
            el = next(e for e in root.iter() if e.get("name") == v.name)
            el = el if fmi == 3 else el[0]
            assert (float(el.get("min")), float(el.get("max"))) == sv.BOUNDS[v.name]


def test_defaults_are_physical():
    d = DEFAULTS
    V = d["V_bladder"] + d["V_hose"]
    assert d["V_bladder"] == pytest.approx(np.pi * 0.015 ** 2 * 0.09, rel=1e-6)
    assert V / (d["R"] * d["T"] * d["G"]) == pytest.approx(sv.TAU_VALVE, rel=1e-4)
    # at the flow limit the volume fills at about the arm's own pressure rate limit (1e5 Pa/s)
    assert 0.9e5 < d["R"] * d["T"] * d["m_dot_max"] / V < 1.2e5
    for k, (lo, hi) in sv.BOUNDS.items():
        assert lo <= d[k] <= hi, k


# --------------------------------------------------------------------------- errors
def _open(f, params, name="bad"):
    inst = f.instantiate(name)
    try:
        for k, v in params.items():
            inst.set_float64(k, v)
        inst.enter_initialization(0.0)
        inst.exit_initialization()
    except BaseException:
        inst.free()
        raise
    return inst


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("params, message", [
    ({"V_bladder": -1.0}, r"V_bladder = -1 is outside its physical range \[1e-09, 1\] \(value not stored\)"),
    ({"tau_reg": 20.0}, r"tau_reg = 20 is outside its physical range \[0, 10\]"),
    ({"G": 0.0}, r"G = 0 is outside its physical range"),
    ({"T": float("nan")}, r"T = nan must be finite"),
    ({"p_set": float("inf")}, r"p_set = inf must be finite"),
    ({"p_supply": 1.5e5, "p_atm": 1.6e5}, r"ExitInitializationMode: p_atm = 160000 must be below p_supply = 150000"),
    ({"p_start": 5.0e4}, r"p_start = 50000 must lie in \[p_atm, p_supply\] = \[100000, 300000\]"),
])
def test_bad_parameter_is_an_fmi_error_naming_it(fmi, params, message, supply_paths):
    with pytest.raises(FMUError, match=message):
        inst = _open(load_fmu(supply_paths[fmi]), params)
        inst.free()


@pytest.mark.parametrize("fmi", [2, 3])
def test_bad_step_and_late_parameter(fmi, supply_paths):
    f = load_fmu(supply_paths[fmi])
    inst = _open(f, {}, "late")
    try:
        with pytest.raises(FMUError, match=r"fixed parameter G cannot be set in StepMode"):
            inst.set_float64("G", 2e-8)
    finally:
        inst.free()
    inst = _open(f, {}, "h")
    try:
        with pytest.raises(FMUError, match=r"communicationStepSize = 0: need finite values and a step size > 0"):
            inst.do_step(0.0, 0.0)
    finally:
        inst.free()


def test_pressures_read_p_start_before_the_first_step(supply_paths):
    f = load_fmu(supply_paths[3])
    inst = f.instantiate("start")
    try:
        inst.set_float64("p_start", 1.7e5)
        inst.enter_initialization(0.0)
        assert float(inst.get_float64("p")) == 1.7e5 and float(inst.get_float64("p_reg")) == 1.7e5
        inst.exit_initialization()
        assert float(inst.get_float64("p")) == 1.7e5 and float(inst.get_float64("m_dot")) == 0.0
    finally:
        inst.free()


# --------------------------------------------------------------------------- external tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_validation_tools_accept_softarmsupply(fmi, supply_paths):
    from softarm_fmu.fmu.validate import check_fmpy, check_fmutool, check_libcosim

    fmu = supply_paths[fmi]
    assert check_fmpy(fmu).status == "PASS"
    assert check_fmutool(fmu).status == "PASS"
    v = check_libcosim(fmu)
    assert v.status == ("PASS" if fmi == 2 else "N/A"), v.line()

"""The controller's default gains meet the margins with the FMU's default actuators.

The gains are read from :mod:`softarm_fmu.controller.gains` (what the controller uses), the plant is
linearised from the FMU.  Requirement: stable, GM >= 6 dB, PM >= 45 deg, delay margin >= 2
samples, for the PD stop and the null space, at the default start configuration and at
bent and random configurations; and how the margins fall as the time constants grow.
"""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from softarm_fmu.analysis.loops import closed_loop_matrix, null_loop, null_loop_direction, pd_loop, pd_loop_axis
from softarm_fmu.analysis.margins import critical_gain, mimo_margins, siso_margins
from softarm_fmu.analysis.operating import loop_model, operating_point_at
from softarm_fmu.analysis.report import configuration_sweep, loop_margins, tau_sweep, tau_tolerance
from softarm_fmu.controller.gains import Gains
from softarm_fmu.variables import Q_START_DEFAULT, TAU_DEFAULT

REQ = dict(gm_db=6.0, pm_deg=45.0, delay_samples=2.0)


@pytest.fixture(scope="module")
def model(fmu_paths):
    f = fmu_paths[2]
    op = operating_point_at(f, Q_START_DEFAULT)
    return loop_model(f, op, Gains(), with_targets=False)


def test_plant_has_the_default_actuator_dynamics(model) -> None:
    assert np.allclose(model.plant.tau, TAU_DEFAULT, rtol=0, atol=0)
    assert np.allclose(np.diag(model.plant.Ad), np.exp(-model.plant.dt / np.array(TAU_DEFAULT)), rtol=1e-13)
    assert model.plant.dt == Gains().dt


def test_defaults_meet_the_margins(model) -> None:
    lm = loop_margins(model.plant, model.pd, model.ns, n_freq=2000)
    for key in ("pd_worst", "ns_worst"):
        m = lm[key]
        assert m.stable
        assert m.gm_db >= REQ["gm_db"]
        assert m.pm_deg >= REQ["pm_deg"]
        assert m.delay_margin_samples >= REQ["delay_samples"]
    for m in lm["axes"] + lm["dirs"]:
        assert m.meets(**REQ)
    assert lm["pd_mimo"].stable and lm["ns_mimo"].stable
    assert closed_loop_matrix(model.plant, model.pd, model.ns).max_pole_abs < 1.0


def test_defaults_meet_the_margins_at_other_configurations(fmu_paths, model) -> None:
    rng = np.random.default_rng(2)
    qmin, qmax = np.array([-1, -1, 0, 0, 0, 1e5]), np.array([1, 1, 5, 5, 5, 2.5e5])
    configs = [("tendon 3", np.array([0, 0, 0.5, 0.5, 4.0, 1.2e5])),
               ("tendon 1, high p", np.array([0.1, -0.1, 4.5, 0.2, 0.2, 2.4e5]))]
    configs += [(f"random {i}", qmin + (0.05 + 0.9 * rng.random(6)) * (qmax - qmin)) for i in range(3)]
    for r in configuration_sweep(fmu_paths[2], model, configs):
        assert r["pd"]["meets_requirement"], r
        assert r["nullspace"]["meets_requirement"], r
        assert r["combined_stable"], r


def test_gain_margin_of_the_fmu_loops_is_the_jury_limit(model) -> None:
    """On the FMU-derived loops: GM equals the root-locus limit of the MIMO loop and, to the
    (small) coupling of the two loops through unequal lags, of the full contract recursion."""
    P, pd, ns = model.plant, model.pd, model.ns
    gm_pd = min(siso_margins(pd_loop_axis(P, pd, i)).gm for i in range(3))
    assert mimo_margins(pd_loop(P, pd)).critical_gain == pytest.approx(gm_pd, rel=1e-6)
    k_pd = critical_gain(lambda k: closed_loop_matrix(P, pd.scaled(k), ns).max_pole_abs)
    assert k_pd == pytest.approx(gm_pd, rel=1e-3)
    gm_ns = min(siso_margins(null_loop_direction(P, ns, i)).gm for i in range(3))
    assert mimo_margins(null_loop(P, ns)).critical_gain == pytest.approx(gm_ns, rel=1e-6)
    k_ns = critical_gain(lambda k: closed_loop_matrix(P, pd, ns.scaled(k)).max_pole_abs)
    assert k_ns == pytest.approx(gm_ns, rel=1e-3)
    # Jury / Schur-Cohn on the characteristic polynomial of the FMU-derived SISO loop
    L = ct.tf(pd_loop_axis(P, pd, 0))
    num, den = np.atleast_1d(np.squeeze(L.num[0][0])), np.atleast_1d(np.squeeze(L.den[0][0]))
    num = np.pad(num, (len(den) - len(num), 0))
    assert schur_cohn_stable(den + 0.999 * gm_pd * num)
    assert not schur_cohn_stable(den + 1.001 * gm_pd * num)


def schur_cohn_stable(p: np.ndarray) -> bool:
    """All roots of ``p`` inside the unit circle (Schur-Cohn recursion, as in test_analysis_margins)."""
    p = np.trim_zeros(np.asarray(p, float), "f")
    while len(p) > 1:
        k = p[-1] / p[0]
        if abs(k) >= 1.0:
            return False
        p = (p - k * p[::-1])[:-1]
    return True


def test_margins_fall_as_the_time_constants_grow(model) -> None:
    scales = [0.5, 1.0, 2.0, 4.0, 8.0]
    sw = tau_sweep(model, scales)
    for loop in ("pd", "nullspace"):
        for key in ("gm_db", "pm_deg", "delay_margin_samples"):
            vals = [r[key] for r in sw[loop]]
            assert all(b < a for a, b in zip(vals, vals[1:])), (loop, key, vals)
    tol = tau_tolerance(model, rtol=0.01)
    s = tol["max_common_scale"]
    assert math.isfinite(s) and s > 2.0  # the defaults tolerate at least twice slower actuators
    ok = tau_sweep(model, [s])
    bad = tau_sweep(model, [s * 1.02])
    assert ok["pd"][0]["meets_requirement"] and ok["nullspace"][0]["meets_requirement"]
    assert not (bad["pd"][0]["meets_requirement"] and bad["nullspace"][0]["meets_requirement"])

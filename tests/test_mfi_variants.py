"""The sensitivity variants of the MFI field: a unit current and the author's head-on rule.

``mfi_current="unit"`` is checked against a fine numerical integration of eq. 13 with the
current normalised (SciPy ``solve_ivp``, obstacle point fixed); ``head_on="author"``
against its definition (reuse of the last current, no field before one exists).  The
defaults are the project's behaviour (``tests/test_tip_mode_unchanged.py`` holds them
bit for bit).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softarm_fmu.controller import avoidance as A
from softarm_fmu.controller.core import Controller, PlantInfo
from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.errors import ParameterError
from softarm_fmu.world.scenario import load_scenario

RNG = np.random.default_rng(11)
C, R_L, DT = 1.5, 0.04, 0.02


def _unit_F_o(r_o: np.ndarray, xdot: np.ndarray) -> np.ndarray:
    v = np.linalg.norm(xdot)
    l_a = xdot / v
    l_o = l_a - (l_a @ r_o) * r_o / (r_o @ r_o)
    l_o /= np.linalg.norm(l_o)  # the author's code: a unit current
    return C * np.cross(l_a, np.cross(l_o, l_a)) * v / np.linalg.norm(r_o)


def test_unit_current_turn_is_the_exact_solution_of_its_field() -> None:
    n = 0
    for rd, vd in zip(*(v / np.linalg.norm(v, axis=1, keepdims=True) for v in RNG.normal(size=(2, 40, 3)))):
        r_o, xdot = 0.025 * rd, 0.025 * vd
        s = vd @ rd
        if s <= 0 or np.linalg.norm(vd - s * rd) < 0.2:
            continue
        n += 1
        got = np.array(A.mfi_turn(r_o, xdot, (1, 0, 0), C, R_L, DT, current="unit"))
        ref = solve_ivp(lambda t, x: _unit_F_o(r_o, x), (0, DT), xdot, rtol=1e-12, atol=1e-15).y[:, -1]
        np.testing.assert_allclose(got, ref, atol=1e-10)
        # the unit current turns faster than eq. 12's (|l_o| = cos d < 1)
        eq12 = np.array(A.mfi_turn(r_o, xdot, (1, 0, 0), C, R_L, DT))
        assert got @ rd < eq12 @ rd
    assert n > 5


def test_author_head_on_rule_reuses_the_last_current_and_has_none_before() -> None:
    r_o = np.array([0.03, 0.0, 0.0])
    head_on = (0.025, 0.0, 0.0)
    mem = A.CurrentMemory()
    # straight at the surface with no current yet: no field at all (the project's cone turns)
    assert A.mfi_turn(r_o, head_on, (0.2, 0, 0), C, R_L, DT, head_on="author", memory=mem) == head_on
    assert mem.last is None
    assert A.mfi_turn(r_o, head_on, (0.2, 0.05, 0), C, R_L, DT) != head_on
    # an oblique approach stores eq. 12's current; the next head-on step turns along it
    oblique = 0.025 * np.array([0.8, 0.6, 0.0])
    a = A.mfi_turn(r_o, oblique, (0.2, 0, 0), C, R_L, DT, head_on="author", memory=mem)
    np.testing.assert_allclose(a, A.mfi_turn(r_o, oblique, (0.2, 0, 0), C, R_L, DT, head_on="author",
                                              memory=A.CurrentMemory()), rtol=0, atol=0)
    np.testing.assert_allclose(mem.last, (0.0, 0.6, 0.0), atol=1e-15)
    b = np.array(A.mfi_turn(r_o, head_on, (0.2, 0, 0), C, R_L, DT, head_on="author", memory=mem))
    assert b[1] > 0 and np.linalg.norm(b) == pytest.approx(0.025, rel=1e-12)


def test_bad_variant_names_are_parameter_errors() -> None:
    r_o, x = (0.03, 0.0, 0.0), (0.02, 0.01, 0.0)
    with pytest.raises(ParameterError, match="mfi current"):
        A.mfi_turn(r_o, x, (1, 0, 0), C, R_L, DT, current="Unit")
    with pytest.raises(ParameterError, match="head-on rule"):
        A.mfi_turn(r_o, x, (1, 0, 0), C, R_L, DT, head_on="paper", memory=A.CurrentMemory())
    with pytest.raises(ParameterError, match="CurrentMemory"):
        A.mfi_turn(r_o, x, (1, 0, 0), C, R_L, DT, head_on="author")
    sc = load_scenario("fig5")
    g = Gains()
    for kw in ({"mfi_current": "normalised"}, {"head_on": "paper"}):
        with pytest.raises(ParameterError, match="mfi_current"):
            Controller(g, PlantInfo(), sc.goals, Sensor(sc.obstacles, g.r_l), **kw)


def test_the_controller_passes_the_variants_to_the_tip_field() -> None:
    """fig5's tip heading straight at the plate: the project's rule turns it, the author's rule
    leaves it as if nothing were there (no current has existed yet)."""
    sc = load_scenario("fig5")
    g = Gains()
    plate = np.asarray(sc.obstacles[0].center)
    x = np.array([plate[0] - 0.03, 0.0, sc.goals[0].position[2]])  # 30 mm in front, goal straight behind
    J = np.zeros((3, 6))
    J[0, 0] = J[1, 1] = J[2, 5] = 1.0

    def first_step(obstacles: list, **kw: str) -> np.ndarray:
        c = Controller(g, PlantInfo(), sc.goals, Sensor(obstacles, g.r_l), **kw)
        c._xdot = [g.v_d, 0.0, 0.0]
        c.step(np.array([0, 0, 0.5, 0.5, 0.5, 1.2e5]), x, J, 0.0)
        return c.xdot

    free = first_step([])
    assert free[1] == free[2] == 0.0
    assert np.linalg.norm(first_step(sc.obstacles) - free) > 1e-4
    for current in ("eq12", "unit"):
        np.testing.assert_array_equal(first_step(sc.obstacles, head_on="author", mfi_current=current), free)
    np.testing.assert_array_equal(first_step(sc.obstacles, mfi_current="eq12"), first_step(sc.obstacles))

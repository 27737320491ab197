"""Scenario files and gain overrides: valid input loads, bad input names file, key and value."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.errors import ParameterError, ScenarioError
from softarm_fmu.controller.gains import OVERRIDE_NAMES, Gains, gains_from_overrides
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere
from softarm_fmu.world.scenario import BUILTIN, load_scenario, parse_scenario

sys.path.insert(0, str(Path(__file__).parent))
import reference_model as ref  # noqa: E402

GOOD = """
name = "t"
duration = 12.5
[start]
q = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]
[[goals]]
position = [0.2, 0.0, 0.12]
[[goals]]
position = [0.1, 0.1, 0.1]
tolerance = 0.004
[[obstacles]]
type = "sphere"
center = [0.1, 0.0, 0.12]
radius = 0.02
[[obstacles]]
type = "rectangle"
center = [0.15, 0.0, 0.1]
u = [0.0, 1.0, 0.0]
v = [0.0, 0.0, 1.0]
size = [0.1, 0.05]
[[obstacles]]
type = "box"
center = [0.3, 0.0, 0.05]
size = [0.02, 0.03, 0.04]
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_good_file_loads(tmp_path):
    sc = load_scenario(_write(tmp_path, GOOD))
    assert sc.name == "t" and sc.duration == 12.5
    np.testing.assert_array_equal(sc.q_start, [0, 0, 0.5, 0.5, 0.5, 1.2e5])
    assert [g.tolerance for g in sc.goals] == [0.002, 0.004]
    np.testing.assert_array_equal(sc.goals[1].position, [0.1, 0.1, 0.1])
    assert [type(o) for o in sc.obstacles] == [Sphere, Rectangle, Box]
    assert sc.obstacles[1].size.tolist() == [0.1, 0.05]
    assert sc.source == tmp_path / "s.toml"


def test_start_is_optional(tmp_path):
    text = GOOD.replace("[start]\nq = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]\n", "")
    sc = load_scenario(_write(tmp_path, text))
    np.testing.assert_array_equal(sc.q_start, [0, 0, 0.5, 0.5, 0.5, 1.2e5])


BAD = [
    ('name = "t"', 'name = 3', "name", "3"),
    ("duration = 12.5", "duration = -1.0", "duration", "-1.0"),
    ("duration = 12.5", 'duration = "long"', "duration", "'long'"),
    ("q = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]", "q = [0.0, 0.5]", "start.q", "[0.0, 0.5]"),
    ("position = [0.2, 0.0, 0.12]", "position = [0.2, 0.0]", "goals[0].position", "[0.2, 0.0]"),
    ("tolerance = 0.004", "tolerance = 0.0", "goals[1].tolerance", "0.0"),
    ("radius = 0.02", "radius = -0.02", "obstacles[0].radius", "-0.02"),
    ('type = "box"', 'type = "cone"', "obstacles[2].type", "'cone'"),
    ("u = [0.0, 1.0, 0.0]", "u = [0.0, 2.0, 0.0]", "obstacles[1].u", "[0.0, 2.0, 0.0]"),
    ("v = [0.0, 0.0, 1.0]", "v = [0.0, 1.0, 0.0]", "obstacles[1].v", "[0.0, 1.0, 0.0]"),
    ("size = [0.1, 0.05]", "size = [0.1, 0.05, 0.3]", "obstacles[1].size", "[0.1, 0.05, 0.3]"),
    ("size = [0.02, 0.03, 0.04]", "size = [0.02, 0.0, 0.04]", "obstacles[2].size", "[0.02, 0.0, 0.04]"),
    ("radius = 0.02", "radius = 0.02\ncolour = 'red'", "obstacles[0].colour", "'red'"),
    ('name = "t"', 'name = "t"\nduraton = 3.0', "duraton", "3.0"),
]


@pytest.mark.parametrize("old,new,key,value", BAD, ids=[b[2] for b in BAD])
def test_bad_values_name_file_key_and_value(tmp_path, old, new, key, value):
    assert old in GOOD
    p = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert str(p) in msg and key in msg and value in msg, msg


def test_missing_keys(tmp_path):
    p = _write(tmp_path, GOOD.replace("duration = 12.5\n", ""))
    with pytest.raises(ScenarioError, match=r"s\.toml.*missing key 'duration'"):
        load_scenario(p)
    p = _write(tmp_path, GOOD.replace("radius = 0.02\n", ""))
    with pytest.raises(ScenarioError, match=r"missing key 'obstacles\[0\]\.radius'"):
        load_scenario(p)
    p = _write(tmp_path, 'name = "t"\nduration = 1.0\n')
    with pytest.raises(ScenarioError, match="goals"):
        load_scenario(p)


def test_goal_inside_an_obstacle_is_rejected(tmp_path):
    p = _write(tmp_path, GOOD.replace("position = [0.2, 0.0, 0.12]", "position = [0.1, 0.0, 0.125]"))
    with pytest.raises(ScenarioError, match=r"goals\[0\]\.position.*obstacles\[0\]"):
        load_scenario(p)


def test_syntax_errors_and_missing_files(tmp_path):
    p = _write(tmp_path, "name = \n")
    with pytest.raises(ScenarioError, match="not valid TOML") as e:
        load_scenario(p)
    assert str(p) in str(e.value)
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="fig5, fig6, fig7"):
        load_scenario("fig99")


def test_parse_scenario_from_a_dict():
    sc = parse_scenario({"name": "d", "duration": 1.0, "goals": [{"position": [0, 0, 0.1]}]})
    assert sc.source is None and sc.obstacles == []


# ------------------------------------------------------- built-in scenarios
@pytest.mark.parametrize("name", BUILTIN)
def test_builtins_load_and_are_consistent(name):
    sc = load_scenario(name)
    assert sc.name == name and sc.source.name == f"{name}.toml"
    lo, hi = np.array([-1, -1, 0, 0, 0, 1e5]), np.array([1, 1, 5, 5, 5, 2.5e5])
    assert np.all(sc.q_start >= lo) and np.all(sc.q_start <= hi)
    assert sc.q_start[2] == sc.q_start[3] == sc.q_start[4]  # start straight (equal tensions)
    tip0 = ref.tip_position(sc.q_start)
    for ob in sc.obstacles:
        assert float(ob.signed_distance(tip0)) > 0.04  # nothing sensed at the start
        for g in sc.goals:
            assert float(ob.signed_distance(g.position)) > 0.04  # goals clear of the sensor range


def test_fig5_goal_is_straight_behind_the_middle_of_one_plate_at_the_start_height():
    sc = load_scenario("fig5")
    (plate,) = sc.obstacles
    assert isinstance(plate, Rectangle)
    tip0 = ref.tip_position(sc.q_start)
    g = sc.goals[0].position
    assert g[2] == pytest.approx(tip0[2], abs=1e-12)   # same height as the start tip
    # the straight line tip -> goal hits the plate perpendicularly, in the middle of its width
    n = plate.normal
    assert abs(abs(n @ (g - tip0)) / np.linalg.norm(g - tip0) - 1) < 1e-12
    t = (plate.center - tip0) @ n / ((g - tip0) @ n)
    hit = tip0 + t * (g - tip0)
    assert 0 < t < 1
    assert abs((hit - plate.center) @ plate.u) < 1e-15
    assert abs((hit - plate.center) @ plate.v) < plate.size[1] / 2 - 0.1
    # spans the whole vertical reach of the tip (about 0.3 m at most)
    assert plate.center[2] - plate.size[1] / 2 <= 0.0 and plate.center[2] + plate.size[1] / 2 > 0.34


def test_fig6_and_fig7_have_the_required_content():
    s6, s7 = load_scenario("fig6"), load_scenario("fig7")
    kinds6 = {type(o) for o in s6.obstacles}
    assert {Rectangle, Sphere} <= kinds6 and len(s6.obstacles) >= 3 and len(s6.goals) == 1
    assert len(s7.goals) >= 3 and len(s7.obstacles) >= 4


# ------------------------------------------------------------ gain overrides
def test_gain_defaults_hold_table1():
    g = Gains()
    assert (g.K_omega, g.K_v, g.c, g.v_d, g.r_gl, g.r_l, g.dt) == (10.0, 50.0, 1.5, 0.025, 0.05, 0.04, 0.02)


def test_gain_overrides_by_cli_name():
    g = gains_from_overrides({"lambda": 0.0, "K_P": "7.5", "c_e": 1e-5})
    assert g.lambda_ == 0.0 and g.K_P == 7.5 and g.c_e == 1e-5
    assert g.K_D == Gains().K_D
    assert set(OVERRIDE_NAMES) == {"K_omega", "K_v", "c", "v_d", "r_gl", "r_l", "K_P", "K_D",
                                   "K_Pz", "K_Dz", "lambda", "c_e", "dt"}
    base = Gains(K_P=1.0)
    assert gains_from_overrides({}, base) == base


@pytest.mark.parametrize("overrides,match", [
    ({"K_Q": 1.0}, "unknown controller gain 'K_Q'"),
    ({"lambda_": 1.0}, "unknown controller gain 'lambda_'"),
    ({"dt": 0.0}, "dt must be > 0, got 0.0"),
    ({"v_d": -1.0}, "v_d must be > 0"),
    ({"K_P": -2.0}, "K_P must be >= 0, got -2.0"),
    ({"lambda": -1.0}, "lambda must be >= 0"),
    ({"c": "abc"}, "c must be a number, got 'abc'"),
    ({"K_D": float("nan")}, "K_D must be finite"),
    ({"r_l": True}, "r_l must be a number"),
])
def test_bad_gain_overrides_name_the_gain_and_value(overrides, match):
    with pytest.raises(ParameterError, match=match):
        gains_from_overrides(overrides)

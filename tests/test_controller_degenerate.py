"""The whole controller: its step order, and the degenerate cases.

Unit part: one :meth:`Controller.step` recomputed by hand from the paper's
equations (NumPy pseudo-inverse, eq. 10-18 written out), zero initial
velocity, a goal at the start, heading straight at a surface, goal switching.

Closed-loop part (through the SoftArm FMU, a few seconds each): fig5 (tip
heading straight at a plate with the goal directly behind it), a goal out of
reach, a goal exactly at the start -- no exception, and the outcome the
metrics report.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.controller.core import WINDUP_MARGIN, Controller, PlantInfo
from softarm_fmu.errors import ParameterError
from softarm_fmu.controller.gains import Gains
from softarm_fmu.controller.navigation import geometric_force, speed_force
from softarm_fmu.world.obstacles import Rectangle, Sphere
from softarm_fmu.controller.redundancy import target_bounds, targets
from softarm_fmu.world.scenario import Goal, Scenario
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.variables import Q_START_DEFAULT

sys.path.insert(0, str(Path(__file__).parent))
import reference_model as ref  # noqa: E402

Q0 = np.array(Q_START_DEFAULT)
X0 = ref.tip_position(Q0)
PLANT = PlantInfo()
S = PLANT.q_max - PLANT.q_min


def _ctrl(goals, obstacles=(), kind="mfi", gains=Gains()):
    c = Controller(gains, PLANT, [Goal(np.array(g, float)) for g in goals], Sensor(list(obstacles), gains.r_l),
                   kind=kind)
    c.reset(Q0, X0)
    return c


def _measure(q):
    k = ref.kinematics(q)
    return k["x_tip"], ref.jacobian_complex_step(q), float(k["kappa"])


def test_one_step_follows_the_documented_order():
    g = Gains()
    goal = np.array([0.2, 0.05, 0.13])
    c = _ctrl([goal])
    q = Q0.copy()
    # a few steps of an ideal plant, then check one step by hand
    for _ in range(5):
        x, J, kap = _measure(q)
        q = c.step(q, x, J, kap)
    xdot, z, q_cmd = c.xdot, c.z, c.q_cmd
    x, J, kap = _measure(q)
    out = c.step(q, x, J, kap)
    # (1)-(3): r_g measured, F = F_gc + F_v (no obstacle), xdot <- xdot + F dt
    r_g = goal - x
    F = np.add(geometric_force(r_g, xdot, g.K_omega, g.r_ref), speed_force(r_g, xdot, g.K_v, g.v_d))
    xdot_ref = xdot + F * g.dt
    np.testing.assert_allclose(c.xdot, xdot_ref, atol=1e-15)
    # (4): qdot = J+ xdot + lambda (I - J+ J) z, J+ = S (J S)+
    Jp = np.diag(S) @ np.linalg.pinv(J @ np.diag(S))
    qdot_ref = Jp @ xdot_ref + g.lambda_ * (np.eye(6) - Jp @ J) @ z
    np.testing.assert_allclose(c.qdot / S, qdot_ref / S, rtol=1e-9, atol=1e-12)  # in range fractions
    # (5): zdot = -K_Pz (q - q_T) - K_Dz qdot ; z <- qdot + zdot dt (q measured)
    lo, hi = target_bounds(PLANT.q_min, PLANT.q_max)
    q_T = np.array(targets(q.tolist(), goal.tolist(), kap, r=PLANT.r, E=PLANT.E, p0=PLANT.p0, l0=PLANT.l0,
                           f_min=g.f_min, f_max=g.f_max, lo=lo, hi=hi, p_cmd=float(q_cmd[5])))
    np.testing.assert_allclose(c.q_target, q_T, rtol=1e-12)
    z_ref = qdot_ref + (-g.K_Pz * (q - q_T) - g.K_Dz * qdot_ref) * g.dt
    np.testing.assert_allclose(c.z / S, z_ref / S, rtol=1e-9, atol=1e-12)
    # (6): q_cmd <- q_cmd + qdot dt
    np.testing.assert_allclose(out / S, (q_cmd + qdot_ref * g.dt) / S, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(J @ c.qdot, c.xdot, atol=1e-12)


def test_zero_initial_velocity_starts_straight_towards_the_goal():
    goal = np.array([0.15, -0.1, 0.14])
    c = _ctrl([goal])
    x, J, kap = _measure(Q0)
    c.step(Q0, x, J, kap)
    r_g = goal - x
    # eq. 10 with |v| = 0: d = r_g/|r_g|; K_v dt = 1 gives |xdot| = v_d at once
    np.testing.assert_allclose(c.xdot, Gains().v_d * r_g / np.linalg.norm(r_g), atol=1e-15)
    assert c.last_r_o is None


def test_goal_exactly_at_the_start_is_reached_at_time_zero_and_held():
    c = _ctrl([X0])
    q = Q0.copy()
    x, J, kap = _measure(q)
    q = c.step(q, x, J, kap)
    assert c.goals_reached_at == [0.0] and c.done and c.goal_index == 0
    for _ in range(200):  # ideal plant: the PD stop keeps the tip there while the null space moves
        x, J, kap = _measure(q)
        q = c.step(q, x, J, kap)
    assert np.linalg.norm(ref.tip_position(q) - X0) < 1e-3
    assert np.all(np.isfinite(q))


def test_heading_straight_at_a_surface_turns_away():
    wall = Rectangle([0.07, 0.0, X0[2]], [0, 1.0, 0], [0, 0, 1.0], [0.2, 0.2])
    goal = np.array([0.2, 0.0, X0[2]])  # straight behind the wall
    c = _ctrl([goal], [wall])
    q = Q0.copy()
    first = None
    for k in range(150):
        x, J, kap = _measure(q)
        q = c.step(q, x, J, kap)
        if c.last_r_o is not None and first is None:
            first = k
            # eq. 12 gives no current here; the fixed perpendicular e_z x r_o = +y takes over
            assert c.xdot[1] > 0
            assert np.linalg.norm(c.xdot) == pytest.approx(Gains().v_d, rel=1e-9)
    assert first is not None
    tips = ref.tip_position(q)
    assert wall.signed_distance(tips) > 0.015


def test_goals_switch_in_order_and_xdot_restarts_from_rest():
    g1 = X0 + np.array([0.0, 0.0, 0.0])
    g2 = X0 + np.array([0.05, 0.0, 0.0])
    c = _ctrl([g1, g2])
    x, J, kap = _measure(Q0)
    c.step(Q0, x, J, kap)
    assert c.goals_reached_at[0] == 0.0 and c.goal_index == 1 and not c.done
    # switched before the force: the first step towards goal 2 starts from rest (eq. 10, d = r_g/|r_g|)
    np.testing.assert_allclose(c.xdot, [Gains().v_d, 0, 0], atol=1e-15)


def test_goal_is_not_reached_while_passing_through_fast():
    goal = X0 + np.array([0.001, 0, 0])
    c = _ctrl([goal])
    c._xdot = [0.025, 0.0, 0.0]  # passing through at v_d
    x, J, kap = _measure(Q0)
    c.step(Q0, x, J, kap)
    assert c.goals_reached_at == [None]


def test_set_points_are_bounded_for_an_unreachable_goal():
    c = _ctrl([np.array([0.0, 0.0, 2.0])])  # 2 m up: far beyond the longest arm
    q = Q0.copy()
    for _ in range(1500):
        x, J, kap = _measure(np.clip(q, PLANT.q_min, PLANT.q_max))  # the plant clamps
        q = c.step(np.clip(q, PLANT.q_min, PLANT.q_max), x, J, kap)
        assert np.all(np.isfinite(q))
    assert c.goals_reached_at == [None] and not c.done
    assert np.all(q <= PLANT.q_max + WINDUP_MARGIN * S * (1 + 1e-12))
    assert np.all(q >= PLANT.q_min - WINDUP_MARGIN * S * (1 + 1e-12))
    assert q[5] > PLANT.q_max[5]  # the pressure request is visibly beyond the range


def test_invalid_construction():
    with pytest.raises(ParameterError, match="kind"):
        Controller(Gains(), PLANT, [Goal(np.zeros(3))], Sensor([], 0.04), kind="apf")
    with pytest.raises(ParameterError, match="at least one goal"):
        Controller(Gains(), PLANT, [], Sensor([], 0.04))
    with pytest.raises(ParameterError, match="q_min < q_max"):
        PlantInfo(q_min=np.zeros(6), q_max=np.zeros(6))
    c = _ctrl([X0])
    with pytest.raises(ParameterError, match="6 entries"):
        c.reset(np.zeros(5), X0)


def test_efp_kind_uses_the_repulsive_field():
    wall = Rectangle([0.07, 0.0, X0[2]], [0, 1.0, 0], [0, 0, 1.0], [0.2, 0.2])
    c = _ctrl([np.array([0.2, 0.0, X0[2]])], [wall], kind="efp")
    q = Q0.copy()
    for _ in range(150):
        x, J, kap = _measure(q)
        q = c.step(q, x, J, kap)
    # in front of the wall the commanded approach speed has dropped (the baseline brakes)
    assert c.xdot[0] < 0.5 * Gains().v_d
    assert wall.signed_distance(ref.tip_position(q)) > 0.015


# ----------------------------------------------------------- closed loop (FMU)
def _run(fmu_paths, scenario, kind="mfi", params=None, ideal=False, fmi=2):
    from softarm_fmu.sim.run import execute

    return execute(scenario, kind, fmi, params or [], ideal, fmu=fmu_paths[fmi]).metrics


@pytest.mark.parametrize("ideal", [False, True], ids=["lag", "ideal"])
def test_fig5_heading_at_a_plate_with_the_goal_behind_it(fmu_paths, ideal):
    m = _run(fmu_paths, "fig5", "mfi", ideal=ideal)
    assert m["goals_reached"] == 1 and not m["collision"] and not m["stalled"]
    assert m["min_body_clearance_m"] > 0 and m["actuator_saturation_s"] == 0
    e = _run(fmu_paths, "fig5", "efp", ideal=ideal)
    assert e["goals_reached"] == 0 and e["stalled"]


def test_goal_out_of_reach_runs_to_the_end_without_exception(fmu_paths):
    sc = Scenario("far", 6.0, Q0.copy(), [Goal(np.array([0.05, 0.0, 0.6]))], [])
    m = _run(fmu_paths, sc)
    assert m["goals_reached"] == 0 and m["time_to_goals_s"] == [None]
    assert m["final_error_m"] > 0.2
    assert m["steps"] == 300 and math.isfinite(m["final_error_m"])


def test_goal_beyond_the_base_range_runs_to_the_end_without_exception(fmu_paths):
    sc = Scenario("wide", 4.0, Q0.copy(), [Goal(np.array([1.5, 0.0, 0.12]))],
                  [Sphere(np.array([0.05, 0.0, 0.12]), 0.01)])
    m = _run(fmu_paths, sc, "efp")
    assert m["goals_reached"] == 0 and m["steps"] == 200


def test_goal_exactly_at_the_start_through_the_fmu(fmu_paths):
    sc = Scenario("here", 3.0, Q0.copy(), [Goal(X0.copy())], [])
    m = _run(fmu_paths, sc)
    assert m["goals_reached"] == 1 and m["time_to_goals_s"] == [0.0]
    assert m["final_error_m"] < 2e-3


def test_clearance_radius_defaults_to_the_arm_radius_and_is_validated():
    assert _ctrl([X0]).clearance_radius == PLANT.r
    c = Controller(Gains(), PLANT, [Goal(X0)], Sensor([], 0.04), clearance_radius=0.0)
    assert c.clearance_radius == 0.0
    for bad in (-0.001, 0.04, float("nan")):
        with pytest.raises(ParameterError, match="clearance radius"):
            Controller(Gains(), PLANT, [Goal(X0)], Sensor([], 0.04), clearance_radius=bad)


@pytest.mark.parametrize("kind", ["mfi", "efp"])
def test_one_step_near_an_obstacle_uses_the_tube_clearance(kind):
    sphere = Sphere([0.05, 0.01, X0[2]], 0.02)
    goal = np.array([0.2, 0.0, X0[2]])
    g = Gains()
    c = _ctrl([goal], [sphere], kind=kind)
    q = Q0.copy()
    for _ in range(20):  # accelerate towards the sphere until it is sensed
        x, J, kap = _measure(q)
        xdot0 = c.xdot
        q = c.step(q, x, J, kap)
        if c.last_r_o is not None:
            break
    r_o = c.last_r_o
    assert r_o is not None
    r_g = goal - x
    xd = xdot0 + np.add(geometric_force(r_g, xdot0, g.K_omega, g.r_ref),
                        speed_force(r_g, xdot0, g.K_v, g.v_d)) * g.dt
    rho = np.linalg.norm(r_o)
    d = (rho - PLANT.r) * g.r_l / (g.r_l - PLANT.r)  # the tube's clearance, scaled to the range
    if kind == "mfi":
        # exact turn: tan of the angle to the tangent plane shrinks by exp(-c dt / d)
        n = r_o / rho
        s0 = xd @ n / np.linalg.norm(xd)
        s1 = c.xdot @ n / np.linalg.norm(c.xdot)
        t0, t1 = s0 / np.sqrt(1 - s0 ** 2), s1 / np.sqrt(1 - s1 ** 2)
        assert t1 == pytest.approx(t0 * np.exp(-g.c * g.dt / d), rel=1e-9)
        assert np.linalg.norm(c.xdot) == pytest.approx(np.linalg.norm(xd), rel=1e-12)
    else:
        F = -g.c_e * (1 / d - 1 / g.r_l) / d ** 2 * r_o / rho
        np.testing.assert_allclose(c.xdot, xd + F * g.dt, rtol=1e-12, atol=1e-15)


#: Bench environment paper seed 11 (rounded to 0.1 mm): a floor-standing wall and a hanging plate.
#: With the paper's point-tip fields the MFI tip passed the plate 12.5 mm away, less than the
#: arm radius, and the tube's end touched it.
SEED11 = Scenario(
    "bench-paper-11", 31.0, np.array(Q_START_DEFAULT, float), [Goal(np.array([-0.1450, -0.1517, 0.1221]))],
    [Rectangle([-0.0546, -0.0419, 0.2], [0.3504, -0.9366, 0.0], [0, 0, 1.0], [0.0730, 0.4]),
     Rectangle([-0.0856, -0.1093, 0.1491], [0.9666, -0.2565, 0.0], [0, 0, 1.0], [0.0723, 0.0821])])


def _seed11(fmu_paths, kind, radius):
    from softarm_fmu.sim.run import execute

    def make(p):
        info = PlantInfo(r=p.r, E=p.E, p0=p.p0, l0=p.l0, q_min=np.array(p.q_min), q_max=np.array(p.q_max))
        g = Gains()
        return Controller(g, info, SEED11.goals, Sensor(SEED11.obstacles, g.r_l), kind=kind,
                          clearance_radius=radius)

    o = execute(SEED11, kind, 2, None, False, fmu=fmu_paths[2], make_controller=make)
    x = np.asarray(o.result.rec.x_tip)
    body = np.asarray(o.result.rec.body)
    tip = min(float(np.min(ob.signed_distance(x))) for ob in SEED11.obstacles)
    shaft = min(float(np.min(ob.signed_distance(body.reshape(-1, 3)))) for ob in SEED11.obstacles)
    return o.metrics, tip, shaft - PLANT.r


@pytest.mark.parametrize("kind", ["mfi", "efp"])
def test_the_tube_clearance_keeps_the_body_off_a_plate_the_point_tip_touches(fmu_paths, kind):
    m, tip, body = _seed11(fmu_paths, kind, None)  # default: the arm's radius
    assert m["goals_reached"] == 1 and not m["collision"]
    assert tip >= PLANT.r and body > 0.0
    if kind == "mfi":
        m0, tip0, body0 = _seed11(fmu_paths, kind, 0.0)  # the paper's point tip
        assert m0["goals_reached"] == 1
        assert tip0 < PLANT.r and body0 < 0.0 and m0["collision"]


def test_tendon_target_follows_a_pressure_set_point_below_its_range():
    """A set-point below the pressure target range raises the tendon target by A (p_lo - p_cmd) / 3."""
    g = Gains()
    goal = np.array([0.1, 0.0, 0.05])
    c = _ctrl([goal])
    lo, hi = target_bounds(PLANT.q_min, PLANT.q_max)
    A = math.pi * PLANT.r ** 2
    for p_cmd in (lo[5] + 1.0, lo[5] - 5000.0, lo[5] - 50000.0):
        q = np.array([0.0, 0.0, 2.5, 2.5, 2.5, 1.0e5])
        c.reset(q, X0)
        c._q_cmd[5] = p_cmd  # the set-point sent before this step
        x, J, kap = _measure(q)
        c.step(q, x, J, kap)
        want = 0.5 * (g.f_min + g.f_max) + max(lo[5] - p_cmd, 0.0) * A / 3
        np.testing.assert_allclose(c.q_target[2:5], min(want, hi[2]), rtol=1e-12)


#: Bench environment paper seed 22 (rounded to 0.1 mm): a hanging plate whose lower edge the
#: arm passes below on its way to a low goal.  With the mid-value tendon target the pressure
#: set-point ran below p_min, the arm stayed at ~73.9 mm and the tube's end touched the plate.
SEED22 = Scenario(
    "bench-paper-22", 26.0, np.array(Q_START_DEFAULT, float), [Goal(np.array([0.1041, -0.1160, 0.0862]))],
    [Rectangle([0.0261, -0.0770, 0.1198], [0.4543, 0.8908, 0.0], [0, 0, 1.0], [0.1102, 0.0621])])


def _seed22(fmu_paths):
    from softarm_fmu.sim.run import execute

    o = execute(SEED22, "mfi", 2, None, False, fmu=fmu_paths[2])
    body = np.asarray(o.result.rec.body)
    shaft = min(float(np.min(ob.signed_distance(body.reshape(-1, 3)))) for ob in SEED22.obstacles)
    return o.metrics, shaft - PLANT.r


def test_the_tendons_shorten_the_arm_below_the_length_floor_under_a_plate(fmu_paths, monkeypatch):
    import softarm_fmu.controller.redundancy as Rd

    m, body = _seed22(fmu_paths)
    assert m["goals_reached"] == 1 and not m["collision"] and body > 0.0
    floor = float(ref.arm_length(np.array([0, 0, 2.5, 2.5, 2.5, PLANT.q_min[5]]), ref.Plant()))
    assert m["length_min_m"] < floor - 0.005  # shorter than 2.5 N at p_min allow
    # the paper's mid-value target: the tube's end touches the plate
    monkeypatch.setattr(Rd, "tendon_target", lambda f_min, f_max, *a: 0.5 * (f_min + f_max))
    m0, body0 = _seed22(fmu_paths)
    assert m0["collision"] and body0 < 0.0 and m0["length_min_m"] > floor - 0.001

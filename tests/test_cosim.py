"""The co-simulation master (softarm_fmu.sim.cosim) with the SoftArm FMUs.

A tiny stand-in controller (resolved-rate control of the tip with a scaled
pseudo-inverse) keeps these tests independent of the navigation controller;
one test also runs the real controller through both FMI versions.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from softarm_fmu.sim.cosim import CosimResult, simulate
from softarm_fmu.errors import FMUError, ParameterError, RunIncomplete
from softarm_fmu.sim.cosim import ControllerBase
from softarm_fmu.variables import Q_START_DEFAULT

DT = 0.02
GOAL = np.array([0.04, 0.02, 0.11])


class StandIn(ControllerBase):
    """Resolved-rate tip control: xdot = clip(K (goal - x)), q_cmd += J+ xdot dt (scaled by the ranges)."""

    def __init__(self, plant, goal=GOAL, gain=1.0, vmax=0.03, nan_at=None, raise_at=None):
        self.goal = np.asarray(goal, dtype=float)
        self.S = np.diag(plant.q_max - plant.q_min)
        self.gain, self.vmax = gain, vmax
        self.nan_at, self.raise_at = nan_at, raise_at
        self.goal_index = 0
        self.goals_reached_at = [None]
        self.done = False
        self.xdot = np.zeros(3)
        self.last_r_o = None
        self.calls = 0

    def reset(self, q0, x_tip0):
        self.u = np.array(q0, dtype=float)

    def step(self, q, x_tip, J, kappa):
        self.calls += 1
        if self.raise_at is not None and self.calls >= self.raise_at:
            raise RuntimeError("stand-in controller failure")
        e = self.goal - x_tip
        v = self.gain * e
        n = np.linalg.norm(v)
        if n > self.vmax:
            v *= self.vmax / n
        self.xdot = v
        self.u = self.u + self.S @ np.linalg.pinv(J @ self.S) @ v * DT
        if np.linalg.norm(e) < 1e-3 and not self.done:
            self.done = True
            self.goals_reached_at[0] = self.calls * DT
            self.goal_index = 1
        out = self.u.copy()
        if self.nan_at is not None and self.calls >= self.nan_at:
            out[2] = math.nan
        return out


def _run(path, duration=2.0, params=None, **kw) -> CosimResult:
    ctrl_kw = {k: kw.pop(k) for k in ("nan_at", "raise_at", "goal") if k in kw}
    return simulate(path, Q_START_DEFAULT, duration, DT, lambda p: StandIn(p, **ctrl_kw), params, **kw)


@pytest.mark.parametrize("version", [2, 3])
def test_recording_is_complete_and_consistent(fmu_paths, version: int) -> None:
    res = _run(fmu_paths[version], duration=1.0, stop_when_done=False)
    rec = res.rec
    assert res.steps == 50 and rec.n == 51 and res.fmi_version == version
    np.testing.assert_allclose(rec.t, np.arange(51) * DT, rtol=0, atol=1e-15)
    assert res.sim_time_s == pytest.approx(1.0) and res.wall_time_s > 0
    # the tip is the last backbone sample: checks the offsets of the one-call reader
    np.testing.assert_allclose(rec.x_tip, rec.body[:, -1, :], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.q[0], Q_START_DEFAULT)
    assert np.all(np.isfinite(rec.q_cmd[:-1])) and np.all(np.isnan(rec.q_cmd[-1]))
    assert np.all(np.isfinite(rec.J)) and np.all(np.isfinite(rec.length))
    assert np.linalg.norm(rec.x_tip[-1] - GOAL) < np.linalg.norm(rec.x_tip[0] - GOAL)


def test_fmi2_and_fmi3_give_the_same_closed_loop(fmu_paths) -> None:
    a = _run(fmu_paths[2], duration=2.0, stop_when_done=False)
    b = _run(fmu_paths[3], duration=2.0, stop_when_done=False)
    for name in ("q", "q_cmd", "x_tip", "J", "kappa", "length", "body"):
        np.testing.assert_allclose(getattr(a.rec, name), getattr(b.rec, name), rtol=1e-12, atol=1e-15,
                                   err_msg=name)


def test_plant_parameters_reach_the_fmu(fmu_paths) -> None:
    """Ideal actuators without rate limit: the state is the clamped previous set-point."""
    res = _run(fmu_paths[2], duration=1.0, params={"tau": 0.0, "rate_max": 0.0}, stop_when_done=False)
    rec, p = res.rec, res.plant
    expect = np.clip(rec.q_cmd[:-1], p.q_min, p.q_max)
    np.testing.assert_allclose(rec.q[1:], expect, rtol=1e-15, atol=0)
    # with the default lag (tau > 0) the state trails the set-point instead
    lag = _run(fmu_paths[2], duration=1.0, stop_when_done=False)
    assert np.max(np.abs(lag.rec.q[1:, 0] - lag.rec.q_cmd[:-1, 0])) > 1e-6


def test_stop_when_done_holds_then_stops(fmu_paths) -> None:
    res = _run(fmu_paths[2], duration=20.0, hold_s=0.5)
    assert res.done and res.goals_reached_at[0] is not None
    t_reach = res.goals_reached_at[0]
    assert res.sim_time_s == pytest.approx(t_reach + 0.5 - DT, abs=1.5 * DT)
    assert res.steps < 1000


@pytest.mark.parametrize("version", [2, 3])
def test_non_finite_set_point_mid_run_raises_and_keeps_the_recording(fmu_paths, version: int) -> None:
    """The master stops a NaN set-point before it reaches the FMU and blames the controller
    (the FMU's own rejection of a NaN input is tested in test_fmu_errors)."""
    with pytest.raises(RunIncomplete) as ei:
        _run(fmu_paths[version], duration=2.0, nan_at=30, stop_when_done=False)
    exc = ei.value
    assert isinstance(exc.__cause__, ParameterError) and not isinstance(exc.__cause__, FMUError)
    assert "the controller produced a non-finite set-point q_cmd[3]" in str(exc.__cause__)
    res: CosimResult = exc.partial
    assert res.error is not None and "ParameterError" in res.error
    # 29 steps went through; sample 29 (t = 0.58 s) was read before the bad set-point
    assert res.steps == 29 and res.rec.n == 30
    assert np.all(np.isfinite(res.rec.x_tip)) and res.rec.t[-1] == pytest.approx(29 * DT)
    assert res.wall_time_s > 0


def test_controller_exception_keeps_the_recording(fmu_paths) -> None:
    with pytest.raises(RunIncomplete, match="stand-in") as ei:
        _run(fmu_paths[2], duration=2.0, raise_at=11, stop_when_done=False)
    assert isinstance(ei.value.__cause__, RuntimeError)
    res = ei.value.partial
    assert res.steps == 10 and res.rec.n == 11


def test_real_controller_through_fmi2_and_fmi3_gives_the_same_trajectory(fmu_paths) -> None:
    from softarm_fmu.sim.run import execute
    from softarm_fmu.world.scenario import load_scenario

    sc = dataclasses.replace(load_scenario("fig5"), duration=3.0)
    a = execute(sc, "mfi", fmu=fmu_paths[2], stop_when_done=False)
    b = execute(sc, "mfi", fmu=fmu_paths[3], stop_when_done=False)
    assert a.result.steps == b.result.steps == 150
    np.testing.assert_allclose(a.result.rec.x_tip, b.result.rec.x_tip, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.result.rec.q_cmd, b.result.rec.q_cmd, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(a.result.rec.x_tip[-1] - a.result.rec.x_tip[0]) > 0.01  # it moved

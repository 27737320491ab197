"""Model Exchange: ``saturated`` is a discrete variable and changes only at events.

FMI 2.0 section 2.2.7 / FMI 3.0 section 2.4.7: a discrete variable may change
only in Initialization Mode and Event Mode.  The FMU keeps ``saturated`` frozen
in Continuous-Time Mode and brings the importer to Event Mode at every change:

* time events at the predicted end of each rate-limited ramp (inputs held
  constant: ``t1 = (|u_c - q| - R tau) / R``, docs/model.md#kinematics and #actuator-dynamics);
* step events (``CompletedIntegratorStep`` returns ``enterEventMode``) when the
  pattern at an accepted point differs from the stored one (a state set by the
  importer, an input changed in Continuous-Time Mode).

The references are :mod:`reference_model` (closed-form actuator trajectory)
and the switching times computed here from it, independently of the FMU.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

import reference_model as ref
from fmu_harness import SoftArm, fmu_file, q_cmd_input, q_cmd_start_values  # noqa: F401 (fixture)
from softarm_fmu.variables import Q_START_DEFAULT, by_name

ACT = ref.Actuators()
TAU = np.array(ACT.tau)
R = np.array(ACT.rate_max)
#: Set-point from t = 0 (a start value): every actuator ramps at its rate limit first,
#: f3 beyond its range (clamped to 5 N).
U0 = np.array([0.05, -0.03, 3.0, 2.0, 6.0, 2.0e5])
#: Set-point from T_SWITCH on (an input event); f2 beyond its range.
U1 = np.array([-0.02, 0.04, 0.5, 4.5 + 2.0, 1.0, 1.1e5])
T_SWITCH = 1.0
T_END = 2.0
DT = 0.02
#: Time tolerance for an event against the closed-form switching time [s]: the FMU
#: predicts it from CVode's state (relative tolerance 1e-10), the reference exactly.
T_TOL = 1e-7


def _ramp_ends(x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time from the start of a segment until each rate-limited ramp ends (<= 0: none)."""
    uc = ref.clamp_setpoint(u, ACT)
    return (np.abs(uc - x0) - R * TAU) / R


def _segments() -> list[tuple[float, float, np.ndarray, np.ndarray]]:
    """(start, end, u, ramp end times from the start) of the two constant-input segments."""
    x1 = ref.actuator_trajectory(Q_START_DEFAULT, [(0.0, U0)], [T_SWITCH], ACT)[0]
    return [(0.0, T_SWITCH, U0, _ramp_ends(np.array(Q_START_DEFAULT), U0)),
            (T_SWITCH, T_END, U1, _ramp_ends(x1, U1))]


def _clamped(u: np.ndarray) -> np.ndarray:
    return (u < np.array(ACT.q_min)) | (u > np.array(ACT.q_max))


def _reference_pattern(t: float) -> np.ndarray:
    """saturated on the open interval just after ``t`` (after any event at ``t``)."""
    for ts, te, u, t1 in _segments():
        if ts <= t < te or (te == T_END and t == T_END):
            return _clamped(u) | (t - ts < t1 - T_TOL)
    raise AssertionError(f"t = {t} outside the experiment")


def _reference_switches() -> list[tuple[float, int]]:
    """(time, actuator) of every end of a rate-limited ramp inside the experiment where
    saturated falls (not where the set-point is clamped: the flag stays true there)."""
    out = []
    for ts, te, u, t1 in _segments():
        for j in np.flatnonzero((t1 > 0) & (ts + t1 < te) & ~_clamped(u)):
            out.append((ts + float(t1[j]), int(j)))
    return sorted(out)






def _column(res: np.ndarray, version: int, name: str) -> np.ndarray:
    if version == 2:
        return np.stack([res[n] for n in by_name(name).element_names()], axis=-1)
    return np.asarray(res[name]).reshape(len(res), -1)


def test_reference_scenario_is_not_trivial() -> None:
    """Every actuator ramps in the first segment, several after the input event; both clamp."""
    seg = _segments()
    assert np.all(seg[0][3] > 0) and np.sum(seg[1][3] > 0) >= 3
    assert _clamped(U0).any() and _clamped(U1).any() and not np.array_equal(_clamped(U0), _clamped(U1))
    assert len(_reference_switches()) >= 9
    assert any(t1 > 0 and c for seg in _segments() for t1, c in zip(seg[3], _clamped(seg[2])))


def test_saturated_changes_only_at_events_under_cvode(fmu_file) -> None:  # noqa: F811
    """fmpy + CVode, events recorded: every change of saturated is at an event, at the closed-form time."""
    v = fmu_file.version
    outputs = [n for name in ("q", "saturated") for n in (by_name(name).element_names() if v == 2 else [name])]
    res = simulate_fmu(str(fmu_file.path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                       stop_time=T_END, output_interval=DT, start_values=q_cmd_start_values(v, U0),
                       input=q_cmd_input(v, [0.0, T_SWITCH, T_SWITCH, T_END], [U0, U0, U1, U1]), output=outputs, record_events=True)
    t = np.asarray(res["time"], dtype=float)
    sat = _column(res, v, "saturated").astype(bool)
    switches = _reference_switches()
    event_times = [T_SWITCH] + [ts for ts, _ in switches]

    # (1) a change between two rows only where fmpy recorded an event (two rows, same time)
    changes = np.flatnonzero(np.any(sat[1:] != sat[:-1], axis=1))
    distinct = [ts for k, (ts, _) in enumerate(switches) if k == 0 or ts - switches[k - 1][0] > T_TOL]
    assert changes.size >= len(distinct)
    for i in changes:
        assert t[i + 1] == t[i], (
            f"saturated changed between t = {t[i]!r} and {t[i + 1]!r} without an event: {sat[i]} -> {sat[i + 1]}")
        assert min(abs(t[i] - te) for te in event_times) <= T_TOL, f"change at t = {t[i]!r}, no switch there"

    # (2) every ramp end of the closed form is an event at which exactly that flag (at least) falls
    for ts, j in switches:
        near = [i for i in changes if abs(t[i] - ts) <= T_TOL]
        assert near, f"no event at the end of the ramp of actuator {j + 1} (t = {ts:.12g})"
        assert any(sat[i, j] and not sat[i + 1, j] for i in near), (
            f"saturated[{j + 1}] does not fall at t = {ts:.12g}")

    # (3) between events saturated is the closed-form pattern (rows away from switching times)
    for k in range(len(t)):
        if min(abs(t[k] - te) for te in event_times) > T_TOL:
            np.testing.assert_array_equal(sat[k], _reference_pattern(t[k]), err_msg=f"t = {t[k]}")

    # (4) the continuous trajectory is the closed form (the events do not disturb it)
    q = _column(res, v, "q")
    want = ref.actuator_trajectory(Q_START_DEFAULT, [(0.0, U0), (T_SWITCH, U1)], t, ACT)
    span = np.array(ACT.q_max) - np.array(ACT.q_min)
    assert np.max(np.abs(q - want) / span) < 1e-6
    print(f"FMI {v}: {changes.size} changes of saturated, all at events; "
          f"worst event time error {max(min(abs(t[i] - te) for te in event_times) for i in changes):.2e} s")


def _completed(inst: SoftArm) -> bool:
    enter, terminate = inst.slave.completedIntegratorStep()
    assert not terminate
    return bool(enter)


def _event_iteration(inst: SoftArm) -> tuple[bool, float]:
    """Enter Event Mode, one event iteration, back to Continuous-Time Mode; (nextEventTimeDefined, time)."""
    inst.slave.enterEventMode()
    if inst.version == 2:
        need, term, _, _, defined, next_time = inst.slave.newDiscreteStates()
    else:
        need, term, _, _, defined, next_time = inst.slave.updateDiscreteStates()
    assert not need and not term
    inst.slave.enterContinuousTimeMode()
    return bool(defined), float(next_time)


def test_saturated_frozen_in_continuous_time_mode(fmu_file) -> None:  # noqa: F811
    """Driven by hand: new states or inputs do not change saturated until the step event and Event Mode."""
    with SoftArm(fmu_file, "ME", logging_on=False) as inst:
        inst.initialize()
        x0 = np.array(Q_START_DEFAULT)
        assert not inst.get_bool("saturated").any() and not _completed(inst)

        # a state far from the set-point (f2, pressure): rate-limited, but not before the event
        t = 0.3
        x = x0.copy()
        x[3] += 3.0 * R[3] * TAU[3]
        x[5] -= 4.0 * R[5] * TAU[5]
        inst.set_time(t)
        inst.set_states(x)
        assert not inst.get_bool("saturated").any(), "saturated changed in Continuous-Time Mode"
        assert _completed(inst), "no step event although the pattern changed"
        assert not inst.get_bool("saturated").any()
        defined, next_time = _event_iteration(inst)
        np.testing.assert_array_equal(inst.get_bool("saturated"), [False, False, False, True, False, True])
        # time event at the first end of the two ramps: (|u - q| - R tau)/R = 2 tau_4 and 3 tau_6
        assert defined and next_time == pytest.approx(t + min(2.0 * TAU[3], 3.0 * TAU[5]), rel=1e-14, abs=0)
        assert not _completed(inst)

        # a set-point beyond the range, set in Continuous-Time Mode (a continuous input)
        u = x0.copy()
        u[2] = ACT.q_max[2] + 1.0
        inst.set("q_cmd", u)
        assert not inst.get_bool("saturated")[2]
        assert _completed(inst)
        _event_iteration(inst)
        assert inst.get_bool("saturated")[2]

        # back at rest: the flags fall at the next event only
        inst.set("q_cmd", x0)
        inst.set_states(x0)
        assert inst.get_bool("saturated")[[2, 3, 5]].all()
        assert _completed(inst)
        defined, _ = _event_iteration(inst)
        assert not inst.get_bool("saturated").any() and not defined


def test_state_restore_keeps_the_discrete_pattern(fmu_file) -> None:  # noqa: F811
    """An FMU state saved in Continuous-Time Mode restores the frozen saturated, not a recomputed one."""
    with SoftArm(fmu_file, "ME", logging_on=False) as inst:
        inst.initialize()
        x = np.array(Q_START_DEFAULT)
        x[0] += 0.5  # base x far from its set-point: rate-limited
        inst.set_states(x)
        assert _completed(inst)
        _event_iteration(inst)
        assert inst.get_bool("saturated")[0]
        state = inst.get_fmu_state()
        inst.set_states(np.array(Q_START_DEFAULT))
        assert _completed(inst)
        _event_iteration(inst)
        assert not inst.get_bool("saturated")[0]
        inst.set_fmu_state(state)
        assert inst.get_bool("saturated")[0] and not _completed(inst)
        inst.free_fmu_state(state)

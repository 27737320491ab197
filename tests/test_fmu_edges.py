"""Edge hardening of the SoftArm FMU: it never returns OK with a non-finite output.

Finite but extreme values used to be accepted with OK and then gave NaN or
inf outputs (r = 1e-300, E = 1e-150, l0 = 1e300, p0 = 1e300, a range of
+-1e200 with q_cmd = 1e200, a Model Exchange state p = 1e308); a step could
set the time to +inf, after which the FMU refused its own saved state; a
Model Exchange time event could be announced at +inf; and an FMI 3.0 state
saved in an instance with eventModeUsed = true changed the receiving instance
for good (even through Reset).  Each case is run through the FMI calls an
importer makes; the rule checked is the same everywhere:

* every call that returns OK returns finite values;
* the case is refused with an Error somewhere (at the setter, at
  initialisation, at the step or at the evaluation), and the FMU logs a
  message at status Error that names the variable (or the time) and its
  value.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import fmi3
from fmpy.fmi1 import FMICallException

from fmu_harness import ERROR, FLOAT_OUTPUTS, OK, SoftArm, call_status, fmu_file, open_fmu  # noqa: F401

INTERFACES = ["CS", "ME"]


def _error_logged(inst: SoftArm, *needles: str) -> bool:
    """An Error message naming every needle was logged."""
    return any(r.status == ERROR and all(n in r.message for n in needles) for r in inst.log)


def _finite_or_refused(inst: SoftArm) -> list[int]:
    """Read every Float64 output (and, in ME, the derivatives): each read is
    either refused or finite.  Returns the statuses."""
    statuses = []
    for name in FLOAT_OUTPUTS:
        try:
            value = inst.get(name)
        except FMICallException as exc:
            statuses.append(int(exc.status))
            continue
        assert np.all(np.isfinite(value)), f"{name} = {value} returned with OK"
        statuses.append(OK)
    if inst.interface == "ME":
        try:
            der = inst.get_derivatives()
        except FMICallException as exc:
            statuses.append(int(exc.status))
        else:
            assert np.all(np.isfinite(der)), f"derivatives {der} returned with OK"
            statuses.append(OK)
    return statuses


def _run_case(inst: SoftArm, params: dict) -> list[int]:
    """Set params, initialise, read, step (CS) and read again; the statuses."""
    statuses = [call_status(lambda: [inst.set(k, v) for k, v in params.items()])]
    if statuses[-1] == OK:
        statuses.append(call_status(lambda: (inst.enter_initialization(0.0), inst.exit_initialization())))
    if statuses[-1] == OK:
        statuses += _finite_or_refused(inst)
    if statuses[-1] == OK and inst.interface == "CS":
        statuses.append(call_status(lambda: inst.do_step(0.0, 0.1)))
        statuses += _finite_or_refused(inst)
    return statuses


EXTREME_PARAMETERS = {
    "r=1e-300": {"r": 1e-300},
    "r=1e-80": {"r": 1e-80},
    "r=1e300": {"r": 1e300},
    "E=1e-150": {"E": 1e-150},
    "E=1e-300": {"E": 1e-300},
    "l0=1e300": {"l0": 1e300},
    "p0=1e300": {"p0": 1e300},
    "p0=-1e300": {"p0": -1e300},
}


@pytest.mark.parametrize("interface", INTERFACES)
@pytest.mark.parametrize("case", list(EXTREME_PARAMETERS), ids=list(EXTREME_PARAMETERS))
def test_extreme_parameter_is_refused_with_its_name(fmu_file, interface, case):
    params = EXTREME_PARAMETERS[case]
    (name, value), = params.items()
    with SoftArm(fmu_file, interface) as inst:
        statuses = _run_case(inst, params)
        assert ERROR in statuses, f"{case}: accepted, statuses {statuses}"
        assert statuses[0] == ERROR, f"{case}: not refused at the setter ({statuses})"
        assert inst.logged_names(name) and _error_logged(inst, name, "physical range"), inst.log_text()


@pytest.mark.parametrize("interface", INTERFACES)
def test_huge_range_and_set_point_are_refused(fmu_file, interface):
    """A range of +-1e200, no rate limit and q_cmd = 1e200 drove q to 1e200
    (NaN kinematics, or an infinite der(q) in ME)."""
    params = {"q_min": np.full(6, -1e200), "q_max": np.full(6, 1e200), "rate_max": np.zeros(6),
              "q_cmd": np.full(6, 1e200)}
    with SoftArm(fmu_file, interface) as inst:
        statuses = _run_case(inst, params)
        assert ERROR in statuses, statuses
        assert inst.logged_names("q_min", any_element=True) and _error_logged(inst, "q_min[1]", "1e+200")


def test_bounds_inside_are_accepted(fmu_file):
    """The physical bounds are far from the values the tests and the paper use:
    a 1 km base range, 1 MN tendons, 1 GPa and a 1 mm arm still run."""
    params = {"r": 1e-3, "E": 1e9, "l0": 1.0, "p0": 0.0,
              "q_min": [-1e3, -1e3, 0, 0, 0, 0], "q_max": [1e3, 1e3, 1e6, 1e6, 1e6, 1e9],
              "q_cmd": [1e3, -1e3, 1e6, 0, 0, 1e9]}
    with SoftArm(fmu_file, "CS") as inst:
        statuses = _run_case(inst, params)
        assert set(statuses) == {OK}, (statuses, inst.log_text())


@pytest.mark.parametrize("interface", INTERFACES)
def test_non_finite_outputs_are_refused_where_evaluated(fmu_file, interface):
    """The corner of the bounds: a 1 GN tendon on a nanometre fibre of the softest
    material, a kilometre long, at 10 GPa.  Whatever the model gives there is
    either finite (and returned) or refused with a message that says a value
    must be finite."""
    params = {"r": 1e-9, "E": 1.0, "l0": 1e3,
              "q_min": [0, 0, 0, 0, 0, 0], "q_max": [0, 0, 1e9, 1e9, 1e9, 1e10],
              "q": [0, 0, 1e9, 0, 0, 1e10], "q_cmd": [0, 0, 1e9, 0, 0, 1e10]}
    with SoftArm(fmu_file, interface) as inst:
        statuses = _run_case(inst, params)
        if ERROR in statuses:
            assert any(r.status == ERROR and "must be finite" in r.message for r in inst.log), inst.log_text()


def test_me_state_out_of_range_is_refused(fmu_file):
    """SetContinuousStates with p = 1e308 (der(q) = -inf before)."""
    with SoftArm(fmu_file, "ME") as inst:
        inst.initialize()
        x = inst.get_states()
        x[5] = 1e308
        assert call_status(lambda: inst.set_states(x)) == ERROR
        assert _error_logged(inst, "q[6]", "1e+308")
        _finite_or_refused(inst)  # whatever is read afterwards is finite or refused


@pytest.mark.parametrize("interface", INTERFACES)
def test_tiny_time_constant_with_large_error_is_refused(fmu_file, interface):
    """tau = 1e-305 is >= 0 (allowed), but der(q) = (u - q)/tau overflows: refused by
    name (in CS too, where der(q) is a readable local variable)."""
    params = {"tau": [0.1, 0.1, 0.05, 0.05, 0.05, 1e-305], "rate_max": np.zeros(6),
              "q_cmd": [0, 0, 0.5, 0.5, 0.5, 2.5e5]}
    with SoftArm(fmu_file, interface) as inst:
        statuses = _run_case(inst, params)
        assert ERROR in statuses and _error_logged(inst, "der(q[6])", "inf"), (statuses, inst.log_text())


# --------------------------------------------------------------------------- time


def test_step_to_infinite_time_is_refused_and_state_stays_usable(fmu_file):
    """doStep(1e308, 1e308) returned OK with time = +inf, and the FMU then
    rejected its own saved state as corrupted."""
    with SoftArm(fmu_file, "CS") as inst:
        inst.enter_initialization(1e308)
        inst.exit_initialization()
        before = inst.get_many()
        saved = inst.get_fmu_state()
        assert call_status(lambda: inst.do_step(1e308, 1e308)) == ERROR
        assert _error_logged(inst, "1e+308 + 1e+308 = inf", "must be finite")
        failed = inst.get_fmu_state()  # the time did not move: a valid state, even in Error
        data = inst.serialize(failed)
        inst.free_fmu_state(failed)
        inst.free_fmu_state(inst.deserialize(data))
        inst.set_fmu_state(saved)
        inst.free_fmu_state(saved)
        after = inst.get_many()
        for k in before:
            np.testing.assert_array_equal(after[k], before[k], err_msg=k)
        inst.do_step(1e308, 1e300)  # a finite step still works


def test_infinite_next_event_time_is_refused(fmu_file):
    """A ramp of 1.3e308 s starting at t = 1.7e308 ends at +inf: that event
    time was announced as defined; now an Error naming nextEventTime."""
    with SoftArm(fmu_file, "ME") as inst:
        inst.set("rate_max", [0.1, 0.1, 20, 20, 20, 1e-303])
        inst.set("q_cmd", [0, 0, 0.5, 0.5, 0.5, 2.5e5])
        inst.enter_initialization(1.7e308)
        inst.slave.exitInitializationMode()
        update = inst.slave.newDiscreteStates if inst.version == 2 else inst.slave.updateDiscreteStates
        try:
            result = update()
        except FMICallException as exc:
            assert exc.status == ERROR
            assert _error_logged(inst, "nextEventTime", "inf", "must be finite"), inst.log_text()
        else:
            pytest.fail(f"event iteration returned OK: nextEventTimeDefined = {result[4]}, "
                        f"nextEventTime = {result[5]}")


def test_finite_far_event_time_is_still_announced(fmu_file):
    """The same ramp from t = 0 ends at 1.3e308 s: finite, announced."""
    with SoftArm(fmu_file, "ME") as inst:
        inst.set("rate_max", [0.1, 0.1, 20, 20, 20, 1e-303])
        inst.set("q_cmd", [0, 0, 0.5, 0.5, 0.5, 2.5e5])
        inst.enter_initialization(0.0)
        inst.slave.exitInitializationMode()
        result = inst.slave.newDiscreteStates() if inst.version == 2 else inst.slave.updateDiscreteStates()
        assert result[4] and math.isfinite(result[5]) and result[5] > 1e307


# --------------------------------------------------------------------------- FMI 3 configuration


class _CS3:
    """An FMI 3.0 Co-Simulation instance with a chosen eventModeUsed (the harness
    instantiates with the default, False)."""

    def __init__(self, fmu, event_mode_used: bool, name: str) -> None:
        self.log: list[tuple[int, str]] = []
        md = fmu.md
        self.slave = fmi3.FMU3Slave(guid=md.guid, unzipDirectory=str(fmu.unzip_dir),
                                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(loggingOn=True, eventModeUsed=event_mode_used, logMessage=self._log)

    def _log(self, env, status, category, message) -> None:  # noqa: ANN001
        self.log.append((int(status), (message or b"").decode("utf-8", "replace")))

    def init(self) -> None:
        self.slave.enterInitializationMode(startTime=0.0)
        self.slave.exitInitializationMode()


@pytest.fixture(scope="module")
def fmu3(fmu_paths):
    return open_fmu(fmu_paths[3])


@pytest.mark.parametrize("sender_event_mode", [True, False])
def test_fmi3_event_mode_used_does_not_travel_in_the_state(fmu3, sender_event_mode):
    sender = _CS3(fmu3, sender_event_mode, "sender")
    receiver = _CS3(fmu3, not sender_event_mode, "receiver")
    try:
        sender.init()
        state = sender.slave.getFMUState()
        data = sender.slave.serializeFMUState(state)
        with pytest.raises(FMICallException):
            receiver.slave.setFMUState(state)
        assert any(s == ERROR and "eventModeUsed" in m for s, m in receiver.log), receiver.log
        with pytest.raises(FMICallException):
            receiver.slave.deserializeFMUState(data)
        sender.slave.freeFMUState(state)
        # the receiver keeps its own configuration, through Reset and a new run
        receiver.slave.reset()
        receiver.init()
        if sender_event_mode:  # receiver: eventModeUsed = False -> Step Mode, steps at once
            receiver.slave.doStep(0.0, 0.1)
        else:                  # receiver: eventModeUsed = True -> Event Mode first
            receiver.slave.enterStepMode()
            receiver.slave.doStep(0.0, 0.1)
            receiver.slave.enterEventMode()
    finally:
        sender.slave.freeInstance()
        receiver.slave.freeInstance()


def test_fmi3_state_restores_into_same_configuration(fmu3):
    a, b = _CS3(fmu3, True, "a"), _CS3(fmu3, True, "b")
    try:
        a.init()
        a.slave.enterStepMode()
        a.slave.doStep(0.0, 0.1)
        state = a.slave.getFMUState()
        b.slave.setFMUState(state)
        b.slave.doStep(0.1, 0.1)
        a.slave.freeFMUState(state)
    finally:
        a.slave.freeInstance()
        b.slave.freeInstance()

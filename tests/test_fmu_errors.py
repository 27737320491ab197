"""Bad use of the FMU: an FMI error status and a logged message
naming the offending variable, never a crash of the host.

Each case runs the calls of a normal start-up (set the value, enter and exit
Initialization Mode, step) and expects the *first* failing call to return
``Error`` (status 3, not Fatal: the instance must stay usable, see
``test_fmu_state.py``), the FMU to have logged a message at status Error that
names the variable -- FMI 2.0 structured element names with 1-based indices
(``tau[2]``, ``q_cmd[3]``), for FMI 3.0 too -- and the instance to be freed
normally afterwards.  fmpy raises :class:`fmpy.fmi1.FMICallException` for
statuses above Warning; :func:`fmu_harness.first_failure` returns that status.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_harness import ERROR, FMUFile, SoftArm, call_status, first_failure, fmu_file  # noqa: F401 (fixture)

#: Bad parameter values: (label, [(name, element or None, value)], names that may be logged).
BAD_PARAMETERS = [
    ("r=0", [("r", None, 0.0)], ["r"]),
    ("r<0", [("r", None, -0.015)], ["r"]),
    ("r=nan", [("r", None, math.nan)], ["r"]),
    ("E=0", [("E", None, 0.0)], ["E"]),
    ("E<0", [("E", None, -6.0e4)], ["E"]),
    ("l0=0", [("l0", None, 0.0)], ["l0"]),
    ("l0<0", [("l0", None, -0.09)], ["l0"]),
    ("q_min>q_max", [("q_min", 2, 3.0), ("q_max", 2, 2.0)], ["q_min[3]", "q_max[3]"]),
    ("tau<0", [("tau", 1, -0.1)], ["tau[2]"]),
    ("rate_max<0", [("rate_max", 3, -1.0)], ["rate_max[4]"]),
]

#: Bad set-points after initialisation: (label, element, value).
BAD_SETPOINTS = [
    ("nan", 2, math.nan),
    ("+inf", 5, math.inf),
    ("-inf", 0, -math.inf),
]


def _set(inst: SoftArm, name: str, element: int | None, value: float) -> None:
    if element is None:
        inst.set(name, value)
    else:
        inst.set_element(name, element, value)


def _assert_error_logged(inst: SoftArm, names: list[str], what: str, array: str | None = None) -> None:
    """An Error was logged naming one of ``names`` (or, if given, any element of ``array``)."""
    errors = [r for r in inst.log if r.status >= ERROR]
    assert errors, f"{what}: no message logged at status Error; log: {inst.log}"
    named = any(inst.logged_names(n) for n in names)
    if array is not None:
        named = named or inst.logged_names(array, any_element=True)
    assert named, (
        f"{what}: no logged message names {names}; log: {[r.message for r in inst.log]}")


@pytest.mark.parametrize("interface", ["CS", "ME"])
@pytest.mark.parametrize("label,sets,names", BAD_PARAMETERS, ids=[c[0] for c in BAD_PARAMETERS])
def test_bad_parameter(fmu_file: FMUFile, interface: str, label: str, sets: list, names: list[str]) -> None:
    inst = SoftArm(fmu_file, interface)
    calls = [(f"set {n}", (lambda n=n, e=e, v=v: _set(inst, n, e, v))) for n, e, v in sets]
    calls += [("enter initialization", inst.enter_initialization),
              ("exit initialization", inst.slave.exitInitializationMode)]
    where, status = first_failure(calls)
    assert status == ERROR, f"{label}: expected status Error (3) from one of {[c[0] for c in calls]}, got {status}"
    _assert_error_logged(inst, names, f"{label} ({where})")
    inst.free()


def test_do_step_before_initialization(fmu_file: FMUFile) -> None:
    inst = SoftArm(fmu_file, "CS")
    assert call_status(lambda: inst.do_step(0.0, 0.02)) == ERROR
    assert any(r.status >= ERROR and "dostep" in r.message.lower() for r in inst.log), inst.log
    inst.free()


#: Fixed parameters set after initialisation: (label, name, element or None, value).
FIXED_AFTER_INIT = [
    ("r", "r", None, 0.02),
    ("l0", "l0", None, 0.1),
    ("tau[2]", "tau", 1, 0.2),
    ("q_max[6]", "q_max", 5, 3e5),
]


@pytest.mark.parametrize("interface", ["CS", "ME"])
@pytest.mark.parametrize("label,name,element,value", FIXED_AFTER_INIT, ids=[c[0] for c in FIXED_AFTER_INIT])
def test_fixed_parameter_after_initialization(fmu_file: FMUFile, interface: str, label: str, name: str,
                                              element: int | None, value: float) -> None:
    inst = SoftArm(fmu_file, interface)
    inst.initialize()
    assert call_status(lambda: _set(inst, name, element, value)) == ERROR
    # FMI 3.0 sets an array as a whole: naming the array (or any of its elements) is enough there
    array = name if fmu_file.version == 3 and element is not None else None
    _assert_error_logged(inst, [label], f"{label} after initialisation", array)
    inst.free()


@pytest.mark.parametrize("interface", ["CS", "ME"])
@pytest.mark.parametrize("label,element,value", BAD_SETPOINTS, ids=[c[0] for c in BAD_SETPOINTS])
def test_non_finite_setpoint(fmu_file: FMUFile, interface: str, label: str, element: int, value: float) -> None:
    inst = SoftArm(fmu_file, interface)
    inst.initialize()
    calls = [("set q_cmd", lambda: inst.set_element("q_cmd", element, value))]
    if interface == "CS":
        calls.append(("doStep", lambda: inst.do_step(0.0, 0.02)))
    else:
        calls.append(("getDerivatives", inst.get_derivatives))
    where, status = first_failure(calls)
    assert status == ERROR, f"q_cmd[{element + 1}] = {value}: status {status} (first failure: {where!r})"
    _assert_error_logged(inst, [f"q_cmd[{element + 1}]"], f"q_cmd {label} ({where})")
    inst.free()


def test_good_use_logs_no_error(fmu_file: FMUFile) -> None:
    """The checks are specific: a normal run logs nothing at status Error."""
    with SoftArm(fmu_file, "CS") as inst:
        inst.initialize({"r": 0.02, "tau": np.zeros(6), "q_min": (-2, -2, 0, 0, 0, 0.9e5)})
        for k in range(5):
            inst.set("q_cmd", (0.1, 0.1, 1, 2, 3, 1.5e5))
            inst.do_step(0.02 * k, 0.02)
        assert not [r for r in inst.log if r.status >= ERROR]

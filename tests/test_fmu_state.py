"""FMU state: restore after an error, serialise into a fresh instance.

* A state saved with get-FMU-state before an error (non-finite set-point,
  fixed parameter set after initialisation) restores with set-FMU-state and
  the simulation continues exactly as an uninterrupted run (bit for bit: the
  same deterministic code on the same numbers).
* A serialised state restores into a *fresh* instance -- a separately
  extracted and loaded copy of the shared library, initialised with default
  parameters -- and continues identically; it carries the parameters too.
  The restored instance shows the saved outputs, and serialising it again
  (after reading the outputs on both sides) gives the same bytes: nothing
  address-dependent in it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_harness import (ERROR, FLOAT_OUTPUTS, FMUFile, SoftArm, call_status, fmu_file,  # noqa: F401
                         open_fmu)
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT

RANGE = np.array(Q_MAX_DEFAULT) - np.array(Q_MIN_DEFAULT)
LO = np.array(Q_MIN_DEFAULT)
#: Non-default parameters, so that a state that forgot them would show.
PARAMS = {"tau": (0.2, 0.03, 0.05, 0.1, 0.02, 0.3), "rate_max": (0.2, 0.05, 30.0, 10.0, 20.0, 2e5),
          "r": 0.017, "l0": 0.1}
H = 0.02


def schedule(n: int, seed: int) -> np.ndarray:
    """Random set-points, some outside the range."""
    rng = np.random.default_rng(seed)
    return LO - 0.1 * RANGE + 1.2 * RANGE * rng.random((n, 6))


def run(inst: SoftArm, t0: float, us: np.ndarray) -> tuple[float, list[dict]]:
    """Steps of H with the set-points ``us``; outputs after each step."""
    out, t = [], t0
    for u in us:
        inst.set("q_cmd", u)
        inst.do_step(t, H)
        t += H
        vals = inst.get_many(FLOAT_OUTPUTS)
        vals["saturated"] = inst.get_bool("saturated")
        out.append(vals)
    return t, out


def assert_same_runs(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for k, (ra, rb) in enumerate(zip(a, b)):
        for name in ra:
            np.testing.assert_array_equal(ra[name], rb[name], err_msg=f"step {k}, {name}")


ERRORS = {
    "nan set-point": lambda inst: inst.set_element("q_cmd", 2, math.nan),
    "inf set-point": lambda inst: inst.set_element("q_cmd", 5, math.inf),
    "fixed parameter": lambda inst: inst.set("E", 1e5),
}


@pytest.mark.parametrize("error", list(ERRORS))
def test_restore_after_error(fmu_file: FMUFile, error: str) -> None:
    us1, us2 = schedule(10, 1), schedule(15, 2)
    with SoftArm(fmu_file, "CS") as ref_inst:
        ref_inst.initialize(PARAMS)
        t, _ = run(ref_inst, 0.0, us1)
        _, want = run(ref_inst, t, us2)
    with SoftArm(fmu_file, "CS") as inst:
        inst.initialize(PARAMS)
        t, _ = run(inst, 0.0, us1)
        state = inst.get_fmu_state()
        status = call_status(lambda: ERRORS[error](inst))
        if status != ERROR and error != "fixed parameter":       # a set-point may fail at the step
            status = call_status(lambda: inst.do_step(t, H))
        assert status == ERROR, f"{error}: expected an Error status, got {status}"
        inst.set_fmu_state(state)
        _, got = run(inst, t, us2)
        inst.free_fmu_state(state)
    assert_same_runs(got, want)


def test_rewind(fmu_file: FMUFile) -> None:
    """Restoring an earlier state rewinds: the continuation is repeated exactly."""
    with SoftArm(fmu_file, "CS") as inst:
        inst.initialize(PARAMS)
        t, _ = run(inst, 0.0, schedule(7, 3))
        state = inst.get_fmu_state()
        _, first = run(inst, t, schedule(12, 4))
        _, _ = run(inst, t + 12 * H, schedule(5, 5))       # wander off
        inst.set_fmu_state(state)
        _, again = run(inst, t, schedule(12, 4))
        inst.free_fmu_state(state)
    assert_same_runs(again, first)


def test_restore_after_error_model_exchange(fmu_file: FMUFile) -> None:
    """ME: after a non-finite set-point error, the restored state gives the same derivatives and outputs."""
    q = LO + RANGE * np.array([0.6, 0.3, 0.1, 0.5, 0.9, 0.4])
    u = LO + RANGE * np.array([0.2, 0.7, 0.8, 0.1, 0.95, 0.9])
    with SoftArm(fmu_file, "ME") as inst:
        inst.initialize({"tau": PARAMS["tau"]})
        inst.set_time(0.3)
        inst.set_states(q)
        inst.set("q_cmd", u)
        before = (inst.get_derivatives(), inst.get_many(FLOAT_OUTPUTS))
        state = inst.get_fmu_state()
        st = call_status(lambda: inst.set_element("q_cmd", 1, math.nan))
        if st != ERROR:
            st = call_status(inst.get_derivatives)
        assert st == ERROR
        inst.set_fmu_state(state)
        np.testing.assert_array_equal(inst.get_states(), q)
        np.testing.assert_array_equal(inst.get_derivatives(), before[0])
        after = inst.get_many(FLOAT_OUTPUTS)
        for name in after:
            np.testing.assert_array_equal(after[name], before[1][name], err_msg=name)
        inst.free_fmu_state(state)


def test_serialized_state_in_fresh_instance(fmu_file: FMUFile) -> None:
    us1, us2 = schedule(10, 6), schedule(15, 7)
    with SoftArm(fmu_file, "CS") as a:
        a.initialize(PARAMS)
        t, before = run(a, 0.0, us1)
        state = a.get_fmu_state()
        blob = a.serialize(state)
        assert a.serialize(state) == blob, "serialising the same state twice differs"
        _, want = run(a, t, us2)
        a.free_fmu_state(state)
    fresh = open_fmu(fmu_file.path)                 # separate extraction: separate library copy
    assert fresh.unzip_dir != fmu_file.unzip_dir
    with SoftArm(fresh, "CS") as b:           # same instance name as a
        b.initialize()                              # default parameters
        restored = b.deserialize(blob)
        b.set_fmu_state(restored)
        now = b.get_many(FLOAT_OUTPUTS)
        for name in now:
            np.testing.assert_array_equal(now[name], before[-1][name], err_msg=f"restored {name}")
        again = b.get_fmu_state()        # outputs read on both sides: same caches, same bytes
        assert b.serialize(again) == blob, "re-serialised state differs from the original bytes"
        b.free_fmu_state(again)
        _, got = run(b, t, us2)
        b.free_fmu_state(restored)
    assert_same_runs(got, want)

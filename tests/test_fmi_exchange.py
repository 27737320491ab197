"""``FMUInstance.exchange``: set, doStep and get in one call from C, the same as the three Python calls.

The reference is the importer's own Python calls (``writer.write()``, ``inst.do_step``,
``reader.read()``) on a second instance of the same FMU fed the same inputs: every output
of every step must be equal bit for bit, and every failure must be the same
:class:`FMUError` (function, status, the FMU's log), with the later calls not made.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from softarm_fmu.errors import FMUError, ParameterError
from softarm_fmu.fmi import exchange as X
from softarm_fmu.fmi import load_fmu
from softarm_fmu.sim.cosim import RECORDED

DT = 0.02


def _open(path):  # noqa: ANN001, ANN202
    inst = load_fmu(path).instantiate("exchange")
    inst.enter_initialization(0.0, 100.0)
    inst.exit_initialization()
    return inst, inst.writer(["q_cmd"]), inst.reader(RECORDED)


@contextlib.contextmanager
def _two(path):  # noqa: ANN001, ANN202
    """Two initialised instances of ``path`` (instance, writer, reader each), freed after."""
    a, b = _open(path), _open(path)
    try:
        yield a, b
    finally:
        a[0].free()
        b[0].free()


def _same_steps(a, b, n: int) -> None:  # noqa: ANN001
    """``n`` steps: ``a`` by its exchange, ``b`` by the three Python calls; the outputs equal each step."""
    (ia, wa, ra), (ib, wb, rb) = a, b
    x = ia.exchange(wa, ra)
    ra.read()
    rb.read()
    assert np.array_equal(ra.values, rb.values)
    for k in range(n):
        wa.values[:] = wb.values[:] = _inputs(k)
        x.step(k * DT, DT)
        wb.write()
        ib.do_step(k * DT, DT)
        rb.read()
        assert np.array_equal(ra.values, rb.values), f"step {k}"


def _inputs(k: int) -> list[float]:
    """A set-point sweeping the actuators' ranges (tendon pulls, pressure)."""
    return [0.004 * (1 + math.sin(0.05 * k)), 0.003 * (1 + math.cos(0.03 * k)), 0.002, 0.1 * math.sin(0.01 * k),
            0.05, 0.4e5 + 0.1e5 * math.sin(0.02 * k)]


def test_the_kernel_is_built_and_loaded() -> None:
    if X.library() is None:  # the CI machine has a compiler: this is a failure, not a skip
        pytest.fail(f"the exchange kernel did not load: {X.status()}")
    assert X.status().startswith("loaded ")


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_compiled_exchange_equals_the_python_calls_bit_for_bit(fmu_paths, fmi: int) -> None:
    with _two(fmu_paths[fmi]) as (a, b):
        assert a[0].exchange(a[1], a[2]).compiled
        _same_steps(a, b, 400)
        a[0].do_step(400 * DT, DT)  # both are at t = 400 dt (a step elsewhere would be refused)
        b[0].do_step(400 * DT, DT)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_rejected_input_is_the_setters_error_and_nothing_is_stepped(fmu_paths, fmi: int) -> None:
    with _two(fmu_paths[fmi]) as ((a, w, r), (b, wb, _)):
        x = a.exchange(w, r)
        w.values[:] = wb.values[:] = [0.0, 0.0, 0.0, 0.0, 0.0, float("nan")]
        with pytest.raises(FMUError) as got:
            x.step(0.0, DT)
        with pytest.raises(FMUError) as want:
            wb.write()
        assert str(got.value) == str(want.value)
        assert got.value.function == want.value.function and got.value.status == "Error"
        assert "q_cmd" in str(got.value)
        assert a.log_text() == b.log_text()  # one message: the FMU saw no doStep after the failed set (errors
        assert len(a.log_text().splitlines()) == 1  # are sticky: a later call would log an illegal sequence)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_failed_step_is_do_steps_error(fmu_paths, fmi: int) -> None:
    with _two(fmu_paths[fmi]) as ((a, w, r), (b, _, _)):
        x = a.exchange(w, r)
        r.values[:] = -1.0
        with pytest.raises(FMUError) as got:
            x.step(0.5, DT)  # the FMU is at t = 0: not its communication point
        with pytest.raises(FMUError) as want:
            b.do_step(0.5, DT)
        assert str(got.value) == str(want.value)
        assert f"fmi{fmi}DoStep(t=0.5, h=0.02)" in str(got.value) and "differs from the FMU's time" in str(got.value)
        assert np.all(r.values == -1.0)  # nothing was read after the failed step


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_failed_read_is_the_getters_error(fmu_paths, fmi: int) -> None:
    with _two(fmu_paths[fmi]) as ((a, w, r), _):
        x = a.exchange(w, r)
        r._vrs[0] = 987654  # a value reference the FMU does not have
        with pytest.raises(FMUError, match=r"(?s)(fmi2GetReal|fmi3GetFloat64)\(\['q', 'x_tip'.*unknown Float64 "
                                           r"value reference 987654"):
            x.step(0.0, DT)
        assert len(a.log_text().splitlines()) == 1  # the set and the step before it succeeded
        with pytest.raises(FMUError) as want:
            r.read()
        assert want.value.function == f"{a.get_name}(['q', 'x_tip', 'J', 'kappa', 'length', 'body'])"


def test_a_writer_of_another_instance_is_refused(fmu_paths) -> None:
    with _two(fmu_paths[2]) as ((a, _, r), (_, wb, _)):
        with pytest.raises(ParameterError, match="must belong to its instance 'SoftArm-fmi2.fmu'"):
            a.exchange(wb, r)


def test_without_a_compiler_the_python_calls_give_the_same_values(fmu_paths, no_compiler) -> None:
    assert X.library() is None
    assert "no C compiler found" in X.status() and "no-such-cc" in X.status()
    with _two(fmu_paths[2]) as (a, b):
        assert not a[0].exchange(a[1], a[2]).compiled
        _same_steps(a, b, 50)
        with pytest.raises(FMUError, match="fmi2DoStep"):
            a[0].exchange(a[1], a[2]).step(7.0, DT)

"""The fast FMU wrapper (softarm_fmu.fmi) against fmpy's own high-level calls."""
from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.errors import FMUError, ParameterError
from softarm_fmu.fmi import load_fmu, parse_element_name
from softarm_fmu.fmi.description import FMUFile
from softarm_fmu.variables import Q_START_DEFAULT, VARIABLES

OUTPUTS = ["q", "x_tip", "J", "kappa", "length", "body"]
Q_CMD = np.array([0.05, -0.02, 1.0, 0.2, 0.4, 1.5e5])


def test_parse_element_name() -> None:
    assert parse_element_name("r") == ("r", None)
    assert parse_element_name("tau[3]") == ("tau", (3,))
    assert parse_element_name(" J[2, 5] ") == ("J", (2, 5))
    for bad in ("tau[0]", "tau[", "tau]3[", "tau[a]"):
        with pytest.raises(ParameterError, match="tau"):
            parse_element_name(bad)


@pytest.mark.parametrize("version", [2, 3])
def test_variables_resolved_by_name_match_the_model_description(fmu_paths, version: int) -> None:
    from fmpy import read_model_description

    f = load_fmu(fmu_paths[version])
    md = {v.name: v for v in read_model_description(str(fmu_paths[version])).modelVariables}
    for v in VARIABLES:
        ref = f.variable(v.name)
        assert ref.shape == v.shape and ref.size == v.size
        if version == 2:
            names = v.element_names()
            assert list(ref.vrs) == [md[n].valueReference for n in names]
        else:
            assert ref.vrs == (md[v.name].valueReference,)
    assert f.variable("J").shape == (3, 6) and f.variable("body").shape[1] == 3
    np.testing.assert_array_equal(f.variable("q").start, Q_START_DEFAULT)
    with pytest.raises(KeyError, match="nonexistent"):
        f.variable("nonexistent")


def _run_fast(path: Path, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    f = load_fmu(path)
    names = [v.name for v in VARIABLES if v.name in OUTPUTS]  # declaration order
    inst = f.instantiate("fast")
    try:
        inst.set_parameters({"tau[3]": 0.02})
        inst.enter_initialization(0.0, n_steps * dt)
        inst.exit_initialization()
        rd, wr = inst.reader(names), inst.writer(["q_cmd"])
        wr["q_cmd"][:] = Q_CMD
        first = rd.read().copy()
        for k in range(n_steps):
            wr.write()
            inst.do_step(k * dt, dt)
        last = rd.read().copy()
        inst.terminate()
    finally:
        inst.free()
    return first, last


def _run_fmpy(path: Path, version: int, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    byname = {v.name: v for v in md.modelVariables}
    table = {v.name: v for v in VARIABLES}
    names = [v.name for v in VARIABLES if v.name in OUTPUTS]  # declaration order, as the reader
    unzip = extract(str(path))
    try:
        cls = FMU2Slave if version == 2 else FMU3Slave
        s = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="ref")
        s.instantiate()
        if version == 2:
            vr_out = [byname[e].valueReference for n in names for e in table[n].element_names()]
            s.setReal([byname["tau[3]"].valueReference], [0.02])
            s.setupExperiment(startTime=0.0, stopTime=n_steps * dt)
            s.enterInitializationMode()
            s.exitInitializationMode()
            s.setReal([byname[f"q_cmd[{j + 1}]"].valueReference for j in range(6)], list(Q_CMD))
            get = lambda: np.array(s.getReal(vr_out))  # noqa: E731
        else:
            n_vals = sum(table[n].size for n in names)
            tau = [float(x) for x in byname["tau"].start.split()]
            tau[2] = 0.02
            s.setFloat64([byname["tau"].valueReference], tau)
            s.enterInitializationMode(startTime=0.0, stopTime=n_steps * dt)
            s.exitInitializationMode()
            s.setFloat64([byname["q_cmd"].valueReference], list(Q_CMD))
            get = lambda: np.array(s.getFloat64([byname[n].valueReference for n in names], n_vals))  # noqa: E731
        first = get()
        for k in range(n_steps):
            s.doStep(k * dt, dt)
        last = get()
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return first, last


@pytest.mark.parametrize("version", [2, 3])
def test_fast_reads_equal_fmpy_high_level_reads(fmu_paths, version: int) -> None:
    n, dt = 40, 0.02
    fast0, fast1 = _run_fast(fmu_paths[version], n, dt)
    ref0, ref1 = _run_fmpy(fmu_paths[version], version, n, dt)
    np.testing.assert_array_equal(fast0, ref0)
    np.testing.assert_array_equal(fast1, ref1)
    assert not np.array_equal(fast0, fast1)  # the set-point did move the arm


@pytest.mark.parametrize("version", [2, 3])
def test_reader_views_are_shaped_and_share_the_buffer(fmu_paths, version: int) -> None:
    f = load_fmu(fmu_paths[version])
    with f.instantiate("views") as inst:
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        rd = inst.reader(OUTPUTS)
        flat = rd.read()
        assert rd["q"].shape == (6,) and rd["J"].shape == (3, 6) and rd["kappa"].shape == ()
        assert rd["body"].shape == (f.variable("body").shape[0], 3)
        np.testing.assert_array_equal(rd["q"], Q_START_DEFAULT)
        assert np.shares_memory(rd["J"], flat)
        # straight start: the tip is the last backbone point and lies straight above the base
        np.testing.assert_allclose(rd["x_tip"], rd["body"][-1], rtol=0, atol=1e-15)
        assert rd["x_tip"][0] == pytest.approx(0.0, abs=1e-15) and rd["x_tip"][2] == pytest.approx(float(rd["length"]))


@pytest.mark.parametrize("version", [2, 3])
def test_set_parameters_by_element_and_whole_array(fmu_paths, version: int) -> None:
    f = load_fmu(fmu_paths[version])
    tau0 = f.variable("tau").start
    with f.instantiate("params") as inst:
        inst.set_parameters({"tau[3]": 0.0, "rate_max": 0.0, "q_max[6]": 2.0e5, "r": 0.02})
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        expected = tau0.copy()
        expected[2] = 0.0
        np.testing.assert_array_equal(inst.get_float64("tau"), expected)
        np.testing.assert_array_equal(inst.get_float64("rate_max"), np.zeros(6))
        assert inst.get_float64("q_max")[5] == 2.0e5
        assert float(inst.get_float64("r")) == 0.02


@pytest.mark.parametrize("bad,match", [
    ({"nonexistent": 1.0}, "nonexistent"),
    ({"tau[7]": 0.0}, r"index \[7\] out of range for 'tau'"),
    ({"J[1,1]": 0.0}, "J"),            # an output, not a parameter
    ({"q_cmd[1]": 0.0}, "q_cmd"),      # an input, not a parameter
    ({"r": math.nan}, "'r'"),
    ({"tau": [0.0, 0.0]}, "'tau' has 6 elements"),
    ({"tau[2]": "fast"}, "tau"),
])
def test_bad_parameters_raise_parameter_error_naming_them(fmu_paths, bad, match) -> None:
    f = load_fmu(fmu_paths[2])
    with pytest.raises(ParameterError, match=match):
        f.resolve_parameters(bad)
    with f.instantiate("bad") as inst, pytest.raises(ParameterError, match=match):
        inst.set_parameters(bad)


@pytest.mark.parametrize("version", [2, 3])
def test_error_status_raises_fmu_error_with_the_fmus_log(fmu_paths, version: int) -> None:
    f = load_fmu(fmu_paths[version])
    with f.instantiate("err") as inst:
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        wr = inst.writer(["q_cmd"])
        wr["q_cmd"][:] = Q_CMD
        wr["q_cmd"][2] = math.nan
        with pytest.raises(FMUError) as ei:
            wr.write()
            inst.do_step(0.0, 0.02)
        msg = str(ei.value)
        assert "returned Error" in msg and "q_cmd[3]" in msg  # the FMU's own message, 1-based name
        assert any(s >= 3 for s, _, _ in inst.messages)


def test_a_copy_with_other_variable_names_is_read_by_name(fmu_paths, tmp_path: Path) -> None:
    """Value references come from the model description, not from our table."""
    from softarm_fmu.sim.cosim import check_interface

    src = fmu_paths[2]
    dst = tmp_path / "renamed.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="J[', b'name="Jacobian[')
            zout.writestr(item, data)
    f = load_fmu(dst)
    assert f.variable("Jacobian").shape == (3, 6)
    assert f.variable("Jacobian").vrs == load_fmu(src).variable("J").vrs
    with pytest.raises(FMUError, match=r"missing 'J'"):
        check_interface(f)


def test_log_messages_go_to_their_own_instance(fmu_paths) -> None:
    f = load_fmu(fmu_paths[2])
    with f.instantiate("good") as good, f.instantiate("bad") as bad:
        for inst in (good, bad):
            inst.enter_initialization(0.0, 1.0)
            inst.exit_initialization()
        w = bad.writer(["q_cmd"])
        w.values[:] = math.inf
        with pytest.raises(FMUError, match="q_cmd"):
            w.write()
            bad.do_step(0.0, 0.02)
        good.do_step(0.0, 0.02)
        assert any(s >= 3 for s, _, _ in bad.messages)
        assert not any(s >= 3 for s, _, _ in good.messages)


@pytest.mark.parametrize("version", [2, 3])
def test_set_float64_many_sets_what_set_float64_sets_one_by_one(fmu_paths, version: int) -> None:
    f = load_fmu(fmu_paths[version])
    values = {"tau": [0.1, 0.2, 0.0, 0.05, 0.3, 0.01], "r": 0.02, "rate_max": 7.0}
    got = []
    for many in (False, True):
        with f.instantiate("many") as inst:
            if many:
                inst.set_float64_many(values)
            else:
                for k, v in values.items():
                    inst.set_float64(k, v)
            inst.enter_initialization(0.0, 1.0)
            inst.exit_initialization()
            got.append({k: inst.get_float64(k).copy() for k in values})
    for k in values:
        np.testing.assert_array_equal(got[0][k], got[1][k])
    np.testing.assert_array_equal(got[1]["rate_max"], np.full(6, 7.0))  # the scalar broadcast


def test_set_float64_many_refuses_a_wrong_size_before_setting_anything(fmu_paths) -> None:
    f = load_fmu(fmu_paths[2])
    with f.instantiate("many-bad") as inst:
        with pytest.raises(ParameterError, match="'tau' has 6 elements, got 2 values"):
            inst.set_float64_many({"r": 0.03, "tau": [0.0, 0.0]})
        with pytest.raises(KeyError, match="nonexistent"):
            inst.set_float64_many({"r": 0.03, "nonexistent": 1.0})
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        np.testing.assert_array_equal(inst.get_float64("r").reshape(-1), f.variable("r").start)  # not set


@pytest.mark.parametrize("version", [2, 3])
def test_instances_sharing_the_library_are_independent(fmu_paths, version: int) -> None:
    """The instances after an FMU file's first share one loaded library; freeing any of them,
    the first (FMPy's, which unloads its own handle) included, leaves the others running, each
    with its own state (the tip path of its own set-point, as a fresh instance computes it)."""
    f = FMUFile(fmu_paths[version])  # not load_fmu's cached one: its first instance is made here

    def run(inst, q_cmd, steps, k0=0):
        w, rd = inst.writer(["q_cmd"]), inst.reader(["x_tip"])
        for k in range(k0, k0 + steps):
            w["q_cmd"][:] = q_cmd
            w.write()
            inst.do_step(k * 0.02, 0.02)
        return rd.read().copy()

    def started(name):
        inst = f.instantiate(name)
        inst.enter_initialization(0.0, 10.0)
        inst.exit_initialization()
        return inst

    other = Q_CMD.copy()
    other[0] = -0.05
    first, second, third = started("first"), started("second"), started("third")
    assert f.shared_library() is f.shared_library() and second._slave is third._slave is f.shared_library()
    assert first._slave is not f.shared_library()
    a = run(second, Q_CMD, 20)
    first.free()  # unloads FMPy's handle only
    b = run(third, other, 20)
    second.free()
    c = run(third, other, 20, k0=20)
    third.free()
    with started("fresh") as fresh:  # references: each set-point from the start, alone
        ref_a = run(fresh, Q_CMD, 20)
    with started("fresh-other") as fresh:
        ref_b = run(fresh, other, 20)
        ref_c = run(fresh, other, 20, k0=20)
    np.testing.assert_array_equal(a, ref_a)
    np.testing.assert_array_equal(b, ref_b)
    np.testing.assert_array_equal(c, ref_c)
    assert not np.array_equal(a, b)


def test_model_exchange_instances_unload_only_their_own_handle(fmu_paths) -> None:
    """A Model Exchange instance (FMPy's model) of the same FMU file opens the library and closes
    it once: the co-simulation instances sharing it keep running (it was closed twice before, which
    unloaded the library under them: a crash at the next instantiation)."""
    from softarm_fmu.fmi.me import MEInstance

    f = FMUFile(fmu_paths[2])
    f.instantiate("first").free()
    with f.instantiate("shared") as inst:
        for _ in range(3):
            MEInstance(f).free()
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        inst.do_step(0.0, 0.02)
    with f.instantiate("after") as inst:  # the shared library still loaded and working
        inst.enter_initialization(0.0, 1.0)
        inst.exit_initialization()
        np.testing.assert_array_equal(inst.get_float64("q"), Q_START_DEFAULT)

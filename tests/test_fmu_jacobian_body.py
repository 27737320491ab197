"""The FMU's backbone Jacobian ``J_body[k, i, j] = d body[k, i] / d q[j]``.

Every test runs on FMI 2.0 and 3.0, Co-Simulation and Model Exchange (CS: an
ideal-actuator instance put into each configuration by a step; ME: the states
set with SetContinuousStates).

* ``J_body`` agrees with the complex-step derivative of the reference model's
  backbone (``reference_model.body_jacobian_complex_step``, exact to rounding,
  no code shared with the C) to 1e-11 of each column's scale, and with central
  differences of the FMU's own ``body`` to 1e-7 of it -- at 200 random,
  straight (kappa = 0) and near-straight configurations.
* The tip row ``J_body[N-1]`` is ``J`` bit for bit; the base row is the
  identity's base columns and 0 elsewhere.
* Names, shape, units, value references and the model structure (as ``J``).
* Lazy evaluation: computed at the first read after a change of the states,
  never stale (steps, SetContinuousStates, FMU state restore, parameter change
  in initialisation), and a set-point change alone does not change it.
* Directional derivatives of ``J_body`` (second derivatives, hyper-dual) agree
  with central differences of the reference's exact ``J_body``; the tip row is
  the directional derivative of ``J``; FMI 3.0's adjoint is their transpose.
* fmpy validate and fmutool -check accept the FMUs.
* A build with another number of backbone points (``N_BODY = 5`` in a copy
  of the sources and the package) works: shapes, values, the tip row.

Column scale: ``scale[n, j] = max_{k, i} |J_body_ref[n, k, i, j]|`` (the size of
column ``j`` over the whole backbone at configuration ``n``); every error is
relative to it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

import reference_model as ref
from fmu_harness import (SoftArm, assert_close, ideal_cs, near_straight_configurations, open_fmu,
                         random_configurations, straight_configurations)
from softarm_fmu.fmu import validate as val
from softarm_fmu.variables import N_BODY, Q_MAX_DEFAULT, Q_MIN_DEFAULT, by_name

LO, HI = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
RANGE = HI - LO
#: Central-difference steps (as tests/test_fmu_jacobian.py).
H = 1e-4 * RANGE
#: Agreement with the complex step of the reference, relative to the column scale.
RTOL_CS = 1e-11
#: Agreement with central differences, relative to the column scale.
RTOL_CD = 1e-7
#: Directional derivatives vs central differences of the reference J_body, relative.
RTOL_DIR = 1e-6

COMBOS = [(2, "CS"), (2, "ME"), (3, "CS"), (3, "ME")]
IDS = [f"fmi{v}-{i}" for v, i in COMBOS]


@pytest.fixture(scope="module")
def fmu_files(fmu_paths):
    return {v: open_fmu(fmu_paths[v]) for v in (2, 3)}


@pytest.fixture(scope="module", params=COMBOS, ids=IDS)
def combo(request, fmu_files):
    v, iface = request.param
    return fmu_files[v], iface


def interior(qs: np.ndarray) -> np.ndarray:
    """At least two steps inside the range (q +- h stays inside, so CS does not clamp it)."""
    return np.clip(qs, LO + 2 * H, HI - 2 * H)


def configurations() -> np.ndarray:
    """200 random, 64 straight (f1 = f2 = f3) and 100 near-straight configurations."""
    return interior(np.vstack([random_configurations(200, seed=4242), straight_configurations(64, seed=43),
                               near_straight_configurations(100, seed=44)]))


def instance(fmu, iface: str) -> SoftArm:
    """An initialised instance: CS with ideal actuators, ME with the default ones."""
    if iface == "CS":
        return ideal_cs(fmu)
    inst = SoftArm(fmu, "ME", logging_on=False)
    inst.initialize()
    return inst


class Mover:
    """Puts an instance into configuration q (CS: one step to the set-point q; ME: the states)."""

    def __init__(self, inst: SoftArm) -> None:
        self.inst, self.t = inst, 0.0

    def __call__(self, q: np.ndarray) -> None:
        if self.inst.interface == "CS":
            self.inst.set("q_cmd", q)
            self.inst.do_step(self.t, 1e-3)
            self.t += 1e-3
        else:
            self.inst.set_states(q)


def sweep(fmu, iface: str, qs: np.ndarray, names=("body", "J", "J_body")) -> dict[str, np.ndarray]:
    """The outputs ``names`` at each configuration (one instance, one read per configuration)."""
    rows = {n: [] for n in names}
    with instance(fmu, iface) as inst:
        move = Mover(inst)
        for q in qs:
            move(q)
            got = inst.get_many(names)
            for n in names:
                rows[n].append(got[n])
    return {n: np.array(v) for n, v in rows.items()}


def column_scale(Jb: np.ndarray) -> np.ndarray:
    """max over points and rows of |J_body[..., j]|, shape (n, 1, 1, 6)."""
    return np.max(np.abs(Jb), axis=(1, 2), keepdims=True)


# --------------------------------------------------------------------------- declaration
def test_declared_like_J(fmu_files) -> None:
    """Shape (N, 3, 6); FMI 2.0 names J_body[k,i,j] (1-based, row-major VRs); FMI 3.0 three Dimensions."""
    v = by_name("J_body")
    assert v.shape == (N_BODY, 3, 6) and v.causality == "output" and v.variability == "continuous"
    assert v.units == by_name("J").units[:6] * (3 * N_BODY)
    md2 = fmu_files[2].md
    byname = {sv.name: sv for sv in md2.modelVariables}
    for k in range(N_BODY):
        for i in range(3):
            for j in range(6):
                sv = byname[f"J_body[{k + 1},{i + 1},{j + 1}]"]
                assert sv.valueReference == v.vr + (k * 3 + i) * 6 + j
                assert (sv.causality, sv.variability, sv.unit) == ("output", "continuous", by_name("J").units[j])
    assert sum(1 for n in byname if n.startswith("J_body[")) == N_BODY * 18
    with zipfile.ZipFile(fmu_files[3].path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    el = [e for e in root.find("ModelVariables") if e.get("name") == "J_body"]
    assert len(el) == 1 and el[0].tag == "Float64" and el[0].get("valueReference") == str(v.vr)
    assert [d.get("start") for d in el[0].findall("Dimension")] == [str(N_BODY), "3", "6"]
    assert el[0].get("unit") is None and "each row: 1, 1, m/N, m/N, m/N, m/Pa" in el[0].get("description")
    assert tuple(fmu_files[3].md.modelVariables[[m.name for m in fmu_files[3].md.modelVariables]
                                                 .index("J_body")].shape) == (N_BODY, 3, 6)


def test_model_structure_follows_J(fmu_files) -> None:
    """Outputs: J_body[k,i,j] depends on the states J[i,j] depends on; constant at the base point.
    FMI 3.0: the same dependencies as J; InitialUnknowns as J (parameters included)."""
    md2 = fmu_files[2].md
    out = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md2.outputs}
    init = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md2.initialUnknowns}
    for k in range(1, N_BODY + 1):
        for i in range(1, 4):
            for j in range(1, 7):
                name = f"J_body[{k},{i},{j}]"
                want = [] if k == 1 else out[f"J[{i},{j}]"]
                assert out[name] == want, name
                assert init[name] == ([] if k == 1 else init[f"J[{i},{j}]"]), name
    assert out["J_body[2,1,3]"] == ["q[3]", "q[4]", "q[5]", "q[6]"]
    md3 = fmu_files[3].md
    dep3 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md3.outputs}
    init3 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md3.initialUnknowns}
    assert dep3["J_body"] == dep3["J"] == ["q"]
    assert init3["J_body"] == init3["J"]


# --------------------------------------------------------------------------- values
def test_against_reference_and_central_differences(combo) -> None:
    """J_body vs the reference's complex step (1e-11) and central differences of the FMU's body (1e-7)."""
    fmu, iface = combo
    qs = configurations()
    n = len(qs)
    pert = [qs]
    for j in range(6):
        e = np.zeros(6)
        e[j] = H[j]
        pert += [qs + e, qs - e]
    got = sweep(fmu, iface, np.vstack(pert))
    Jb = got["J_body"][:n]
    assert Jb.shape == (n, N_BODY, 3, 6) and np.all(np.isfinite(Jb))
    Jcs = ref.body_jacobian_complex_step(qs)
    scale = column_scale(Jcs)
    assert np.all(scale > 0)
    err_cs = np.max(np.abs(Jb - Jcs) / scale)
    assert_close(Jb, Jcs, rtol=0, atol=RTOL_CS * scale)
    B = got["body"].reshape(13, n, N_BODY, 3)
    D = np.stack([(B[1 + 2 * j] - B[2 + 2 * j]) / (2 * H[j]) for j in range(6)], axis=-1)
    err_cd = np.max(np.abs(Jb - D) / scale)
    assert_close(Jb, D, rtol=0, atol=RTOL_CD * scale)
    # the FMU's body is the reference's body (so the differences are of the same function)
    assert_close(got["body"][:n], ref.kinematics(qs)["body"], rtol=0, atol=1e-14)
    print(f"FMI {fmu.version} {iface}: {n} configurations, max |J_body - J_cs|/scale = {err_cs:.2e}, "
          f"max |J_body - CD(body)|/scale = {err_cd:.2e}")


def test_tip_row_is_J_and_base_row_is_the_base(combo) -> None:
    fmu, iface = combo
    qs = configurations()
    got = sweep(fmu, iface, qs)
    Jb = got["J_body"]
    np.testing.assert_array_equal(Jb[:, -1], got["J"])  # bit for bit
    base = np.zeros((3, 6))
    base[0, 0] = base[1, 1] = 1.0
    np.testing.assert_array_equal(Jb[:, 0], np.broadcast_to(base, Jb[:, 0].shape))
    # every point's base columns are the identity's (the backbone translates with the base)
    np.testing.assert_array_equal(Jb[:, :, :, :2], np.broadcast_to(base[:, :2], Jb[:, :, :, :2].shape))
    # straight: no sideways motion from the pressure; point k rises by -l0/(E A) k/(N-1) per newton
    # of any tendon (it sits at s = l k/(N-1), l = l0 (1 + ((p - p0) A - sum f)/(E A)))
    st = interior(straight_configurations(16, seed=5))
    got = sweep(fmu, iface, st, names=("J_body", "length"))
    assert_close(got["J_body"][:, :, :2, 5], 0.0, rtol=0, atol=0)
    P = ref.Plant()
    dz_df = -P.l0 / (P.E * P.A) * np.arange(N_BODY) / (N_BODY - 1)
    for i in (2, 3, 4):
        assert_close(got["J_body"][:, :, 2, i], np.broadcast_to(dz_df, (len(st), N_BODY)), rtol=1e-13, atol=0)
    Jcs = ref.body_jacobian_complex_step(st)
    assert_close(got["J_body"], Jcs, rtol=0, atol=RTOL_CS * column_scale(Jcs))


# --------------------------------------------------------------------------- lazy, never stale
def test_lazy_values_follow_every_change(combo) -> None:
    fmu, iface = combo
    qa, qb = interior(random_configurations(2, seed=77))
    want_a, want_b = ref.body_jacobian_complex_step(np.array([qa, qb]))
    tol = RTOL_CS * column_scale(np.array([want_a, want_b]))
    with instance(fmu, iface) as inst:
        move = Mover(inst)
        move(qa)
        a = inst.get("J_body")
        assert_close(a, want_a, rtol=0, atol=tol[0])
        # a set-point alone changes neither the configuration nor J_body (ME: q stays)
        inst.set("q_cmd", qb)
        np.testing.assert_array_equal(inst.get("J_body"), a)
        saved, t_saved = inst.get_fmu_state(), move.t
        move(qb)
        x_tip_b = inst.get("x_tip")  # the eager outputs first: J_body is still due
        b = inst.get("J_body")
        assert_close(b, want_b, rtol=0, atol=tol[1])
        assert np.max(np.abs(b - a)) > 1e-6
        np.testing.assert_array_equal(b[-1], inst.get("J"))
        assert_close(x_tip_b, ref.tip_position(qb), rtol=0, atol=1e-14)
        inst.set_fmu_state(saved)  # restored: J_body of the saved configuration
        move.t = t_saved
        np.testing.assert_array_equal(inst.get("J_body"), a)
        data = inst.serialize(saved)
        move(qb)
        np.testing.assert_array_equal(inst.get("J_body"), b)
        again = inst.deserialize(data)
        inst.set_fmu_state(again)
        move.t = t_saved
        np.testing.assert_array_equal(inst.get("J_body"), a)
        inst.free_fmu_state(again)
        inst.free_fmu_state(saved)
        # element by element (FMI 2.0: one scalar per call) gives the same numbers
        if fmu.version == 2:
            vrs = fmu.vrs["J_body"]
            els = np.array([inst.slave.getReal([vr])[0] for vr in vrs[::37]])
            np.testing.assert_array_equal(els, a.reshape(-1)[::37])


def test_parameters_set_in_initialisation_are_used(fmu_files) -> None:
    """J_body read in Initialization Mode, then with other parameters: the values follow."""
    plant = ref.Plant(r=0.02, E=8e4, p0=9e4, l0=0.12)
    q = np.array([0.1, -0.2, 1.0, 2.5, 0.3, 1.6e5])
    want = ref.body_jacobian_complex_step(q, plant)
    for v, fmu in fmu_files.items():
        with SoftArm(fmu, "CS", logging_on=False) as inst:
            inst.enter_initialization()
            default = inst.get("J_body")  # at the start values, default parameters
            assert_close(default, ref.body_jacobian_complex_step(np.array(by_name("q").start)), rtol=0,
                         atol=1e-11 * np.max(np.abs(default), axis=(0, 1)))
            for name in ("r", "E", "p0", "l0"):
                inst.set(name, getattr(plant, name))
            inst.set("q", q)
            got = inst.get("J_body")
            assert_close(got, want, rtol=0, atol=RTOL_CS * np.max(np.abs(want), axis=(0, 1)))
            inst.exit_initialization()
            np.testing.assert_array_equal(inst.get("J_body"), got)


def test_cannot_be_set(fmu_files) -> None:
    from fmu_harness import ERROR, call_status

    for v, fmu in fmu_files.items():
        with ideal_cs(fmu) as inst:
            vr = fmu.vrs["J_body"]
            st = call_status(lambda: inst.slave.setReal(vr[:1], [0.0]) if v == 2
                             else inst.slave.setFloat64(vr, [0.0] * (N_BODY * 18)))
            assert st == ERROR
            text = inst.log_text()
            assert ("J_body[1,1,1] (value reference" if v == 2 else "J_body (value reference") in text, text
            assert "calculated output and cannot be set" in text, text


# --------------------------------------------------------------------------- directional derivatives
def _reference_dir(q: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Central difference of the reference's exact J_body along seed (step 1e-4 of the range)."""
    h = 1e-4
    d = seed * RANGE
    return (ref.body_jacobian_complex_step(q + h * d) - ref.body_jacobian_complex_step(q - h * d)) / (2 * h)


def test_directional_derivatives_are_second_derivatives(combo) -> None:
    """d J_body along unit and random seeds of q (hyper-dual second derivatives) vs the reference;
    zero along q_cmd and the base; the tip row is the directional derivative of J."""
    fmu, iface = combo
    rng = np.random.default_rng(5)
    qs = interior(np.vstack([random_configurations(12, seed=55), straight_configurations(4, seed=56),
                             near_straight_configurations(4, seed=57)]))
    worst = 0.0
    with instance(fmu, iface) as inst:
        move = Mover(inst)
        for q in qs:
            move(q)
            seeds = [np.eye(6)[j] for j in range(6)] + [rng.uniform(-1, 1, 6)]
            for s in seeds:
                dq = s * RANGE
                got = inst.directional_derivative(["J_body", "J"], ["q"], dq)
                dJb, dJ = got[:N_BODY * 18].reshape(N_BODY, 3, 6), got[N_BODY * 18:].reshape(3, 6)
                np.testing.assert_array_equal(dJb[-1], dJ)
                want = _reference_dir(q, s)
                scale = np.max(np.abs(want))
                if s[2:].any():
                    worst = max(worst, float(np.max(np.abs(dJb - want)) / scale))
                    assert_close(dJb, want, rtol=0, atol=RTOL_DIR * scale)
                else:  # a base move does not change any Jacobian
                    np.testing.assert_array_equal(dJb, 0.0)
            zero = inst.directional_derivative(["J_body"], ["q_cmd"], rng.uniform(-1, 1, 6) * RANGE)
            np.testing.assert_array_equal(zero, 0.0)
    print(f"FMI {fmu.version} {iface}: max |dJ_body - CD(J_body_ref)|/scale = {worst:.2e}")


def test_fmi3_adjoint_is_the_transposed_directional_derivative(fmu_files) -> None:
    fmu = fmu_files[3]
    rng = np.random.default_rng(9)
    q = interior(random_configurations(1, seed=91))[0]
    n_out = N_BODY * 18
    for iface in ("CS", "ME"):
        with instance(fmu, iface) as inst:
            Mover(inst)(q)
            A = np.stack([inst.directional_derivative(["J_body"], ["q"], e) for e in np.eye(6)], axis=-1)
            w = rng.uniform(-1, 1, n_out)
            got = np.asarray(inst.slave.getAdjointDerivative(fmu.vrs["J_body"], fmu.vrs["q"], list(w),
                                                             nSensitivity=6), dtype=float)
            assert_close(got, A.T @ w, rtol=0, atol=1e-13 * (np.abs(A).T @ np.abs(w)) + 1e-300)


# --------------------------------------------------------------------------- validators
@pytest.mark.parametrize("v", [2, 3])
def test_fmpy_validate_and_fmutool_check_pass(fmu_paths, v) -> None:
    for verdict in (val.check_fmpy(fmu_paths[v]), val.check_fmutool(fmu_paths[v])):
        assert verdict.status == "PASS", verdict


# --------------------------------------------------------------------------- another N
_OTHER_N = 5

_CHILD = r"""
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])  # tests/ (harness, reference model)
from softarm_fmu.fmu.build import build_fmu
from softarm_fmu.variables import N_BODY
import fmu_harness as h, reference_model as ref
out = {"N_BODY": N_BODY}
qs = np.clip(np.vstack([h.random_configurations(40, seed=1), h.straight_configurations(8, seed=2)]),
             np.array(h.Q_MIN_DEFAULT) + 1e-3, np.array(h.Q_MAX_DEFAULT) - 1e-3)
for v in (2, 3):
    f = h.open_fmu(build_fmu(v, sys.argv[2]))
    with h.ideal_cs(f) as inst:
        rows = []
        for k, q in enumerate(qs):
            inst.set("q_cmd", q)
            inst.do_step(k * 1e-3, 1e-3)
            rows.append(inst.get_many(["body", "J", "J_body"]))
    Jb = np.array([r["J_body"] for r in rows])
    Jcs = ref.body_jacobian_complex_step(qs, n_body=N_BODY)
    scale = np.max(np.abs(Jcs), axis=(1, 2), keepdims=True)
    out[str(v)] = {
        "shape": list(Jb.shape),
        "body_err": float(np.max(np.abs(np.array([r["body"] for r in rows])
                                        - ref.kinematics(qs, n_body=N_BODY)["body"]))),
        "rel_err_cs": float(np.max(np.abs(Jb - Jcs) / scale)),
        "tip_is_J": bool(np.array_equal(Jb[:, -1], np.array([r["J"] for r in rows]))),
        "n_names": sum(1 for m in f.md.modelVariables if m.name.startswith("J_body")),
    }
print(json.dumps(out))
"""


def test_build_with_another_number_of_backbone_points(tmp_path) -> None:
    """N_BODY = 5 in a copy of softarm_fmu/ and fmu_src/: vr.h, both model descriptions and the C model
    follow (SA_NBODY comes from vr.h), J_body is (5, 3, 6), exact, and its tip row is J."""
    from softarm_fmu.resources import project_root

    root = project_root()
    work = tmp_path / "root"
    shutil.copytree(root / "softarm_fmu", work / "softarm_fmu",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(root / "fmu_src", work / "fmu_src", ignore=shutil.ignore_patterns("*.o", "*.so"))
    var = work / "softarm_fmu" / "variables.py"
    text = var.read_text()
    assert text.count("\nN_BODY = 11\n") == 1
    var.write_text(text.replace("\nN_BODY = 11\n", f"\nN_BODY = {_OTHER_N}\n"))
    env = {**os.environ, "PYTHONPATH": str(work), "SOFTARM_ROOT": str(work),
           "SOFTARM_BUILD_DIR": str(tmp_path / "build")}
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(Path(__file__).parent), str(tmp_path / "build")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["N_BODY"] == _OTHER_N
    assert f"#define SOFTARM_N_BODY {_OTHER_N}" in (work / "fmu_src" / "SoftArm" / "vr.h").read_text()
    for v in ("2", "3"):
        r = res[v]
        assert r["shape"] == [48, _OTHER_N, 3, 6], r
        assert r["tip_is_J"], r
        assert r["body_err"] < 1e-14 and r["rel_err_cs"] < RTOL_CS, r
        assert r["n_names"] == (_OTHER_N * 18 if v == "2" else 1), r
    # the checkout's own files are untouched
    assert f"#define SOFTARM_N_BODY {N_BODY}" in (root / "fmu_src" / "SoftArm" / "vr.h").read_text()

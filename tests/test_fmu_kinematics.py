"""The FMU's configuration outputs against the independent reference.

``kappa``, ``phi``, ``length``, ``x_tip``, ``t_tip`` and ``body`` must agree
with :mod:`reference_model` (a numpy transcription of docs/model.md#kinematics and #actuator-dynamics) to
1e-12 relative at >= 1000 random configurations spread over the full actuator
ranges, at the corners of the range box and at exactly straight
configurations (equal tendon tensions), for FMI 2.0 and 3.0.

"Relative" is relative to the norm of the whole output (the 3-vector for
``x_tip``/``t_tip``, the 11 x 3 array for ``body``), so components that happen
to be near zero do not need absurd precision.  ``phi`` is an angle with the
natural scale 1 rad: it is compared with ``atol = 1e-12`` rad besides
``rtol = 1e-12``, and modulo 2 pi.

The configurations are applied through ideal actuators in Co-Simulation
(``tau = 0``, ``rate_max = 0``: after any step the state is the clamped
set-point, here the set-point itself), and, for Model Exchange, by setting the
continuous states directly.
"""
from __future__ import annotations

import numpy as np
import pytest

import reference_model as ref
from fmu_harness import (FMUFile, SoftArm, assert_close, box_corners, fmu_file,  # noqa: F401 (fixture)
                         ideal_cs, near_straight_configurations, random_configurations,
                         straight_configurations, sweep_cs)
from softarm_fmu.variables import Q_START_DEFAULT

#: Required agreement with the reference (relative to the output's norm).
RTOL = 1e-12
#: Absolute tolerance for phi [rad].
PHI_ATOL = 1e-12
#: Number of random configurations.
N_RANDOM = 1000
#: Outputs compared by their norm.
VECTOR_OUTPUTS = ("x_tip", "t_tip", "body", "length", "kappa")


def relative_errors(fmu: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-configuration ``|fmu - ref| / |ref|`` of each output (phi: see module doc)."""
    out = {}
    for name in VECTOR_OUTPUTS:
        a, b = np.asarray(fmu[name]), np.asarray(want[name])
        axes = tuple(range(1, b.ndim))
        num = np.sqrt(np.sum((a - b) ** 2, axis=axes)) if axes else np.abs(a - b)
        den = np.sqrt(np.sum(b**2, axis=axes)) if axes else np.abs(b)
        out[name] = np.where(den > 0, num / np.where(den > 0, den, 1.0), num)
    d = np.angle(np.exp(1j * (np.asarray(fmu["phi"]) - want["phi"])))
    out["phi"] = np.abs(d) / np.maximum(np.abs(want["phi"]), PHI_ATOL / RTOL)
    return out


def assert_agrees(fmu: dict[str, np.ndarray], want: dict[str, np.ndarray], rtol: float = RTOL) -> dict[str, float]:
    """Assert every output agrees to ``rtol`` (relative to its norm); return the max errors."""
    errs = relative_errors(fmu, want)
    worst = {k: float(np.max(v)) for k, v in errs.items()}
    for name, e in errs.items():
        i = int(np.argmax(e))
        np.testing.assert_array_less(
            e, rtol, err_msg=f"{name}: worst relative error {e[i]:.3e} at configuration #{i}: "
                             f"FMU {np.asarray(fmu[name])[i]!r} vs reference {np.asarray(want[name])[i]!r}")
    return worst


def test_reference_detects_wrong_sign() -> None:
    """The comparison is able to fail: the paper's printed sign (+f_i) is rejected."""
    q = random_configurations(50, seed=7)
    good = ref.kinematics(q)
    flipped = q.copy()
    flipped[:, 2:5] *= -1.0                      # M with +f_i bends the other way ...
    bad = ref.kinematics(flipped)
    bad["length"] = good["length"]               # ... (keep only the bending wrong)
    with pytest.raises(AssertionError):
        assert_agrees(bad, good)


def test_random_configurations_cs(fmu_file: FMUFile) -> None:
    """>= 1000 random configurations and the 64 range corners, Co-Simulation."""
    qs = np.vstack([random_configurations(N_RANDOM, seed=2024), box_corners()])
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    np.testing.assert_array_equal(got["q"], qs, err_msg="ideal actuator state != set-point")
    worst = assert_agrees(got, ref.kinematics(qs))
    assert len(qs) >= 1000
    print(f"FMI {fmu_file.version} CS, {len(qs)} configurations, max relative errors: {worst}")


def test_random_configurations_me(fmu_file: FMUFile) -> None:
    """Model Exchange: the outputs as functions of the continuous states."""
    qs = np.vstack([random_configurations(300, seed=99), box_corners()])
    with SoftArm(fmu_file, "ME", logging_on=False) as inst:
        inst.initialize()
        inst.set_time(0.0)
        rows = []
        for q in qs:
            inst.set_states(q)
            rows.append(inst.get_many(("q", "kappa", "phi", "length", "x_tip", "t_tip", "body")))
    got = {n: np.array([r[n] for r in rows]) for n in rows[0]}
    np.testing.assert_array_equal(got["q"], qs, err_msg="output q != continuous states")
    worst = assert_agrees(got, ref.kinematics(qs))
    print(f"FMI {fmu_file.version} ME, max relative errors: {worst}")


def test_start_configuration(fmu_file: FMUFile) -> None:
    """Right after initialisation (no step) the outputs belong to the start values of q."""
    with SoftArm(fmu_file, "CS", logging_on=False) as inst:
        inst.initialize()
        got = inst.get_many(("q", "kappa", "phi", "length", "x_tip", "t_tip", "body"))
    np.testing.assert_array_equal(got["q"], Q_START_DEFAULT)
    want = ref.kinematics(np.array(Q_START_DEFAULT))
    assert_agrees({k: v[None] for k, v in got.items()}, {k: np.asarray(v)[None] for k, v in want.items()})


def test_straight_configurations(fmu_file: FMUFile) -> None:
    """Equal tensions: exactly straight (kappa = 0, phi = 0), tip above the base, tangent +z."""
    qs = straight_configurations(200, seed=5)
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    want = ref.kinematics(qs)
    np.testing.assert_array_equal(want["kappa"], 0.0)  # the reference is exactly straight too
    assert_agrees(got, want)
    assert_close(got["kappa"], 0.0, rtol=0, atol=0, err_msg="kappa at equal tensions")
    assert_close(got["phi"], 0.0, rtol=0, atol=0, err_msg="phi at equal tensions")
    l = got["length"]
    assert_close(got["x_tip"][:, :2], qs[:, :2], rtol=0, atol=1e-15)
    assert_close(got["x_tip"][:, 2], l, rtol=1e-15, atol=0)
    assert_close(got["t_tip"], np.tile([0.0, 0.0, 1.0], (len(qs), 1)), rtol=0, atol=1e-15)
    s = l[:, None] * np.arange(11) / 10.0
    assert_close(got["body"][:, :, 2], s, rtol=1e-15, atol=1e-17)
    assert_close(got["body"][:, :, :2], np.repeat(qs[:, None, :2], 11, axis=1), rtol=0, atol=1e-15)


def test_near_straight_configurations(fmu_file: FMUFile) -> None:
    """Tensions 1e-15 .. 1 N from equal (theta = 1e-16 .. 1): shape outputs to 1e-12 of their norm.

    kappa and phi are ill-conditioned there in any evaluation order: k comes
    from a sum of terms of size r f / (E I) that cancel, so its absolute error
    is ~ eps r f / (E I) whatever the code does.  kappa is therefore compared
    with ``atol = 1e-12 * KAPPA_SCALE`` (KAPPA_SCALE = r f_max / (E I), the largest
    curvature, 15.7 1/m) and phi -- whose sensitivity to errors in k is 1/kappa --
    with ``atol = 1e-12 (1 + KAPPA_SCALE / kappa)``.
    """
    qs = near_straight_configurations(400, seed=77)
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    want = ref.kinematics(qs)
    shape = {k: v for k, v in got.items() if k in ("x_tip", "t_tip", "body", "length")}
    errs = relative_errors({**shape, "kappa": want["kappa"], "phi": want["phi"]}, want)
    for name in shape:
        np.testing.assert_array_less(errs[name], RTOL, err_msg=name)
    plant = ref.Plant()
    kappa_scale = plant.r * 5.0 / (plant.E * plant.I)
    assert_close(got["kappa"], want["kappa"], rtol=0, atol=1e-12 * kappa_scale)
    dphi = np.abs(np.angle(np.exp(1j * (got["phi"] - want["phi"]))))
    np.testing.assert_array_less(dphi, 1e-12 * (1.0 + kappa_scale / want["kappa"]))
    print(f"FMI {fmu_file.version} near straight: max relative errors "
          f"{ {k: float(np.max(errs[k])) for k in shape} }, "
          f"max |d kappa| = {np.max(np.abs(got['kappa'] - want['kappa'])):.2e} 1/m")


def test_non_default_parameters(fmu_file: FMUFile) -> None:
    """Other r, E, p0, l0 (set before initialisation) enter the outputs as in the reference."""
    plant = ref.Plant(r=0.02, E=1.3e5, p0=0.9e5, l0=0.12)
    qs = random_configurations(100, seed=11)
    with ideal_cs(fmu_file, r=plant.r, E=plant.E, p0=plant.p0, l0=plant.l0) as inst:
        got = sweep_cs(inst, qs)
    assert_agrees(got, ref.kinematics(qs, plant))
    with pytest.raises(AssertionError):  # and they matter: the defaults do not fit
        assert_agrees(got, ref.kinematics(qs))


def test_tendon_three_pulls_towards_plus_x(fmu_file: FMUFile) -> None:
    """Pulling tendon 3 alone bends the tip towards +x (docs/model.md#conventions: the physical sign)."""
    f3 = np.linspace(0.05, 5.0, 40)
    qs = np.zeros((len(f3), 6))
    qs[:, 0], qs[:, 1] = 0.3, -0.2
    qs[:, 4] = f3
    qs[:, 5] = 1.5e5
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    dx = got["x_tip"][:, 0] - qs[:, 0]
    assert np.all(dx > 0.0), f"tip not on the +x side of the base: {dx}"
    assert_close(got["x_tip"][:, 1], qs[:, 1], rtol=0, atol=1e-15)
    assert_close(got["phi"], 0.0, rtol=0, atol=1e-15)

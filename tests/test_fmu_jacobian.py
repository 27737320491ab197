"""The FMU's Jacobian J = d x_tip / d q.

* J agrees with central differences of ``x_tip`` -- of the reference model
  (at 1000+ configurations) and of the FMU's own ``x_tip`` -- everywhere,
  including straight configurations.
* J agrees with the complex-step derivative of the reference model, which is
  exact to rounding (no step-size error), to 1e-11 of each column's norm.
* No NaN or Inf in any output over a grid of the ranges (straight
  configurations and range corners included).
* Pulling tendon 3 alone moves the tip towards +x: ``J[1,5] > 0`` at every
  straight configuration.

Central-difference tolerance
----------------------------
With step ``h_j`` the central difference of a smooth ``x`` has the error
``h_j^2/6 |d^3x/dq_j^3| + (rounding) eps |x| / h_j``.  The steps are
``h_j = 1e-4 * range_j``.  The third derivatives are bounded from the
reference model itself by a third-difference stencil with a 10 times larger
step (max over the configurations) and the tolerance is

    atol_j = 4 (h_j^2 M3_j / 6 + 4 eps max|x| / h_j)

-- a factor 4 above the error model, far below the size of J's entries
(a deliberately perturbed J fails, see ``test_tolerance_can_fail``).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import reference_model as ref
from fmu_harness import (FMUFile, assert_close, box_corners, fmu_file, ideal_cs,  # noqa: F401 (fixture)
                         near_straight_configurations, random_configurations, straight_configurations,
                         sweep_cs)
from softarm_fmu.variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT

EPS = np.finfo(float).eps
RANGE = np.array(Q_MAX_DEFAULT) - np.array(Q_MIN_DEFAULT)
#: Central-difference steps.
H = 1e-4 * RANGE
#: Complex-step agreement, relative to the column norm of J.
RTOL_CS = 1e-11


def third_derivative_bound(qs: np.ndarray) -> np.ndarray:
    """max over ``qs`` of |d^3 x_tip / d q_j^3| (per column j), by a third difference."""
    Hs = 10.0 * H
    out = np.zeros(6)
    for j in range(6):
        e = np.zeros(6)
        e[j] = Hs[j]
        f = lambda d: ref.tip_position(qs + d * e)  # noqa: E731
        d3 = (f(2) - 2 * f(1) + 2 * f(-1) - f(-2)) / (2 * Hs[j] ** 3)
        out[j] = np.max(np.abs(d3))
    return out


def cd_tolerance(qs: np.ndarray, x_max: float) -> np.ndarray:
    """Per-column absolute tolerance of a central difference (see module doc)."""
    return 4.0 * (H**2 * third_derivative_bound(qs) / 6.0 + 4.0 * EPS * x_max / H)


def reference_cd(qs: np.ndarray) -> np.ndarray:
    """Central differences of the reference x_tip, shape (n, 3, 6)."""
    cols = []
    for j in range(6):
        e = np.zeros(6)
        e[j] = H[j]
        cols.append((ref.tip_position(qs + e) - ref.tip_position(qs - e)) / (2 * H[j]))
    return np.stack(cols, axis=-1)


def interior(qs: np.ndarray) -> np.ndarray:
    """Move configurations at least one step inside the range (so q +- h stays valid)."""
    lo = np.array(Q_MIN_DEFAULT) + 2 * H
    hi = np.array(Q_MAX_DEFAULT) - 2 * H
    return np.clip(qs, lo, hi)


def test_tolerance_can_fail() -> None:
    """A J off by 1e-6 of a column's entries is rejected by the central-difference tolerance."""
    qs = interior(random_configurations(200, seed=3))
    tol = cd_tolerance(qs, x_max=2.0)
    J = ref.jacobian_complex_step(qs)
    assert_close(J, reference_cd(qs), rtol=0, atol=tol)
    bad = J * (1.0 + 1e-6)
    with pytest.raises(AssertionError):
        assert_close(bad, reference_cd(qs), rtol=0, atol=tol)


def test_jacobian_vs_reference(fmu_file: FMUFile) -> None:
    """FMU J vs central differences and the complex step of the reference (1000+ configurations)."""
    qs = interior(np.vstack([random_configurations(1000, seed=2025), box_corners(),
                             straight_configurations(64, seed=8)]))
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    J = got["J"]
    assert np.all(np.isfinite(J))
    # complex step: exact to rounding
    Jcs = ref.jacobian_complex_step(qs)
    col = np.linalg.norm(Jcs, axis=1, keepdims=True)
    err_cs = np.max(np.abs(J - Jcs) / col)
    assert_close(J, Jcs, rtol=0, atol=RTOL_CS * col)
    # central differences
    tol = cd_tolerance(qs, x_max=float(np.max(np.abs(got["x_tip"]))))
    D = reference_cd(qs)
    assert_close(J, D, rtol=0, atol=tol)
    print(f"FMI {fmu_file.version}: max |J - J_cs|/|col| = {err_cs:.2e}; "
          f"max |J - CD|/tol per column = {np.max(np.abs(J - D) / tol, axis=(0, 1))}")


def test_jacobian_near_straight(fmu_file: FMUFile) -> None:
    """Tensions 1e-15 .. 1 N from equal: J stays exact (complex step) and smooth (central differences)."""
    qs = interior(near_straight_configurations(300, seed=19))
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    J = got["J"]
    Jcs = ref.jacobian_complex_step(qs)
    col = np.linalg.norm(Jcs, axis=1, keepdims=True)
    assert_close(J, Jcs, rtol=0, atol=RTOL_CS * col)
    tol = cd_tolerance(qs, x_max=float(np.max(np.abs(got["x_tip"]))))
    assert_close(J, reference_cd(qs), rtol=0, atol=tol)
    print(f"FMI {fmu_file.version} near straight: max |J - J_cs|/|col| = {np.max(np.abs(J - Jcs) / col):.2e}")


def test_jacobian_vs_fmu_central_differences(fmu_file: FMUFile) -> None:
    """FMU J vs central differences of the FMU's own x_tip (random and straight configurations)."""
    qs = interior(np.vstack([random_configurations(60, seed=31), straight_configurations(20, seed=4)]))
    pert = [qs]
    for j in range(6):
        e = np.zeros(6)
        e[j] = H[j]
        pert += [qs + e, qs - e]
    with ideal_cs(fmu_file) as inst:
        res = sweep_cs(inst, np.vstack(pert))
    n = len(qs)
    X = res["x_tip"].reshape(13, n, 3)
    J = res["J"][:n]
    D = np.stack([(X[1 + 2 * j] - X[2 + 2 * j]) / (2 * H[j]) for j in range(6)], axis=-1)
    tol = cd_tolerance(qs, x_max=float(np.max(np.abs(X))))
    assert_close(J, D, rtol=0, atol=tol)
    print(f"FMI {fmu_file.version}: max |J - CD_fmu|/tol per column = {np.max(np.abs(J - D) / tol, axis=(0, 1))}")


def test_finite_on_grid(fmu_file: FMUFile) -> None:
    """No NaN / Inf in any output on a 2 x 2 x 7 x 7 x 7 x 7 grid of the ranges (edges included)."""
    lo, hi = np.array(Q_MIN_DEFAULT), np.array(Q_MAX_DEFAULT)
    axes = [np.linspace(lo[j], hi[j], 2 if j < 2 else 7) for j in range(6)]
    qs = np.array(list(itertools.product(*axes)))
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    for name, v in got.items():
        bad = ~np.isfinite(v.reshape(len(qs), -1)).all(axis=1)
        assert not bad.any(), f"{name} not finite at q = {qs[bad][:3]}"
    Jcs = ref.jacobian_complex_step(qs)
    col = np.linalg.norm(Jcs, axis=1, keepdims=True)
    assert_close(got["J"], Jcs, rtol=0, atol=RTOL_CS * col)


def test_tendon_three_column_positive_x(fmu_file: FMUFile) -> None:
    """At straight configurations dx_tip/df3 > 0 and dy_tip/df3 = 0: tendon 3 pulls towards +x."""
    qs = interior(straight_configurations(50, seed=12))
    with ideal_cs(fmu_file) as inst:
        got = sweep_cs(inst, qs)
    assert np.all(got["J"][:, 0, 4] > 0.0), got["J"][:, 0, 4]
    assert_close(got["J"][:, 1, 4], 0.0, rtol=0, atol=1e-15)
    # and the other two tendons pull away from +x, symmetrically in y
    assert np.all(got["J"][:, 0, 2] < 0.0) and np.all(got["J"][:, 0, 3] < 0.0)
    assert_close(got["J"][:, 1, 2], -got["J"][:, 1, 3], rtol=1e-14, atol=0)

"""Margins of discrete loops against independent computations.

The loops here are written down as polynomials, independently of the state-space code of
``softarm_fmu.analysis.loops``: a single first-order lag ``g(z) = (1 - a)/(z - a)`` behind
the PD-stop controller ``C(z) = dt^2 K_P z^2 / ((z - 1)(z - 1 + dt K_D))`` or the
null-space controller ``c(z) = lambda dt^2 K_Pz z / ((z - 1)(z - lambda (1 - dt K_Dz)))``.
Each margin is checked against

* the Schur-Cohn (Jury) test of the characteristic polynomial ``den + k num`` (gain margin),
  and ``den z^d + num`` (integer delays: delay margin);
* the unit-circle roots of ``num(z) num(1/z) - den(z) den(1/z)`` (gain crossover, closed
  form) and the phase of ``L`` there (phase margin);
* a brute-force dense grid for ``1/Ms`` and the disk margin;
* the roots of ``den + num`` (closed-loop poles).
"""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from softarm_fmu.analysis.loops import NullGains, PDGains, null_controller, pd_controller
from softarm_fmu.analysis.margins import critical_gain, closed_loop_poles, siso_margins

DT = 0.02


# --------------------------------------------------------------------------- independent tools


def schur_cohn_stable(p: np.ndarray) -> bool:
    """All roots of the real polynomial ``p`` (highest power first) strictly inside |z| < 1.

    Schur-Cohn recursion (equivalent to Jury's table): with ``k = p[-1] / p[0]`` the
    polynomial is Schur stable iff ``|k| < 1`` and ``(p - k rev(p))[:-1]`` is.
    """
    p = np.trim_zeros(np.asarray(p, float), "f")
    while len(p) > 1:
        k = p[-1] / p[0]
        if abs(k) >= 1.0:
            return False
        p = (p - k * p[::-1])[:-1]
    return True


def pd_poly(K_P: float, K_D: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    a = math.exp(-DT / tau)
    num = np.polymul([DT * DT * K_P, 0.0, 0.0], [1.0 - a])
    den = np.polymul(np.polymul([1.0, -1.0], [1.0, -1.0 + DT * K_D]), [1.0, -a])
    return num, den


def null_poly(K_Pz: float, K_Dz: float, lam: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    a = math.exp(-DT / tau)
    alpha = lam * (1.0 - DT * K_Dz)
    num = np.polymul([lam * DT * DT * K_Pz, 0.0], [1.0 - a])
    den = np.polymul(np.polymul([1.0, -1.0], [1.0, -alpha]), [1.0, -a])
    return num, den


def padded(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = max(len(num), len(den))
    return np.pad(num, (n - len(num), 0)), np.pad(den, (n - len(den), 0))


def evaluate(num: np.ndarray, den: np.ndarray, w: np.ndarray) -> np.ndarray:
    z = np.exp(1j * w * DT)
    return np.polyval(num, z) / np.polyval(den, z)


def crossover_closed_form(num: np.ndarray, den: np.ndarray) -> list[float]:
    """Gain crossovers: unit-circle roots of z^n (num(z)num(1/z) - den(z)den(1/z))."""
    num, den = padded(num, den)
    P = np.convolve(num, num[::-1]) - np.convolve(den, den[::-1])  # z^n * (...)
    r = np.roots(P)
    on = r[np.abs(np.abs(r) - 1.0) < 1e-7]
    w = np.angle(on) / DT
    return sorted(float(x) for x in w if 1e-9 < x <= math.pi / DT)


def loop_of(num: np.ndarray, den: np.ndarray) -> ct.TransferFunction:
    return ct.tf(num, den, DT)


CASES = [
    ("pd", (4.0, 4.0, 0.1)),
    ("pd", (6.0, 4.5, 0.1)),
    ("pd", (25.0, 3.0, 0.1)),     # small delay margin (~2.7 samples)
    ("pd", (9.0, 5.0, 0.05)),
    ("null", (1.0, 2.0, 1.0, 0.05)),
    ("null", (1.0, 1.8, 1.0, 0.1)),
    ("null", (20.0, 5.0, 1.0, 0.05)),
    ("null", (20.0, 2.0, 0.5, 0.05)),
]


def case_poly(kind: str, args: tuple) -> tuple[np.ndarray, np.ndarray]:
    return pd_poly(*args) if kind == "pd" else null_poly(*args)


def case_loop(kind: str, args: tuple) -> ct.LTI:
    """The same loop built by the library (controller TF times the sampled lag)."""
    if kind == "pd":
        K_P, K_D, tau = args
        c = pd_controller(PDGains(K_P, K_D), DT)
    else:
        K_Pz, K_Dz, lam, tau = args
        c = null_controller(NullGains(K_Pz, K_Dz, lam), DT)
    a = math.exp(-DT / tau)
    return ct.series(ct.ss(c), ct.ss([[a]], [[1 - a]], [[1.0]], [[0.0]], DT))


# --------------------------------------------------------------------------- tests


def test_schur_cohn_reference_itself() -> None:
    assert schur_cohn_stable(np.poly([0.5, -0.9, 0.3 + 0.4j, 0.3 - 0.4j]).real)
    assert not schur_cohn_stable(np.poly([0.5, 1.01]))
    assert not schur_cohn_stable(np.poly([0.2, -1.0]))


@pytest.mark.parametrize("kind,args", CASES)
def test_closed_loop_poles_are_the_roots_of_den_plus_num(kind: str, args: tuple) -> None:
    num, den = padded(*case_poly(kind, args))
    expected = np.sort_complex(np.roots(den + num))
    got = np.sort_complex(closed_loop_poles(case_loop(kind, args)))
    assert got.shape == expected.shape
    assert np.max(np.abs(got - expected)) < 1e-9
    m = siso_margins(case_loop(kind, args))
    assert m.stable == schur_cohn_stable(den + num)
    assert m.max_pole_abs == pytest.approx(np.max(np.abs(expected)), abs=1e-12)


@pytest.mark.parametrize("kind,args", CASES)
def test_gain_margin_is_the_jury_stability_limit(kind: str, args: tuple) -> None:
    num, den = padded(*case_poly(kind, args))
    m = siso_margins(case_loop(kind, args))
    assert m.stable
    assert math.isfinite(m.gm)
    assert schur_cohn_stable(den + m.gm * (1 - 1e-7) * num)
    assert not schur_cohn_stable(den + m.gm * (1 + 1e-7) * num)
    # and the root-locus bisection of the library finds the same multiplier
    kc = critical_gain(lambda k: float(np.max(np.abs(np.roots(den + k * num)))))
    assert kc == pytest.approx(m.gm, rel=1e-7)
    # the phase crossover is where L is real and negative with |L| = 1/gm
    L = evaluate(num, den, np.array([m.w_gm]))[0]
    assert L.real < 0
    assert abs(L.imag) < 1e-9 * abs(L)
    assert abs(L) == pytest.approx(1 / m.gm, rel=1e-9)
    assert m.gm_db == pytest.approx(20 * math.log10(m.gm), rel=1e-12)


@pytest.mark.parametrize("kind,args", CASES)
def test_phase_margin_at_the_closed_form_crossover(kind: str, args: tuple) -> None:
    num, den = case_poly(kind, args)
    m = siso_margins(case_loop(kind, args))
    wc = crossover_closed_form(num, den)
    assert len(wc) >= 1
    # np.roots locates the crossovers to ~1e-6 (the integrator makes P ill-conditioned near z = 1)
    assert m.gain_crossovers == pytest.approx(wc, rel=1e-5)
    # at the library's crossovers |L| = 1 exactly (polynomial evaluation)
    for w in m.gain_crossovers:
        assert abs(evaluate(num, den, np.array([w]))[0]) == pytest.approx(1.0, abs=1e-10)

    def pm_at(w: float) -> float:
        ph = np.angle(evaluate(num, den, np.array([w]))[0])
        return math.degrees((ph + 2 * math.pi) % (2 * math.pi) - math.pi)

    assert m.pm_deg == pytest.approx(min(pm_at(w) for w in m.gain_crossovers), abs=1e-9)
    assert m.pm_deg == pytest.approx(min(pm_at(w) for w in wc), abs=1e-3)
    # python-control's polynomial method agrees (its default 'best' method does not always)
    gm, pm, *_ = ct.stability_margins(loop_of(num, den), method="poly")
    assert m.gm == pytest.approx(gm, rel=1e-6)
    assert m.pm_deg == pytest.approx(pm, abs=1e-4)


@pytest.mark.parametrize("kind,args", CASES)
def test_delay_margin_against_integer_delays(kind: str, args: tuple) -> None:
    """With d extra samples of delay the characteristic polynomial is den z^d + num."""
    num, den = padded(*case_poly(kind, args))
    m = siso_margins(case_loop(kind, args))
    dm = m.delay_margin_samples
    assert dm == pytest.approx(m.delay_margin_s / DT, rel=1e-12)
    assert m.delay_margin_s == pytest.approx(math.radians(m.pm_deg) / m.w_pm, rel=1e-9)
    if dm > 60:  # the delayed polynomials get ill-conditioned; the closed form above suffices
        return
    d_ok = math.floor(dm)
    stable = schur_cohn_stable(np.polyadd(np.polymul(den, np.r_[1.0, np.zeros(d_ok)]), num))
    unstable = not schur_cohn_stable(np.polyadd(np.polymul(den, np.r_[1.0, np.zeros(d_ok + 1)]), num))
    assert stable and unstable


@pytest.mark.parametrize("kind,args", CASES)
def test_stability_margin_and_disk_margin_on_a_dense_grid(kind: str, args: tuple) -> None:
    num, den = case_poly(kind, args)
    m = siso_margins(case_loop(kind, args))
    w = np.logspace(-4, math.log10(math.pi / DT), 200_001)
    L = evaluate(num, den, w)
    assert m.sm == pytest.approx(np.min(np.abs(1 + L)), rel=1e-5)
    assert m.sm <= np.min(np.abs(1 + L)) + 1e-12
    # balanced disk margin: alpha = min 1/|(S - T)/2| = min 2|1 + L|/|1 - L|
    alpha = np.min(2 * np.abs(1 + L) / np.abs(1 - L))
    assert m.disk_margin == pytest.approx(alpha, rel=2e-3)
    dgm = 20 * math.log10((1 + alpha / 2) / (1 - alpha / 2)) if alpha < 2 else math.inf
    assert m.disk_gm_db == pytest.approx(dgm, rel=5e-3)
    # a disk margin is never larger than the classical margins
    assert m.disk_gm_db <= m.gm_db + 1e-9
    assert m.disk_pm_deg <= m.pm_deg + 1e-9


def test_unstable_loop_is_flagged_from_its_poles() -> None:
    num, den = pd_poly(25.0, 1.0, 0.1)
    assert not schur_cohn_stable(np.polyadd(den, num))
    m = siso_margins(case_loop("pd", (25.0, 1.0, 0.1)))
    assert not m.stable
    assert m.max_pole_abs > 1.0
    assert not m.meets()

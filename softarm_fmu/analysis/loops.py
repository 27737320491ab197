"""The PD-stop and null-space loops as discrete-time systems at the controller's period.

The loops are those of the controller contract (docs/model.md#control-step and the agreed step
order), closed around the plant linearised from the FMU (:mod:`.linearize`).  Per control
period ``dt`` the controller, given the measurements ``x_k = x_tip(t_k)`` and ``q_k``, does

1. ``r_g = x_g - x_k``
2. ``F = K_P r_g - K_D v_k``                       (PD stop, ``|r_g| < r_gl``)
3. ``v_{k+1} = v_k + F dt``                         (commanded tip velocity ``xdot``)
4. ``qdot_k = J+ v_{k+1} + lambda N z_k``           (``J+ = S (J S)+``, ``N = I - J+ J``)
5. ``z_{k+1} = qdot_k + dt (-K_Pz (q_k - q_T) - K_Dz qdot_k)``
6. ``u_k = u_{k-1} + qdot_k dt``                    (``q_cmd``, sent to the FMU)

and the master then calls ``doStep(t_k, dt)`` with ``u_k`` held, so that the plant (first-
order lags, integrated exactly by the FMU) gives ``q_{k+1} = Ad q_k + Bd u_k`` and
``x_{k+1} = x_tip(q_{k+1})``.

Delays this exchange order introduces
-------------------------------------
* Plant: the zero-order hold only.  A set-point sent at ``t_k`` first shows in the outputs
  read at ``t_{k+1}`` (one sample; the plant has no feed-through, ``D = 0``).
* PD stop: no extra delay.  ``u_k`` depends on ``x_k`` (steps 1-4 use the fresh
  measurement): the controller is bi-proper, ``C(z) = dt^2 K_P z^2 / ((z - 1)(z - 1 + dt K_D))``.
* Null space: **one extra sample**.  Step 4 uses ``z_k``, which step 5 of the previous period
  computed from ``q_{k-1}``; the fresh ``q_k`` only enters ``z_{k+1}``.  The controller is
  strictly proper, ``c(z) = lambda dt^2 K_Pz z / ((z - 1)(z - lambda (1 - dt K_Dz)))``.

Both controllers are scalar transfer functions times a constant matrix, so a MIMO loop
broken at the plant input or at its output has the same return difference.

Loops
-----
* PD stop, MIMO (3x3): ``L(z) = C(z) J G(z) J+`` with ``G = diag(g_j)``,
  ``g_j(z) = (1 - a_j)/(z - a_j)``, ``a_j = exp(-dt/tau_j)``: broken at the task-space
  command ``p = J u``.  SISO per task axis ``i``: ``C(z) [J G J+]_ii``.
* Null space, MIMO (3x3): ``L(z) = c(z) W_L (I - T) G(z) W`` with ``W = S V`` (the null
  directions of J in actuator units, ``V`` an orthonormal basis of the null space of
  ``J S``), ``W_L = V^T S^-1`` (``N = W W_L``) and ``T = dq_T/dq`` (the targets'
  dependence on q, zero by default).  By Sylvester's determinant identity its return
  difference equals that of the full 6-D loop ``c(z) N (I - T) G(z)``.  SISO per null
  direction ``i``: ``c(z) [W_L (I - T) G W]_ii``.  The basis ``V`` is chosen to diagonalise
  ``V^T diag(tau) V``: with at most two distinct time constants (the defaults) the 3x3 loop
  is then exactly diagonal, so the scalar loops are exact, not an approximation.
* Combined (6x6, broken at the plant input): both controllers at once,
  ``K(z) = C(z) J+ J + c(z) N (I - T)``, ``L = K G``.  With unequal time constants the two
  loops couple (a null-space command moves the tip transiently, a task command moves the
  null coordinates); :func:`closed_loop_matrix` gives the exact closed loop of the whole
  contract.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import control as ct
import numpy as np

from ..errors import ParameterError

__all__ = [
    "DiscretePlant",
    "PDGains",
    "NullGains",
    "pd_controller",
    "null_controller",
    "task_plant",
    "null_plant",
    "pd_loop",
    "pd_loop_axis",
    "null_loop",
    "null_loop_direction",
    "combined_loop",
    "closed_loop_matrix",
    "ClosedLoop",
    "controller_delay_samples",
    "plant_delay_samples",
]


# --------------------------------------------------------------------------- gains


@dataclass(frozen=True)
class PDGains:
    """PD-stop gains ``F_pd = K_P r_g - K_D xdot`` [1/s^2], [1/s]."""

    K_P: float
    K_D: float

    def scaled(self, k: float) -> "PDGains":
        """The loop-gain multiplier ``k`` (scales ``K_P``; the loop is proportional to it)."""
        return replace(self, K_P=self.K_P * k)


@dataclass(frozen=True)
class NullGains:
    """Null-space gains of eq. 14 and 18: ``K_Pz`` [1/s^2], ``K_Dz`` [1/s], ``lam`` (lambda)."""

    K_Pz: float
    K_Dz: float
    lam: float

    def scaled(self, k: float) -> "NullGains":
        """The loop-gain multiplier ``k`` (scales ``K_Pz``; the loop is proportional to it)."""
        return replace(self, K_Pz=self.K_Pz * k)


# --------------------------------------------------------------------------- plant


@dataclass(frozen=True)
class DiscretePlant:
    """The plant sampled with a zero-order hold at ``dt`` around an operating point.

    ``q_{k+1} = Ad q_k + Bd u_k``, ``x_k = J q_k`` (deviations from the operating point).

    Attributes
    ----------
    dt : float
        Sampling period [s].
    Ad, Bd : ndarray (6, 6)
        ZOH-sampled actuator dynamics.
    J : ndarray (3, 6)
        Output matrix of the tip (the FMU's Jacobian at the operating point).
    scale : ndarray (6,)
        Actuator scaling ``S = diag(q_max - q_min)`` of the pseudo-inverse.
    tau : ndarray (6,)
        Actuator time constants as the FMU holds them [s] (for the basis choice and reports).
    q_op : ndarray (6,)
        Operating point (actuator states).
    x_op : ndarray (3,)
        Tip position at the operating point.
    """

    dt: float
    Ad: np.ndarray
    Bd: np.ndarray
    J: np.ndarray
    scale: np.ndarray
    tau: np.ndarray
    q_op: np.ndarray = field(default_factory=lambda: np.zeros(6))
    x_op: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ParameterError(f"dt = {self.dt!r} must be a positive number of seconds")
        for name, shape in (("Ad", (6, 6)), ("Bd", (6, 6)), ("J", (3, 6)), ("scale", (6,)), ("tau", (6,))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ParameterError(f"{name} must be a finite array of shape {shape}, got shape {a.shape}")
            object.__setattr__(self, name, a)
        if np.any(self.scale <= 0):
            raise ParameterError(f"actuator scaling q_max - q_min = {self.scale.tolist()} must be > 0")
        if np.linalg.matrix_rank(self.J * self.scale) < 3:
            raise ParameterError(f"J = {self.J.tolist()} is rank deficient at the operating point "
                                 "(expected rank 3)")

    @classmethod
    def from_lags(cls, tau: Sequence[float], J: np.ndarray, scale: Sequence[float], dt: float,
                  **kw: np.ndarray) -> "DiscretePlant":
        """Exactly sampled first-order lags ``a_j = exp(-dt/tau_j)`` (``tau_j = 0``: ``a_j = 0``).

        Used for parameter studies (maps, time-constant sweeps) once the FMU's linearisation
        has shown that its actuator dynamics are these lags.
        """
        t = np.asarray(tau, dtype=float)
        if t.shape != (6,) or np.any(t < 0) or not np.all(np.isfinite(t)):
            raise ParameterError(f"tau = {list(np.ravel(tau))} must be 6 finite values >= 0")
        a = np.where(t > 0, np.exp(-dt / np.where(t > 0, t, 1.0)), 0.0)
        return cls(dt=dt, Ad=np.diag(a), Bd=np.diag(1.0 - a), J=np.asarray(J, float),
                   scale=np.asarray(scale, float), tau=t, **kw)

    def with_tau(self, tau: Sequence[float]) -> "DiscretePlant":
        """The same operating point with other (first-order lag) time constants."""
        return DiscretePlant.from_lags(tau, self.J, self.scale, self.dt, q_op=self.q_op, x_op=self.x_op)

    # -- the controller's kinematic matrices at the operating point

    @property
    def J_pinv(self) -> np.ndarray:
        """Scaled pseudo-inverse ``J+ = S (J S)+`` (6x3)."""
        S = np.diag(self.scale)
        return S @ np.linalg.pinv(self.J @ S)

    @property
    def N(self) -> np.ndarray:
        """Null-space projector ``I - J+ J`` (oblique; idempotent)."""
        return np.eye(6) - self.J_pinv @ self.J

    def null_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """``(W, W_L)``: null directions of J in actuator units and their left inverse.

        ``W = S V`` (6x3), ``W_L = V^T S^-1`` (3x6), ``W_L W = I``, ``W W_L = N``, ``J W = 0``.
        ``V`` is the orthonormal basis of the null space of ``J S`` that diagonalises
        ``V^T diag(tau) V`` (eigenvalues ascending: the first direction is the fastest).
        """
        S = np.diag(self.scale)
        _, _, Vt = np.linalg.svd(self.J @ S)
        V0 = Vt[3:].T
        M = V0.T @ np.diag(self.tau) @ V0
        w, U = np.linalg.eigh(0.5 * (M + M.T))
        V = V0 @ U
        # deterministic signs: largest-magnitude component positive
        for i in range(3):
            if V[np.argmax(np.abs(V[:, i])), i] < 0:
                V[:, i] = -V[:, i]
        return S @ V, V.T @ np.diag(1.0 / self.scale)

    def null_direction_tau(self) -> np.ndarray:
        """Effective time constant of each null direction, ``v_i^T diag(tau) v_i`` [s]."""
        W, W_L = self.null_basis()
        V = W / self.scale[:, None]
        return np.einsum("ji,j,ji->i", V, self.tau, V)

    def lag_ss(self) -> ct.StateSpace:
        """The sampled actuators ``u -> q`` (6x6)."""
        return ct.ss(self.Ad, self.Bd, np.eye(6), np.zeros((6, 6)), self.dt)


# --------------------------------------------------------------------------- controllers


def _check_dt(dt: float) -> None:
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt = {dt!r} must be a positive number of seconds")


def pd_controller(g: PDGains, dt: float) -> ct.TransferFunction:
    """``C(z)`` from the tip error ``r_g`` to the task-space command ``p = J u`` (SISO, per axis).

    ``w_k = (1 - dt K_D) w_{k-1} + dt K_P e_k`` (``w_k = v_{k+1}``), ``p_k = p_{k-1} + dt w_k``:
    ``C(z) = dt^2 K_P z^2 / ((z - 1)(z - 1 + dt K_D))``.
    """
    _check_dt(dt)
    num = [dt * dt * g.K_P, 0.0, 0.0]
    den = np.polymul([1.0, -1.0], [1.0, -1.0 + dt * g.K_D])
    return ct.tf(num, den, dt)


def null_controller(g: NullGains, dt: float) -> ct.TransferFunction:
    """``c(z)`` from a null coordinate's error to its actuator command (SISO).

    ``zeta_{k+1} = alpha zeta_k - dt K_Pz e_k`` with ``alpha = lambda (1 - dt K_Dz)``,
    ``qdot_k = lambda zeta_k``, ``u_k = u_{k-1} + dt qdot_k``:
    ``c(z) = lambda dt^2 K_Pz z / ((z - 1)(z - alpha))`` (negative feedback).
    """
    _check_dt(dt)
    alpha = g.lam * (1.0 - dt * g.K_Dz)
    num = [g.lam * dt * dt * g.K_Pz, 0.0]
    den = np.polymul([1.0, -1.0], [1.0, -alpha])
    return ct.tf(num, den, dt)


def controller_delay_samples(c: ct.TransferFunction) -> int:
    """Pure delay of a SISO controller: index of its first non-zero Markov parameter."""
    num = np.trim_zeros(np.atleast_1d(np.squeeze(c.num[0][0])), "f")
    den = np.trim_zeros(np.atleast_1d(np.squeeze(c.den[0][0])), "f")
    return int(len(den) - len(num))


def plant_delay_samples(plant: DiscretePlant, tol: float = 1e-12) -> int:
    """Samples from a set-point to the first tip output it changes (1 for a ZOH plant, D = 0)."""
    M = plant.J.copy()
    for k in range(1, 4):
        if np.max(np.abs(M @ plant.Bd)) > tol * max(1.0, np.max(np.abs(plant.J))):
            return k
        M = M @ plant.Ad
    raise ParameterError("the tip does not respond to the set-points within 3 samples")


# --------------------------------------------------------------------------- plants of the loops


def task_plant(plant: DiscretePlant) -> ct.StateSpace:
    """``J G(z) J+``: task-space command ``p`` (3) to tip deviation ``x`` (3)."""
    return ct.ss(plant.Ad, plant.Bd @ plant.J_pinv, plant.J, np.zeros((3, 3)), plant.dt)


def null_plant(plant: DiscretePlant, T: np.ndarray | None = None) -> ct.StateSpace:
    """``W_L (I - T) G(z) W``: null-coordinate command (3) to null-coordinate error (3)."""
    W, W_L = plant.null_basis()
    E = np.eye(6) - (np.zeros((6, 6)) if T is None else _check_T(T))
    return ct.ss(plant.Ad, plant.Bd @ W, W_L @ E, np.zeros((3, 3)), plant.dt)


def _check_T(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (6, 6) or not np.all(np.isfinite(T)):
        raise ParameterError(f"target Jacobian dq_T/dq must be a finite 6x6 matrix, got shape {T.shape}")
    return T


def _diag_ctrl(c: ct.TransferFunction, n: int) -> ct.StateSpace:
    cs = ct.ss(c)
    return ct.ss(np.kron(np.eye(n), cs.A), np.kron(np.eye(n), cs.B), np.kron(np.eye(n), cs.C),
                 np.kron(np.eye(n), cs.D), cs.dt)


def _siso(sys: ct.StateSpace, i: int) -> ct.StateSpace:
    return ct.ss(sys.A, sys.B[:, [i]], sys.C[[i], :], sys.D[[i]][:, [i]], sys.dt)


def pd_loop(plant: DiscretePlant, g: PDGains) -> ct.StateSpace:
    """The 3x3 PD-stop loop ``C(z) J G(z) J+`` (negative feedback convention)."""
    return ct.series(_diag_ctrl(pd_controller(g, plant.dt), 3), task_plant(plant))


def pd_loop_axis(plant: DiscretePlant, g: PDGains, axis: int) -> ct.StateSpace:
    """SISO PD-stop loop of task axis ``axis`` (0 = x, 1 = y, 2 = z): ``C(z) [J G J+]_ii``."""
    _check_index(axis, 3, "task axis")
    return ct.series(ct.ss(pd_controller(g, plant.dt)), _siso(task_plant(plant), axis))


def null_loop(plant: DiscretePlant, g: NullGains, T: np.ndarray | None = None) -> ct.StateSpace:
    """The 3x3 null-space loop ``c(z) W_L (I - T) G(z) W``."""
    return ct.series(_diag_ctrl(null_controller(g, plant.dt), 3), null_plant(plant, T))


def null_loop_direction(plant: DiscretePlant, g: NullGains, i: int,
                        T: np.ndarray | None = None) -> ct.StateSpace:
    """SISO null-space loop of null direction ``i`` (see :meth:`DiscretePlant.null_basis`)."""
    _check_index(i, 3, "null direction")
    return ct.series(ct.ss(null_controller(g, plant.dt)), _siso(null_plant(plant, T), i))


def combined_loop(plant: DiscretePlant, pd: PDGains, ns: NullGains,
                  T: np.ndarray | None = None) -> ct.StateSpace:
    """Both loops broken at the six actuator inputs: ``(C(z) J+ J + c(z) N (I - T)) G(z)``.

    Returned in range-scaled actuator units, ``S^-1 L S`` (each channel in fractions of its
    range), so that singular values (``1/Ms``) compare like with like; the multi-loop disk
    margin is invariant to this diagonal scaling.
    """
    E = np.eye(6) - (np.zeros((6, 6)) if T is None else _check_T(T))
    W, W_L = plant.null_basis()
    G = plant.lag_ss()
    # minimal realisations: three copies of each scalar controller
    Kpd = ct.series(_gain(plant.J, plant.dt), _diag_ctrl(pd_controller(pd, plant.dt), 3),
                    _gain(plant.J_pinv, plant.dt))
    Kns = ct.series(_gain(W_L @ E, plant.dt), _diag_ctrl(null_controller(ns, plant.dt), 3),
                    _gain(W, plant.dt))
    S = np.diag(plant.scale)
    return ct.series(_gain(S, plant.dt), ct.parallel(Kpd, Kns), G, _gain(np.linalg.inv(S), plant.dt))


def _gain(M: np.ndarray, dt: float) -> ct.StateSpace:
    M = np.asarray(M, float)
    return ct.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)), M, dt)


def _check_index(i: int, n: int, what: str) -> None:
    if not (isinstance(i, (int, np.integer)) and 0 <= i < n):
        raise ParameterError(f"{what} must be an integer in 0..{n - 1}, got {i!r}")


# --------------------------------------------------------------------------- exact closed loop


@dataclass(frozen=True)
class ClosedLoop:
    """The exact linear closed loop of the contract, ``xi_{k+1} = Phi xi_k + Gamma r_k``.

    State ``xi_k = [q_k, u_{k-1}, v_k, z_k]`` (6 + 6 + 3 + 6), reference
    ``r = [x_g (3), q_T (6)]`` (deviations), outputs ``[x_k (3), q_k (6)]``.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    dt: float

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``Phi``."""
        return np.linalg.eigvals(self.Phi)

    @property
    def max_pole_abs(self) -> float:
        """Spectral radius of ``Phi``."""
        return float(np.max(np.abs(self.poles)))

    def simulate(self, r: np.ndarray, n: int, xi0: np.ndarray | None = None) -> np.ndarray:
        """Outputs ``[x (3), q (6)]`` for ``n + 1`` samples under a constant reference ``r``."""
        xi = np.zeros(self.Phi.shape[0]) if xi0 is None else np.asarray(xi0, float).copy()
        r = np.asarray(r, float)
        out = np.empty((n + 1, self.C.shape[0]))
        for k in range(n + 1):
            out[k] = self.C @ xi
            xi = self.Phi @ xi + self.Gamma @ r
        return out


def closed_loop_matrix(plant: DiscretePlant, pd: PDGains, ns: NullGains,
                       T: np.ndarray | None = None) -> ClosedLoop:
    """Write the six contract steps and the ZOH plant as one linear recursion.

    ``v_{k+1} = (1 - dt K_D) v_k + dt K_P (x_g - J q_k)``
    ``qdot_k = J+ v_{k+1} + lambda N z_k``
    ``z_{k+1} = (1 - dt K_Dz) qdot_k - dt K_Pz ((I - T) q_k - q_T)``
    ``u_k = u_{k-1} + dt qdot_k``,  ``q_{k+1} = Ad q_k + Bd u_k``.
    """
    dt = plant.dt
    J, Jp, N = plant.J, plant.J_pinv, plant.N
    E = np.eye(6) - (np.zeros((6, 6)) if T is None else _check_T(T))
    I3, I6, Z = np.eye(3), np.eye(6), np.zeros
    # v_{k+1} = Av q + Avv v + Bv x_g
    Av, Avv, Bv = -dt * pd.K_P * J, (1.0 - dt * pd.K_D) * I3, dt * pd.K_P * I3
    # qdot = Jp v_{k+1} + lam N z
    Qq, Qv, Qz, Qxg = Jp @ Av, Jp @ Avv, ns.lam * N, Jp @ Bv
    # z_{k+1}
    cz = 1.0 - dt * ns.K_Dz
    Zq, Zv, Zz, Zxg, ZqT = cz * Qq - dt * ns.K_Pz * E, cz * Qv, cz * Qz, cz * Qxg, dt * ns.K_Pz * I6
    # u_k = u_{k-1} + dt qdot
    Uq, Uu, Uv, Uz, Uxg = dt * Qq, I6, dt * Qv, dt * Qz, dt * Qxg
    # q_{k+1} = Ad q + Bd u_k
    Ad, Bd = plant.Ad, plant.Bd
    Phi = np.block([
        [Ad + Bd @ Uq, Bd @ Uu, Bd @ Uv, Bd @ Uz],
        [Uq, Uu, Uv, Uz],
        [Av, Z((3, 6)), Avv, Z((3, 6))],
        [Zq, Z((6, 6)), Zv, Zz],
    ])
    Gamma = np.block([
        [Bd @ Uxg, Z((6, 6))],
        [Uxg, Z((6, 6))],
        [Bv, Z((3, 6))],
        [Zxg, ZqT],
    ])
    C = np.block([[J, Z((3, 15))], [I6, Z((6, 15))]])
    return ClosedLoop(Phi=Phi, Gamma=Gamma, C=C, dt=dt)

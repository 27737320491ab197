"""The compiled per-sample metrics of a recording (:func:`trajectory`), one pass instead of ~60 numpy calls.

``fmu_src/kernels/trajectory_metrics.c`` computes what
:func:`~softarm_fmu.evaluation.metrics.compute_metrics` derives from the recorded tip path,
actuator states and set-points, length and curvature besides the clearances: the tip's steps,
the stall intervals (:func:`~softarm_fmu.evaluation.metrics.stall_intervals`), each goal's
closest approach, the saturation counts (:func:`~softarm_fmu.evaluation.metrics.saturation_time`),
the samples with a state on a limit, the length range, the largest speed and curvature, and
the squared third differences of :func:`~softarm_fmu.evaluation.metrics.jerk_integral` (summed
here by numpy).  Each
value is computed by the operations numpy performs on that number, in the same order, so
:func:`compute_metrics` gives the same metrics with and without it, bit for bit
(``tests/test_metrics_kernel.py``); the whole-array sums (path length, jerk) stay numpy's,
over the same arrays.

:func:`trajectory` returns ``None`` where the kernel cannot be had here (no compiler, a
read-only build folder: :func:`status` says why) or a number it needs is not finite; numpy
then computes the metrics.  Built on first use by :func:`softarm_fmu.kernel_build.build` and
loaded with :mod:`ctypes`.
"""
from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kernel_build import address, load

__all__ = ["NAME", "Trajectory", "library", "status", "trajectory"]

#: The kernel's name: ``fmu_src/kernels/trajectory_metrics.c``.
NAME = "trajectory_metrics"

_LONG = np.int64 if ctypes.sizeof(ctypes.c_long) == 8 else np.int32
_status: dict[str, Any] = {}


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """The loaded kernel function (built if needed), or ``None`` (see :func:`status`)."""
    lib, _status["reason"] = load(NAME, ("softarm_trajectory_metrics",))
    if lib is None:
        return None
    fn = lib.softarm_trajectory_metrics
    fn.restype = ctypes.c_int
    P = ctypes.c_void_p  # the arrays' addresses (kernel_build.address)
    fn.argtypes = [ctypes.c_long, P, ctypes.c_double, ctypes.c_double, ctypes.c_long, P, P, ctypes.c_double,
                   ctypes.c_double, ctypes.c_long, P, P, P, P, P, P, P, P, P, P, P, P, P]
    return fn


def status() -> str:
    """``"loaded <path>"``, or why the kernel is not available (after :func:`library` was called)."""
    library()
    return _status.get("reason", "not loaded")


@dataclass(frozen=True)
class Trajectory:
    """The per-sample metrics of a recording of ``n`` samples (:func:`trajectory`).

    Attributes
    ----------
    steps_m : (n - 1,) array
        ``|x[k+1] - x[k]|``.
    stalls : list of (start, end) [s]
        :func:`~softarm_fmu.evaluation.metrics.stall_intervals`.
    goal_min_m : list of float
        Smallest tip distance to each goal.
    saturation_s, saturation_per_actuator_s : float, list of float
        :func:`~softarm_fmu.evaluation.metrics.saturation_time`.
    at_limit_samples : int
        Samples ``k < n - 1`` with an actuator state on a limit.
    length_min_m, length_max_m, max_speed_m_s, max_kappa_1_m : float
        (``max_speed_m_s`` 0 for one sample.)
    jerk_integral : float
        :func:`~softarm_fmu.evaluation.metrics.jerk_integral`.
    """

    steps_m: np.ndarray
    stalls: list[tuple[float, float]]
    goal_min_m: list[float]
    saturation_s: float
    saturation_per_actuator_s: list[float]
    at_limit_samples: int
    length_min_m: float
    length_max_m: float
    max_speed_m_s: float
    max_kappa_1_m: float
    jerk_integral: float


def _c(a: Any, dtype: Any = float) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=dtype)


def trajectory(x: np.ndarray, dt: float, goals: np.ndarray, goal_index: np.ndarray, r_gl: float, v_min: float,
               q: np.ndarray, q_cmd: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, atol: np.ndarray,
               length: np.ndarray, kappa: np.ndarray) -> Trajectory | None:
    """The per-sample metrics of a recording, compiled, or ``None`` (kernel unavailable, or a
    tip position, state, length or curvature that is not finite: numpy decides those).

    Parameters
    ----------
    x : (n, 3) array, n >= 1
        Tip path [m].
    dt : float
        Step [s].
    goals : (G, 3) array
    goal_index : (n,) int array
        The current goal of each sample.
    r_gl, v_min : float
        The stall rule: slower than ``v_min`` and farther than ``r_gl`` from the current goal.
    q, q_cmd : (n, A) arrays
        Actuator states and set-points (rows with a non-finite entry were not sent).
    q_min, q_max, atol : (A,) arrays
        Ranges, and the tolerance of a state on a limit.
    length, kappa : (n,) arrays
    """
    fn = library()
    x = _c(x).reshape(-1, 3)
    n = len(x)
    if fn is None or n < 1:
        return None
    goals = _c(goals).reshape(-1, 3)
    q, q_cmd = _c(q), _c(q_cmd)
    A = q.shape[1] if q.ndim == 2 else 0
    gi = _c(np.asarray(goal_index)[:n], np.int64)
    if q.shape != (n, A) or q_cmd.shape != (n, A) or gi.shape != (n,):
        return None
    lim = np.empty((3, A))  # rows written in place: np.stack costs three times as much
    lim[0], lim[1], lim[2] = q_min, q_max, atol
    lk = np.empty((2, n))
    lk[0], lk[1] = np.reshape(length, n), np.reshape(kappa, n)
    G, m1, m3 = len(goals), max(n - 1, 0), max(n - 3, 0)
    # one buffer per type for the outputs: steps, jerk_sq, goal_min, out / edges, counts
    dbl = np.empty(m1 + 3 * m3 + G + 4)
    lng = np.empty(n + 3 + A, dtype=_LONG)
    a = [address(v) for v in (x, goals, gi, q, q_cmd, lim, lk, dbl, lng)]
    rc = fn(n, a[0], float(dt), float(dt) ** 3, G, a[1], a[2], float(r_gl), float(v_min), A, a[3], a[4],
            a[5], a[5] + 8 * A, a[5] + 16 * A, a[6], a[6] + 8 * n, a[7], a[7] + 8 * m1, a[8],
            a[7] + 8 * (m1 + 3 * m3), a[7] + 8 * (m1 + 3 * m3 + G), a[8] + lng.itemsize * n)
    if rc != 0:
        return None
    counts = lng[n:].tolist()
    e = lng[: counts[0]].tolist()
    lmin, lmax, vmax, kmax = dbl[m1 + 3 * m3 + G:].tolist()
    # the counts times dt, and numpy's sum of the squared third differences, as the metrics compute them
    jerk = float(np.sum(dbl[m1: m1 + 3 * m3].reshape(m3, 3)) * dt) if m3 else 0.0
    return Trajectory(dbl[:m1], [(k * dt, j * dt) for k, j in zip(e[0::2], e[1::2])],
                      dbl[m1 + 3 * m3: m1 + 3 * m3 + G].tolist(), float(counts[1] * dt), [c * dt for c in counts[3:]],
                      counts[2], lmin, lmax, vmax, kmax, jerk)

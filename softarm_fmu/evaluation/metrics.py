"""Metrics of one co-simulated navigation run (the keys of ``metrics.json``).

Every metric is a small pure function of the recorded arrays, so each one can be
checked against a hand computation.  :func:`compute_metrics` assembles them:

``scenario``, ``controller``
    Names.
``goals_total``, ``goals_reached``, ``time_to_goals_s``
    From the controller's ``goals_reached_at`` (``None`` where not reached); when a
    controller does not report it, a goal counts as reached at the first sample
    (in order) where the tip is within the goal's tolerance.
``success``
    All goals reached and no collision.
``collision``
    ``min_tip_clearance_m < 0`` or ``min_body_clearance_m < 0``.
``stalled``
    Tip speed below 1 mm/s for at least 2 s while farther than ``r_gl`` from the
    current goal (:func:`stall_intervals`).
``final_error_m``
    Distance of the final tip position from the current goal (the last goal when
    all are reached, else the first one not reached).
``min_tip_clearance_m``, ``min_body_clearance_m``
    Smallest signed distance of the tip point, and of the backbone samples minus
    the arm radius ``r``, to any obstacle, over all samples (``None`` without
    obstacles).
``path_length_m``
    Sum of the tip's displacements between samples.
``jerk_integral``
    ``∫ |d³x_tip/dt³|² dt`` [m²/s⁵], third derivative by forward finite
    differences of the recorded tip path (:func:`jerk_integral`).
``length_min_m``, ``length_max_m``, ``length_band_m``, ``length_band_rel``
    Range of the arm length, its width and the width relative to ``l0``.
``actuator_saturation_s``
    Time during which any set-point the controller *sent* was outside
    ``[q_min, q_max]`` (each set-point is held for one step);
    ``actuator_saturation_per_actuator_s`` the same per actuator.
``steps``, ``sim_time_s``, ``wall_time_s``
    Size and cost of the run (``wall_time_s``: FMU instantiation to termination).
``min_tube_clearance_m``, ``collision_part``, ``closest_approach_s``
    With ``obstacles``: the exact clearance of the whole arm (the tube of radius
    ``r`` about the arc, :func:`tube_contact`), where its deepest contact is
    (``"tip"``, ``"body"`` or ``"none"``) and the arc length of the closest
    approach [m]; any contact makes ``collision`` true (never a success).

Extra keys: ``dt``, ``fmi_version``, ``fmu``, ``error``, ``stall_start_s``,
``longest_stall_s``, ``min_goal_distance_m`` (per goal), ``max_tip_speed_m_s``,
``max_kappa_1_m``, ``mean_kappa_near_obstacles_1_m`` (mean curvature over the
samples whose tip clearance is below the sensor range ``r_l``; ``None`` if there
are none), ``state_at_limit_s`` (time any actuator *state* sat on a limit),
``steps_per_s``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ParameterError
from . import metrics_kernel

__all__ = [
    "STALL_SPEED_M_S",
    "STALL_TIME_S",
    "jerk_integral",
    "path_length",
    "tip_speed",
    "stall_intervals",
    "saturation_time",
    "current_goal_index",
    "geometric_goals_reached",
    "clearances",
    "obstacle_clearances",
    "wilson_interval",
    "sign_test",
    "TUBE_SEARCH",
    "TubeContact",
    "tube_contact",
    "compute_metrics",
    "METRIC_KEYS",
]

#: Speed below which the tip counts as not moving [m/s].
STALL_SPEED_M_S = 1e-3
#: How long it must not move, away from the goal, to count as stalled [s].
STALL_TIME_S = 2.0

#: The keys ``metrics.json`` holds at least.
METRIC_KEYS: tuple[str, ...] = (
    "scenario", "controller", "goals_total", "goals_reached", "success", "collision", "stalled",
    "time_to_goals_s", "final_error_m", "min_tip_clearance_m", "min_body_clearance_m",
    "path_length_m", "jerk_integral", "length_min_m", "length_max_m", "actuator_saturation_s",
    "steps", "sim_time_s", "wall_time_s",
)


def _row_norms(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=1)`` of an (N, 3) array, the same numbers (:func:`~softarm_fmu.world.obstacles.norm3`),
    faster on short rows; other widths by numpy."""
    from ..world.obstacles import norm3

    if v.ndim == 2 and v.shape[1] == 3:
        return norm3(v[:, 0], v[:, 1], v[:, 2])
    return np.linalg.norm(v, axis=1)


def jerk_integral(x: np.ndarray, dt: float) -> float:
    """``∫ |d³x/dt³|² dt`` of a uniformly sampled path.

    The third derivative on each interval ``[t_k, t_{k+3}]`` is the forward
    difference ``(x[k+3] - 3 x[k+2] + 3 x[k+1] - x[k]) / dt³`` (exact for cubics);
    the integral is the sum of its squared norms times ``dt``, over the
    ``N - 3`` available differences.

    Parameters
    ----------
    x : (N, d) array
        Sampled path.
    dt : float
        Sampling interval [s].

    Returns
    -------
    float
        0 for fewer than 4 samples.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if len(x) < 4:
        return 0.0
    d3 = (x[3:] - 3.0 * x[2:-1] + 3.0 * x[1:-2] - x[:-3]) / dt**3
    return float(np.sum(d3 * d3) * dt)


def path_length(x: np.ndarray) -> float:
    """Sum of the distances between consecutive samples of ``x`` (N, d)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return 0.0
    return float(np.sum(_row_norms(np.diff(x, axis=0))))


def tip_speed(x: np.ndarray, dt: float) -> np.ndarray:
    """Speed on each interval ``[t_k, t_{k+1}]``: ``|x[k+1] - x[k]| / dt`` (N-1 values)."""
    x = np.asarray(x, dtype=float)
    return _row_norms(np.diff(x, axis=0)) / dt


def current_goal_index(n_samples: int, dt: float, reached_at: Sequence[float | None]) -> np.ndarray:
    """Index of the goal being pursued at each sample, from the goals' reach times.

    Goal ``i`` is current from the time goal ``i-1`` was reached (0 for the
    first) until it is reached itself; afterwards ``len(reached_at)`` (all done).
    """
    t = np.arange(n_samples) * dt
    idx = np.zeros(n_samples, dtype=np.int64)
    for ta in reached_at:
        if ta is None:
            break
        idx += t >= ta - 1e-9 * max(1.0, abs(ta))
    return idx


def stall_intervals(
    x: np.ndarray,
    dt: float,
    goals: np.ndarray,
    goal_index: np.ndarray,
    r_gl: float,
    v_min: float = STALL_SPEED_M_S,
    speed: np.ndarray | None = None,
) -> list[tuple[float, float]]:
    """Time intervals in which the tip is slower than ``v_min`` and farther than ``r_gl``
    from its current goal.

    Interval ``[t_k, t_{k+1}]`` qualifies when the speed on it is below ``v_min``
    and the tip at ``t_k`` is farther than ``r_gl`` from goal ``goal_index[k]``
    (never once all goals are done, ``goal_index >= len(goals)``).  Consecutive
    qualifying intervals are merged.  ``speed``: :func:`tip_speed` of ``x`` if the caller
    has it already.

    Returns
    -------
    list of (start, end) in seconds
    """
    x = np.asarray(x, dtype=float)
    if len(x) < 2 or len(goals) == 0:
        return []
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    gi = np.asarray(goal_index[: len(x) - 1])
    active = (gi >= 0) & (gi < len(goals))
    # the current goal's position per sample (one goal: that goal, broadcast; the same differences)
    gpos = goals[0] if len(goals) == 1 else goals[np.minimum(np.maximum(gi, 0), len(goals) - 1)]
    far = _row_norms(x[:-1] - gpos) > r_gl
    slow = (tip_speed(x, dt) if speed is None else speed) < v_min
    flag = slow & far & active
    # the runs of consecutive flags: where the padded flags step up, and where they step down
    edge = np.diff(np.concatenate(([0], flag.astype(np.int8), [0])))
    return [(k * dt, j * dt) for k, j in zip(np.flatnonzero(edge == 1).tolist(), np.flatnonzero(edge == -1).tolist())]


def saturation_time(q_cmd: np.ndarray, dt: float, q_min: np.ndarray, q_max: np.ndarray) -> tuple[float, list[float]]:
    """Time any sent set-point was outside ``[q_min, q_max]``, in total and per actuator.

    Each row of ``q_cmd`` is held for ``dt``; rows with NaN (not sent) are ignored.
    A value exactly on a limit is inside.
    """
    u = np.asarray(q_cmd, dtype=float)
    sent = np.isfinite(u).all(axis=1)
    if not sent.all():
        u = u[sent]
    out = (u < np.asarray(q_min)[None, :]) | (u > np.asarray(q_max)[None, :])
    total = float(np.count_nonzero(np.any(out, axis=1)) * dt)
    per = [c * dt for c in np.count_nonzero(out, axis=0).tolist()]  # int * float: the float product
    return total, per


def geometric_goals_reached(x: np.ndarray, dt: float, goals: np.ndarray, tol: np.ndarray) -> list[float | None]:
    """First time (in order) the tip is within ``tol[i]`` of goal ``i``; ``None`` if never."""
    out: list[float | None] = []
    k0 = 0
    for g, r in zip(np.asarray(goals, dtype=float).reshape(-1, 3), np.asarray(tol, dtype=float)):
        d = np.linalg.norm(x[k0:] - g, axis=1)
        hit = np.flatnonzero(d <= r)
        if hit.size == 0:
            out.extend([None] * (len(goals) - len(out)))
            break
        k0 += int(hit[0])
        out.append(k0 * dt)
    return out


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    ``(p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`` with ``p = k/n`` and
    ``z`` the two-sided normal quantile (1.95996... for 95 %).  ``(0, 1)`` for n = 0.

    Raises
    ------
    ParameterError
        Unless ``0 <= successes <= n`` and ``0 < confidence < 1`` (a ``ValueError``).
    """
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ParameterError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence must be in (0, 1), got {confidence!r}")
    if n == 0:
        return 0.0, 1.0
    from statistics import NormalDist

    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def sign_test(a_only: int, b_only: int) -> float:
    """Exact two-sided sign test p-value of paired discordant counts (``scipy.stats.binomtest``).

    ``a_only``: pairs where only A succeeded, ``b_only``: only B; 1.0 when both are 0.
    """
    n = int(a_only) + int(b_only)
    if n == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(int(a_only), n, 0.5, alternative="two-sided").pvalue)


@dataclass(frozen=True)
class TubeContact:
    """Whole-arm clearance of a recording (:func:`tube_contact`).

    Attributes
    ----------
    min_clearance : float
        The smallest exact distance over the run between the tube of radius ``r`` about the
        arc and any obstacle (negative: penetration) [m].
    part : {"tip", "body", "none"}
        Where the deepest contact is (``"none"`` without contact): ``"tip"`` when the
        arc's closest point there is its end ``s = l`` (the tube's end cap), else ``"body"``.
    closest_s : float
        Arc length of the arc's closest point at the closest approach [m].
    closest_sigma : float
        The same as a fraction of the length.
    closest_time_s : float
        When [s].
    closest_obstacle : int
        Index of the obstacle.
    """

    min_clearance: float
    part: str
    closest_s: float
    closest_sigma: float
    closest_time_s: float
    closest_obstacle: int


def recorded_phi(rec: Any) -> np.ndarray:
    """Bending-plane angle per sample: the recorded ``phi``, else from the backbone (tip minus base).

    The arc lies in the vertical plane through the base and the tip, so
    ``atan2(y_tip - y_b, x_tip - x_b)`` is ``phi`` wherever the arm is bent (and
    irrelevant where it is straight).
    """
    ch = getattr(rec, "channels", None)
    if ch is not None and "phi" in ch:
        return np.asarray(ch["phi"], dtype=float)
    b = np.asarray(rec.body, dtype=float)
    return np.arctan2(b[:, -1, 1] - b[:, 0, 1], b[:, -1, 0] - b[:, 0, 0])


#: The tube search's options of :func:`tube_contact` (``tube_closest``'s defaults), in both of its ways.
TUBE_SEARCH = {"n_samples": 33, "n_brackets": 2, "tol": 1e-10}


def tube_contact(rec: Any, obstacles: Sequence[Any], r: float, dt: float, hint: int | None = None) -> TubeContact | None:
    """Exact whole-arm closest approach of a recording, vectorised over all samples and obstacles.

    Uses :func:`softarm_fmu.world.clearance.tube_closest` on the recorded
    configurations (base ``q[:, :2]``, ``kappa``, ``phi`` (:func:`recorded_phi`),
    ``length``): the smallest distance between the tube of radius ``r`` about the arc and
    the obstacles, exact for spheres and within ``1e-10`` m for plates and boxes (the
    kernel's refinement) -- the minimum of :func:`~softarm_fmu.world.clearance.tube_clearances`
    over the run, refined only at the samples that can hold it.  ``None`` without obstacles
    or samples.  ``hint``: the sample whose backbone came closest, if known (the search starts
    there; the result is the same without it).
    """
    if not obstacles or rec.n == 0:
        return None
    from ..world import clearance, tube_kernel

    q = np.asarray(rec.q, dtype=float)
    L = np.asarray(rec.length, dtype=float)
    kappa = np.asarray(rec.kappa, dtype=float)
    ch = getattr(rec, "channels", None)
    phi = ch["phi"] if ch is not None and "phi" in ch else None
    n, b, tol = TUBE_SEARCH["n_samples"], TUBE_SEARCH["n_brackets"], TUBE_SEARCH["tol"]
    # the recording's configurations, spheres and search in one compiled call where it applies
    got = tube_kernel.recording(q, kappa, L, phi, rec.body if phi is None else None, list(obstacles), float(r),
                                hint, n, clearance._coarse_samples(n), b, tol, clearance._CLOSEST_MARGIN)
    if got is None:
        got = clearance.tube_closest(q[:, 0], q[:, 1], kappa, recorded_phi(rec), L, list(obstacles), float(r),
                                     hint=hint, **TUBE_SEARCH)
    dmin, k, m, s = got
    sigma = s / float(L[k]) if L[k] > 0 else 0.0
    part = "none" if dmin >= 0.0 else ("tip" if sigma >= 1.0 - 1e-9 else "body")
    return TubeContact(dmin, part, s, sigma, float(k * dt), int(m))


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def obstacle_clearances(rec: Any, obstacles: Sequence[Any], r: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances of the tip and of the backbone (minus ``r``) to each obstacle, per sample.

    Returns
    -------
    d_tip : (M, n) array
        ``obstacles[j].signed_distance`` of the tip samples.
    d_body : (M, n, K) array
        Of the backbone samples, minus ``r``.  The minimum over the first axis of both is
        :func:`clearances` with :func:`~softarm_fmu.world.obstacles.min_signed_distance`,
        value for value (a minimum and ``- r`` commute exactly).

    Computed by the compiled kernel (:func:`softarm_fmu.world.distance_kernel.signed_distances`,
    the same numbers) for spheres, rectangles and boxes where it is available, else by numpy.
    """
    from ..world import distance_kernel

    x = np.asarray(rec.x_tip, dtype=float)
    body = np.asarray(rec.body, dtype=float)
    M, n = len(obstacles), len(x)
    packed = distance_kernel.obstacle_parameters(obstacles)
    d_tip = distance_kernel.signed_distances(obstacles, x, packed=packed) if packed is not None else None
    d_body = distance_kernel.signed_distances(obstacles, body, r, packed=packed) if d_tip is not None else None
    if d_tip is not None and d_body is not None:  # compiled, the same numbers
        return d_tip, d_body.reshape((M,) + body.shape[:2])
    d_tip = np.empty((M, n))
    d_body = np.empty((M,) + body.shape[:2])
    for j, ob in enumerate(obstacles):
        d_tip[j] = np.asarray(ob.signed_distance(x), dtype=float).reshape(n)
        d_body[j] = np.asarray(ob.signed_distance(body.reshape(-1, 3)), dtype=float).reshape(body.shape[:2]) - r
    return d_tip, d_body


def clearances(rec: Any, signed_distance: Callable[[np.ndarray], np.ndarray],
               r: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances of the tip and of the backbone (minus ``r``) to the obstacles, per sample.

    Parameters
    ----------
    rec : Recording
        With ``x_tip`` (n, 3) and ``body`` (n, M, 3).
    signed_distance : callable
        ``points (K, 3) -> (K,)`` signed distance to the nearest obstacle.
    r : float
        Arm radius subtracted from the backbone's distances.

    Returns
    -------
    d_tip : (n,) array
    d_body : (n, M) array
        Backbone sample clearances, ``signed_distance - r``.
    """
    x = np.asarray(rec.x_tip, dtype=float)
    body = np.asarray(rec.body, dtype=float)
    d_tip = np.asarray(signed_distance(x), dtype=float).reshape(len(x))
    d_body = np.asarray(signed_distance(body.reshape(-1, 3)), dtype=float).reshape(body.shape[:2]) - r
    return d_tip, d_body


def _trajectory_numpy(x: np.ndarray, dt: float, goals: np.ndarray, gi: np.ndarray, r_gl: float, q: np.ndarray,
                      q_cmd: Any, q_min: np.ndarray, q_max: np.ndarray, atol: np.ndarray, length: np.ndarray,
                      kappa: Any) -> metrics_kernel.Trajectory:
    """:func:`softarm_fmu.evaluation.metrics_kernel.trajectory` by numpy (the kernel repeats these
    operations): the per-sample metrics where the kernel is not available or a value is not finite."""
    n = len(x)
    # the tip's steps once, for the stalls, the speeds and the path length
    steps_m = _row_norms(np.diff(x, axis=0)) if n > 1 else np.zeros(0)
    speed = steps_m / dt
    stalls = stall_intervals(x, dt, goals, gi, r_gl, speed=speed) if n else []
    sat_total, sat_per = saturation_time(q_cmd, dt, q_min, q_max)
    # np.isclose(q, limit, rtol=0, atol) without its generality: |q - limit| <= atol, or equal (infinities)
    at_limit = ((np.abs(q - q_min) <= atol) | (np.abs(q - q_max) <= atol) | (q == q_min) | (q == q_max)).any(axis=1)
    return metrics_kernel.Trajectory(
        steps_m, stalls, [float(np.min(_row_norms(x - g))) for g in goals] if n else [], sat_total, sat_per,
        int(np.count_nonzero(at_limit[:-1])), float(np.min(length)) if n else math.nan,
        float(np.max(length)) if n else math.nan, float(np.max(speed)) if speed.size else 0.0,
        float(np.max(kappa)) if n else math.nan, jerk_integral(x, dt))


def compute_metrics(
    rec: Any,
    dt: float,
    goals: np.ndarray,
    goal_tolerance: np.ndarray,
    *,
    scenario: str,
    controller: str,
    r: float,
    l0: float,
    q_min: np.ndarray,
    q_max: np.ndarray,
    r_gl: float,
    r_l: float | None = None,
    signed_distance: Callable[[np.ndarray], np.ndarray] | None = None,
    distances: tuple[np.ndarray, np.ndarray] | None = None,
    goals_reached_at: Sequence[float | None] | None = None,
    obstacles: Sequence[Any] | None = None,
    steps: int | None = None,
    wall_time_s: float = float("nan"),
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """All metrics of one run as a JSON-ready dict (see the module docstring).

    Parameters
    ----------
    rec : Recording
        Trimmed recording (``t``, ``x_tip``, ``q``, ``q_cmd``, ``length``, ``kappa``,
        ``body``, ``goal_index``).
    dt : float
        Step [s].
    goals : (G, 3) array
        Goal positions, in order; ``goal_tolerance`` (G,) their tolerances.
    r, l0 : float
        Arm radius (body clearance) and relaxed length (relative length band).
    q_min, q_max : (6,) arrays
        Actuator ranges.
    r_gl : float
        Goal-switch radius (stall detection ignores the tip within it).
    r_l : float, optional
        Sensor range (curvature near obstacles).
    signed_distance : callable, optional
        ``points (M, 3) -> (M,)`` signed distance to the nearest obstacle; ``None``
        when there are no obstacles.
    distances : (d_tip, d_body), optional
        :func:`clearances` already computed by the caller (then
        ``signed_distance`` is not called).
    goals_reached_at : sequence, optional
        The controller's reach times; geometric fallback when ``None``.
    """
    x = np.asarray(rec.x_tip, dtype=float)
    n = len(x)
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    tol = np.asarray(goal_tolerance, dtype=float).reshape(-1)
    G = len(goals)
    reached = list(goals_reached_at) if goals_reached_at is not None else \
        geometric_goals_reached(x, dt, goals, tol)
    reached = (reached + [None] * G)[:G]
    n_reached = sum(t is not None for t in reached)

    # current goal per sample: from the controller if it recorded it, else from the reach times
    gi = getattr(rec, "goal_index", None)
    gi = np.asarray(gi, dtype=np.int64) if gi is not None else np.full(n, -1, dtype=np.int64)
    if gi.shape != (n,) or (n > 1 and gi[: n - 1].min() < 0):
        gi = current_goal_index(n, dt, reached)
    q = np.asarray(rec.q, dtype=float)
    atol = 1e-9 * np.abs(np.asarray(q_max, dtype=float) - np.asarray(q_min, dtype=float))
    length = np.asarray(rec.length, dtype=float)
    # the per-sample metrics in one compiled pass where it is available (the same numbers)
    tr = metrics_kernel.trajectory(x, dt, goals, gi, r_gl, STALL_SPEED_M_S, q, rec.q_cmd, q_min, q_max, atol,
                                   length, rec.kappa) if n else None
    if tr is None:
        tr = _trajectory_numpy(x, dt, goals, gi, r_gl, q, rec.q_cmd, q_min, q_max, atol, length, rec.kappa)
    steps_m, stalls = tr.steps_m, tr.stalls
    long_stalls = [(a, b) for a, b in stalls if b - a >= STALL_TIME_S - 1e-9]
    stalled = bool(long_stalls)

    cur = next((i for i, t in enumerate(reached) if t is None), G - 1)
    final_error = float(np.linalg.norm(x[-1] - goals[cur])) if (n and G) else None

    tip_clear = body_clear = None
    mean_kappa_near = None
    if distances is None and signed_distance is not None and n:
        distances = clearances(rec, signed_distance, r)
    if distances is not None and n:
        d_tip, d_body = distances
        tip_clear = float(np.min(d_tip))
        body_clear = float(np.min(d_body))
        if r_l is not None:
            near = d_tip < r_l
            if np.any(near):
                kn = np.asarray(rec.kappa, dtype=float)[near]
                mean_kappa_near = float(np.add.reduce(kn)) / kn.size  # np.mean's sum and division
    collision = bool((tip_clear is not None and tip_clear < 0) or (body_clear is not None and body_clear < 0))
    # the sample whose backbone came closest: where the tube's search starts
    hint = int(np.argmin(d_body)) // (np.size(d_body) // n) if distances is not None and n else None
    tube = tube_contact(rec, obstacles, r, dt, hint) if obstacles and n else None
    if tube is not None and tube.min_clearance < 0.0:
        collision = True

    lmin = tr.length_min_m if n else None
    lmax = tr.length_max_m if n else None
    n_steps = int(steps if steps is not None else max(n - 1, 0))

    m: dict[str, Any] = {
        "scenario": scenario,
        "controller": controller,
        "goals_total": G,
        "goals_reached": n_reached,
        "success": bool(G > 0 and n_reached == G and not collision),
        "collision": collision,
        "stalled": stalled,
        "time_to_goals_s": [_num(t) for t in reached],
        "final_error_m": _num(final_error),
        "min_tip_clearance_m": _num(tip_clear),
        "min_body_clearance_m": _num(body_clear),
        "path_length_m": float(np.sum(steps_m)) if n > 1 else 0.0,  # path_length(x)
        "jerk_integral": tr.jerk_integral,
        "length_min_m": _num(lmin),
        "length_max_m": _num(lmax),
        "length_band_m": _num(lmax - lmin) if n else None,
        "length_band_rel": _num((lmax - lmin) / l0) if n else None,
        "actuator_saturation_s": tr.saturation_s,
        "actuator_saturation_per_actuator_s": tr.saturation_per_actuator_s,
        "state_at_limit_s": float(tr.at_limit_samples * dt) if n > 1 else 0.0,
        "steps": n_steps,
        "sim_time_s": float(n_steps * dt),
        "wall_time_s": _num(wall_time_s),
        "steps_per_s": _num(n_steps / wall_time_s) if wall_time_s and wall_time_s > 0 else None,
        "dt": float(dt),
        "stall_start_s": _num(long_stalls[0][0]) if long_stalls else None,
        "longest_stall_s": float(max((b - a for a, b in stalls), default=0.0)),
        "min_goal_distance_m": tr.goal_min_m if n else [],
        "max_tip_speed_m_s": tr.max_speed_m_s if n > 1 else 0.0,
        "max_kappa_1_m": _num(tr.max_kappa_1_m) if n else None,
        "mean_kappa_near_obstacles_1_m": mean_kappa_near,
    }
    if tube is not None:
        m["min_tube_clearance_m"] = tube.min_clearance
        m["collision_part"] = tube.part
        m["closest_approach_s"] = tube.closest_s
        m["closest_approach_sigma"] = tube.closest_sigma
        m["closest_approach_time_s"] = tube.closest_time_s
        m["closest_obstacle"] = tube.closest_obstacle
    elif n:
        m["min_tube_clearance_m"] = None
        m["collision_part"] = "none"
        m["closest_approach_s"] = None
    if extra:
        m.update(extra)
    return m

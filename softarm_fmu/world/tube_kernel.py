"""The compiled kernel of :func:`softarm_fmu.world.clearance.tube_closest` (rectangles and boxes).

``fmu_src/kernels/tube_closest.c`` repeats the numpy code of the tube's closest approach
operation for operation (the arc point, the signed distances, the samples and their bounds,
the brackets, the end proof, the Brent search), so it returns the values numpy returns, bit
for bit where numpy's ``sin``/``cos`` are the C library's (checked by ``tests/test_tube_kernel.py``).
It differs in order only: it refines the configurations in increasing order of their proven
lower bound and stops where no bound can reach the smallest value found, which numpy's
whole-array passes cannot; on the bench's recordings that is about 5 times faster (2.2 -> 0.45 ms a
run).  Its bounds (:func:`lower_bounds`) take the tighter of the 1-Lipschitz one and one from the
convexity of the distance (tangent planes at the sampled points, the arc's departure from its
tangent line bounded by its curvature); only which configurations are excluded depends on them.
A configuration whose arc strays from an already bounded one's by less than that bound's excess
over the best value found (:func:`drift`: base, curvature, plane and length changes) is excluded
without samples at all, and a hinted configuration (the one whose recorded backbone came
closest) is sampled first, so that the best value is low from the start: on the bench's
recordings that halves the kernel's time again (0.39 -> 0.21 ms a call), with the same values.
:func:`recording` takes a recording's arrays as they are (the base from ``q``, the bending plane
from the backbone) and computes the spheres too, in one call: ``metrics.tube_contact``'s
configurations, spheres and search cost 499 us a call through ``tube_closest`` on the recordings of
four distributions and 298 us in this one call, with the same values.

The shared library is compiled on first use by :func:`softarm_fmu.kernel_build.build`
(:data:`~softarm_fmu.kernel_build.FLAGS`; ``-ffp-contract=off``: no fused multiply-add, so the
rounding is numpy's) into
``kernels/`` of the build folder, named by the digest of its source and command, and loaded
with :mod:`ctypes`.  Where that cannot be done (no compiler, a read-only
folder), :func:`library` returns ``None`` and :func:`status` says why: ``tube_closest`` then
computes the same values with numpy.
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BuildError, ParameterError
from ..kernel_build import address, kernel_source, load

__all__ = ["KIND_BOX", "KIND_RECT", "NAME", "PAR", "closest", "drift", "library", "lower_bounds", "recording",
           "source_path", "status"]

#: The kernel's name: ``fmu_src/kernels/tube_closest.c`` (built by :func:`softarm_fmu.kernel_build.build`).
NAME = "tube_closest"
#: Obstacle kinds and doubles per obstacle of ``softarm_tube_closest`` (``TC_RECT``, ``TC_BOX``, ``TC_PAR``).
KIND_RECT, KIND_BOX, PAR = 1, 2, 14

_D = ctypes.POINTER(ctypes.c_double)
#: Arrays go to the search as their addresses (:func:`~softarm_fmu.kernel_build.address`).
_P = ctypes.c_void_p

_status: dict[str, Any] = {}
#: The numpy type of the kernels' C ``long`` indices.
_LONG = np.int_ if ctypes.sizeof(ctypes.c_long) == 8 else np.int32


def source_path() -> Path:
    """``fmu_src/kernels/tube_closest.c`` of the checkout or the installed package data."""
    return kernel_source(NAME)


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """The loaded kernel (built if needed), or ``None`` if it cannot be had here (see :func:`status`)."""
    lib, _status["reason"] = load(NAME, ("softarm_tube_closest", "softarm_tube_bounds", "softarm_tube_drift",
                                         "softarm_tube_recording"),
                                  include_dirs=[kernel_source(NAME).parent])  # obstacle_geometry.h
    if lib is None:
        return None
    fn = lib.softarm_tube_closest
    bounds = lib.softarm_tube_bounds  # the same library's bound, for lower_bounds
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_long, _P, _P, _P, _P, _P, ctypes.c_long, _P, _P, ctypes.c_double, ctypes.c_double,
                   ctypes.c_long, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_double, _P, _P,
                   _P]
    bounds.restype = ctypes.c_int
    bounds.argtypes = [ctypes.c_long, _D, _D, _D, _D, _D, ctypes.c_int, _D, ctypes.c_int, _D]
    drift = lib.softarm_tube_drift
    drift.restype = ctypes.c_double
    drift.argtypes = [_D] * 5
    rec = lib.softarm_tube_recording
    rec.restype = ctypes.c_int
    rec.argtypes = [ctypes.c_long, _P, ctypes.c_long, _P, _P, _P, _P, ctypes.c_long, ctypes.c_long, _P, _P,
                    ctypes.c_double, ctypes.c_long, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double,
                    ctypes.c_double, _P, _P]
    _status["bounds"] = bounds
    _status["drift"] = drift
    _status["recording"] = rec
    return fn


def lower_bounds(bx: np.ndarray, by: np.ndarray, kappa: np.ndarray, phi: np.ndarray, l: np.ndarray,
                 obstacle: Any, n: int) -> np.ndarray:
    """The lower bound the kernel proves, from ``n`` points, of each configuration's arc distance to
    ``obstacle`` (a rectangle or a box): what it excludes configurations with (for tests).

    Raises
    ------
    BuildError
        Where the kernel is not available (:func:`status`).
    ParameterError
        Unless ``n`` is an integer >= 2.
    """
    if library() is None:
        raise BuildError(f"the tube kernel is not available: {status()}")
    if int(n) != n or n < 2:
        raise ParameterError(f"n must be an integer >= 2 (points of the arc), got {n!r}")
    fn = _status["bounds"]
    kind, par = obstacle_parameters([obstacle])
    cfg = [np.ascontiguousarray(a, dtype=float).reshape(-1) for a in (bx, by, kappa, phi, l)]
    out = np.empty(len(cfg[0]))
    if fn(len(out), *(a.ctypes.data_as(_D) for a in cfg), int(kind[0]), par.ctypes.data_as(_D), int(n),
          out.ctypes.data_as(_D)) != 0:
        raise MemoryError(f"the tube kernel could not allocate the points of {n} samples")
    return out


def drift(a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]) -> float:
    """How far the arc of configuration ``b = (bx, by, kappa, phi, l)`` strays from that of ``a``: every
    point of b's arc is within it of a point of a's arc, the bound by which the kernel excludes a
    configuration from another's coarse bound without sampling it (for tests).

    Raises
    ------
    BuildError
        Where the kernel is not available (:func:`status`).
    """
    if library() is None:
        raise BuildError(f"the tube kernel is not available: {status()}")
    cols = [np.ascontiguousarray([float(x), float(y)]) for x, y in zip(a, b)]
    return float(_status["drift"](*(c.ctypes.data_as(_D) for c in cols)))


def status() -> str:
    """``"loaded <path>"``, or why the kernel is not available (after :func:`library` was called)."""
    library()
    return _status.get("reason", "not loaded")


def obstacle_parameters(obstacles: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(kind (M,) int32, par (M, PAR))`` of rectangles and boxes, as the kernel reads them: the
    packing of :func:`softarm_fmu.world.distance_kernel.pack` (``TC_PAR`` = ``OD_PAR``, the same
    kind codes)."""
    from .distance_kernel import pack
    from .obstacles import Box, Rectangle

    for ob in obstacles:
        if not isinstance(ob, (Rectangle, Box)):
            raise TypeError(f"the tube kernel takes rectangles and boxes, not {type(ob).__name__}")
    return pack(obstacles)


def closest(fn: Any, bx: np.ndarray, by: np.ndarray, kappa: np.ndarray, phi: np.ndarray, l: np.ndarray,
            obstacles: list[Any], r: float, upper: float, n_samples: int, n_coarse: int, n_brackets: int,
            tol: float, margin: float, hint: int = -1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per obstacle, the smallest ``distance - r`` over the configurations that can hold the
    minimum (``inf`` where none can), its configuration (first among equal; -1) and arc length.

    ``upper``: a value the minimum distance is known not to exceed (``inf``: none).  ``hint``: a
    configuration to sample first, a guess of the closest (-1: none); the result does not depend
    on it, only how soon the others can be excluded.
    """
    kind, par = obstacle_parameters(obstacles)
    M = len(obstacles)
    cfg = [np.ascontiguousarray(a, dtype=float) for a in (bx, by, kappa, phi, l)]
    v, s = np.empty(M), np.empty(M)
    k = np.empty(M, dtype=_LONG)
    rc = fn(len(cfg[0]), *(address(a) for a in cfg), M, address(kind), address(par), float(r),
            float(upper), int(hint), int(n_samples), int(n_coarse), int(n_brackets), float(tol), float(margin),
            address(v), address(k), address(s))
    if rc != 0:
        raise MemoryError(f"the tube kernel could not allocate its work arrays for {len(cfg[0])} x {M} configurations")
    return v, k.astype(np.intp), s


def recording(q: np.ndarray, kappa: np.ndarray, l: np.ndarray, phi: np.ndarray | None, body: np.ndarray | None,
              obstacles: list[Any], r: float, hint: int | None, n_samples: int, n_coarse: int, n_brackets: int,
              tol: float, margin: float) -> tuple[float, int, int, float] | None:
    """:func:`softarm_fmu.world.clearance.tube_closest` of a recording's arrays in one compiled call:
    ``(distance, k, m, s)``, the same numbers, or ``None`` where it does not apply (the kernel not
    available, an obstacle that is not a sphere, a rectangle or a box, a value the checks of
    ``tube_closest`` refuse: then ``tube_closest`` computes it, or names the value).

    The configurations are the recording's: base ``q[:, :2]``, ``kappa``, ``l`` and the bending
    plane ``phi``, or (``phi`` ``None``) that of the backbone ``body`` (n, K, 3), as
    :func:`softarm_fmu.evaluation.metrics.recorded_phi` computes it.  The spheres are computed in
    closed form at every configuration (``clearance._sphere_min``'s operations), the rectangles
    and boxes by the search of :func:`closest`, with the spheres' smallest distance as its upper bound.
    """
    from .distance_kernel import pack
    from .obstacles import Box, Rectangle, Sphere

    fn = _status.get("recording") if library() is not None else None
    if fn is None or not all(isinstance(ob, (Sphere, Rectangle, Box)) for ob in obstacles):
        return None
    q = np.ascontiguousarray(q, dtype=float)
    kappa = np.ascontiguousarray(kappa, dtype=float)
    l = np.ascontiguousarray(l, dtype=float)
    n = len(kappa)
    if q.ndim != 2 or q.shape[0] != n or q.shape[1] < 2 or l.shape != (n,) or kappa.shape != (n,):
        return None
    if phi is not None:
        phi = np.ascontiguousarray(phi, dtype=float)
        if phi.shape != (n,):
            return None
        K = 0
    else:
        body = np.ascontiguousarray(body, dtype=float)
        if body.ndim != 3 or body.shape[0] != n or body.shape[2] != 3 or body.shape[1] < 1:
            return None
        K = body.shape[1]
    kind, par = pack(obstacles)
    out = np.empty(2)
    km = np.empty(2, dtype=_LONG)
    rc = fn(n, address(q), q.shape[1], address(kappa), address(l), None if phi is None else address(phi),
            None if body is None or phi is not None else address(body), K, len(obstacles), address(kind),
            address(par), float(r), -1 if hint is None else int(hint), int(n_samples), int(n_coarse),
            int(n_brackets), float(tol), float(margin), address(out), address(km))
    if rc == -1:
        raise MemoryError(f"the tube kernel could not allocate its work arrays for {n} x {len(obstacles)} configurations")
    if rc != 0:
        return None
    return float(out[0]), int(km[0]), int(km[1]), float(out[1])

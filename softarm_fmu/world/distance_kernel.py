"""The compiled signed distances of a recording to its obstacles (spheres, rectangles, boxes).

``fmu_src/kernels/obstacle_distance.c`` repeats the numpy code of
:mod:`softarm_fmu.world.obstacles` operation for operation -- ``signed_distance`` of a
:class:`~softarm_fmu.world.obstacles.Sphere`, :class:`~softarm_fmu.world.obstacles.Rectangle`
and :class:`~softarm_fmu.world.obstacles.Box`, and their exact ``segment_distance``
(:func:`~softarm_fmu.world.obstacles.segment_candidates`) -- so its values are numpy's, bit for
bit (``tests/test_distance_kernel.py``).  It serves the two passes over a whole recording that
cost most outside the co-simulation once the loop itself is compiled:

* :func:`signed_distances`: every sample's distance to every obstacle, what
  :func:`softarm_fmu.evaluation.metrics.obstacle_clearances` returns;
* :func:`path_segments`: the exact closest approach of the tip's straight path between samples,
  searching only the segments whose 1-Lipschitz bound can hold it, what
  :func:`softarm_fmu.studies.bench.path_segment_distance` returns per obstacle.

Each returns ``None`` where the kernel does not apply (an obstacle of another class, a
recording with a non-finite number) or cannot be had here (no compiler, a read-only build
folder: :func:`status` says why); the callers then compute the same values with numpy.  The
library is compiled on first use by :func:`softarm_fmu.kernel_build.build` and loaded with
:mod:`ctypes`, as :mod:`softarm_fmu.world.tube_kernel` is.
"""
from __future__ import annotations

import ctypes
import functools
from typing import Any, NamedTuple, Sequence

import numpy as np

from ..kernel_build import address, kernel_source, load

__all__ = ["KIND_BOX", "KIND_RECT", "KIND_SPHERE", "NAME", "PAR", "RecordingDistances", "library",
           "obstacle_parameters", "pack", "path_segments", "recording_distances", "row_min", "signed_distances",
           "status"]

#: The kernel's name: ``fmu_src/kernels/obstacle_distance.c``.
NAME = "obstacle_distance"
#: Obstacle kinds and doubles per obstacle (``OD_SPHERE``, ``OD_RECT``, ``OD_BOX``, ``OD_PAR``).
KIND_SPHERE, KIND_RECT, KIND_BOX, PAR = 0, 1, 2, 14

#: Arrays go to the kernel as their addresses (:func:`~softarm_fmu.kernel_build.address`).
_P = ctypes.c_void_p
_status: dict[str, Any] = {}
_ZEROS = (0.0,) * PAR


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """The loaded kernel (built if needed), or ``None`` if it cannot be had here (see :func:`status`)."""
    lib, _status["reason"] = load(NAME, ("softarm_signed_distances", "softarm_path_segments", "softarm_row_min",
                                         "softarm_recording_distances"),
                                  include_dirs=[kernel_source(NAME).parent])  # obstacle_geometry.h
    if lib is None:
        return None
    sd, seg, rmin = lib.softarm_signed_distances, lib.softarm_path_segments, lib.softarm_row_min
    rec = lib.softarm_recording_distances
    sd.restype = seg.restype = rmin.restype = rec.restype = ctypes.c_int
    rec.argtypes = [ctypes.c_long, _P, _P, ctypes.c_long, _P, ctypes.c_long, _P, ctypes.c_double, _P, _P, _P, _P, _P]
    sd.argtypes = [ctypes.c_long, _P, _P, ctypes.c_long, _P, ctypes.c_double, _P]
    seg.argtypes = [ctypes.c_long, _P, ctypes.c_long, _P, _P, _P, ctypes.c_double, ctypes.c_double, _P, _P]
    rmin.argtypes = [ctypes.c_long, ctypes.c_long, _P, _P]
    return lib


def status() -> str:
    """``"loaded <path>"``, or why the kernel is not available (after :func:`library` was called)."""
    library()
    return _status.get("reason", "not loaded")


def pack(obstacles: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(kind (M,) int32, par (M, PAR))`` of spheres, rectangles and boxes (or instances of their
    subclasses) as the C kernels read them (``obstacle_geometry.h``; the tube kernel's rectangles
    and boxes the same way).

    Raises
    ------
    TypeError
        For an obstacle of another class.
    """
    from .obstacles import Box, Rectangle, Sphere

    kinds, rows = [], []
    for ob in obstacles:  # rows as lists, one array: a slice assignment per part cost 3 us each
        if isinstance(ob, Sphere):
            kinds.append(KIND_SPHERE)
            rows.append([*ob._c, ob.radius, *_ZEROS[:PAR - 4]])
        elif isinstance(ob, Rectangle):
            kinds.append(KIND_RECT)
            rows.append([*ob._cuv, *ob.normal.tolist(), *ob._h])
        elif isinstance(ob, Box):
            kinds.append(KIND_BOX)
            rows.append([*ob._ch, *_ZEROS[:PAR - 6]])
        else:
            raise TypeError(f"the kernels take spheres, rectangles and boxes, not {type(ob).__name__}")
    return np.array(kinds, dtype=np.int32), np.array(rows, dtype=float).reshape(len(obstacles), PAR)


def obstacle_parameters(obstacles: Sequence[Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`pack` of the obstacles, or ``None`` unless every one is exactly a Sphere, a Rectangle
    or a Box (a subclass may compute its distance otherwise)."""
    from .obstacles import Box, Rectangle, Sphere

    if not all(type(ob) in (Sphere, Rectangle, Box) for ob in obstacles):
        return None
    return pack(obstacles)


def _finite(a: np.ndarray) -> np.ndarray | None:
    a = np.ascontiguousarray(a, dtype=float)
    return a if np.isfinite(a).all() else None


def signed_distances(obstacles: Sequence[Any], points: np.ndarray, sub: float = 0.0,
                     packed: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
    """``[ob.signed_distance(points) - sub for ob in obstacles]`` as one ``(M, N)`` array, the same
    numbers; ``None`` where the kernel does not apply or is not available.

    Parameters
    ----------
    obstacles : sequence of Obstacle
    points : array_like, shape (N, 3)
    sub : float
        Subtracted from every distance (the arm's radius for the backbone).
    packed : (kind, par), optional
        :func:`obstacle_parameters` of ``obstacles``, if the caller has it.
    """
    lib = library()
    kp = (packed if packed is not None else obstacle_parameters(obstacles)) if lib is not None else None
    pts = _finite(np.asarray(points, dtype=float).reshape(-1, 3)) if kp is not None else None
    if pts is None or kp is None:
        return None
    kind, par = kp
    out = np.empty((len(obstacles), len(pts)))
    lib.softarm_signed_distances(len(obstacles), address(kind), address(par), len(pts), address(pts),
                                 float(sub), address(out))
    return out


class RecordingDistances(NamedTuple):
    """A recording's distances to each obstacle and their minima (:func:`recording_distances`)."""

    #: (M, n): ``obstacles[j].signed_distance`` of the tip samples.
    d_tip: np.ndarray
    #: (M, n, K): of the backbone points, minus the arm's radius.
    d_body: np.ndarray
    #: (M, n): ``d_body.min(axis=2)``, each sample's closest backbone point per obstacle.
    body_per_obstacle: np.ndarray
    #: (n,): ``np.min(d_tip, axis=0)``, the tip's clearance per sample.
    tip: np.ndarray
    #: (n,): ``np.min(d_body, axis=0).min(axis=1)``, the backbone's clearance per sample.
    body: np.ndarray


def recording_distances(obstacles: Sequence[Any], x: np.ndarray, body: np.ndarray, r: float,
                        packed: tuple[np.ndarray, np.ndarray] | None = None) -> RecordingDistances | None:
    """The distances of a recording's tip samples ``x`` (n, 3) and backbone points ``body`` (n, K, 3)
    to each obstacle, and their minima per sample, in one compiled call: numpy's numbers
    (:func:`softarm_fmu.evaluation.metrics.obstacle_clearances` and its minima over obstacles and
    backbone points).  ``None`` where the kernel does not apply or is not available, a value is not
    finite, or a minimum is a zero (whose sign numpy's order of reduction decides): then numpy
    computes them."""
    lib = library() if len(obstacles) else None
    kp = (packed if packed is not None else obstacle_parameters(obstacles)) if lib is not None else None
    if kp is None:
        return None
    xs = np.ascontiguousarray(x, dtype=float)  # the kernel refuses a coordinate that is not finite
    bs = np.ascontiguousarray(body, dtype=float)
    if xs.ndim != 2 or xs.shape[1] != 3 or bs.ndim != 3 or bs.shape[2] != 3 or bs.shape[0] != xs.shape[0] \
            or bs.shape[1] < 1:
        return None
    kind, par = kp
    M, n, K = len(obstacles), xs.shape[0], bs.shape[1]
    d_tip, d_body, body_ps = np.empty((M, n)), np.empty((M, n, K)), np.empty((M, n))
    tip, bmin = np.empty(n), np.empty(n)
    if lib.softarm_recording_distances(M, address(kind), address(par), n, address(xs), K, address(bs),
                                       float(r), address(d_tip), address(d_body), address(body_ps),
                                       address(tip), address(bmin)) != 0:
        return None
    return RecordingDistances(d_tip, d_body, body_ps, tip, bmin)


def row_min(a: np.ndarray) -> np.ndarray:
    """``a.min(axis=-1)``, the same numbers, compiled where it is available: numpy's reduction over
    a short last axis (a recording's 17 backbone points per sample) costs about 30 us for 665 rows,
    the kernel's loop a few.  numpy computes it where the kernel is not available or a row holds a
    NaN or a zero (whose sign numpy's order of reduction decides)."""
    a = np.asarray(a)
    lib = library() if a.dtype == np.float64 and a.ndim >= 1 and a.shape[-1] > 0 else None
    if lib is None:
        return a.min(axis=-1)
    c = np.ascontiguousarray(a)
    out = np.empty(a.shape[:-1])
    if lib.softarm_row_min(out.size, a.shape[-1], address(c), address(out)) != 0:
        return a.min(axis=-1)
    return out


def path_segments(obstacles: Sequence[Any], x: np.ndarray, d_x: np.ndarray, touch_m: float,
                  slack: float, packed: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Per obstacle, ``(min(seg), seg <= touch_m)`` of ``seg = ob.segment_distance(x[:-1], x[1:])``,
    searching past two segments only those whose 1-Lipschitz bound (with ``slack``) can hold the
    minimum or touch (:func:`softarm_fmu.studies.bench.path_segment_distance`, the same numbers).

    Parameters
    ----------
    obstacles : sequence of Obstacle
    x : (n, 3) array, n >= 2
        Path samples.
    d_x : (M, n) array
        ``obstacles[j].signed_distance(x)``.
    packed : (kind, par), optional
        :func:`obstacle_parameters` of ``obstacles``, if the caller has it.

    Returns
    -------
    (seg_min (M,), touch (M, n - 1) bool), or ``None`` where the kernel does not apply or is
    not available.
    """
    lib = library()
    kp = (packed if packed is not None else obstacle_parameters(obstacles)) if lib is not None else None
    xs = _finite(np.asarray(x, dtype=float).reshape(-1, 3)) if kp is not None else None
    if xs is None or kp is None or len(xs) < 2:
        return None
    d = _finite(np.asarray(d_x, dtype=float).reshape(len(obstacles), len(xs)))
    if d is None:
        return None
    kind, par = kp
    M, n = len(obstacles), len(xs)
    seg_min = np.empty(M)
    touch = np.empty((M, n - 1), dtype=np.uint8)
    lib.softarm_path_segments(n, address(xs), M, address(kind), address(par), address(d),
                              float(touch_m), float(slack), address(seg_min), address(touch))
    return seg_min, touch.view(bool)

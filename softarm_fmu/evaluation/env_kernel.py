"""The compiled sampler of the bench's environments (:func:`sample`), the same scenes as numpy's.

``fmu_src/kernels/env_sampler.c`` runs the rejection sampler of
:func:`softarm_fmu.evaluation.environments.generate` (``paper``, ``body``/``mixed`` and
``clutter``) on the caller's :class:`numpy.random.Generator`, drawing through numpy's own C
random library (``numpy/random/lib/libnpyrandom.a``, the functions ``Generator.random``,
``.normal`` and ``.integers`` call, on the generator's ``bitgen_t``), so every number is drawn
in numpy's order and is numpy's; a probe of those draws against the Generator's, when the
library is loaded, keeps a numpy whose Generator calls them differently from being used.  Its draws repeat the Python operations on each number in
the same order, its rules decide as the Python rules do (the gap test's shortcuts are sound
bounds either way; the exact gap is numpy's arithmetic, ``obstacle_geometry.h``), and the
obstacles are then built in Python from the drawn numbers: the scenes are byte-identical to
the Python sampler's (``tests/test_env_kernel.py``, thousands of seeds of every distribution).
A scene costs about 0.05 ms instead of 1-2 ms.

:func:`sample` returns ``None`` where the kernel cannot be had here (no compiler, no numpy
random library, a read-only build folder: :func:`status` says why) or does not apply (a spec
with a kind its family does not draw, more than 16 obstacles); ``generate`` then draws in
Python.  Built on first use by :func:`softarm_fmu.kernel_build.build` and loaded with
:mod:`ctypes`.
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError, SoftArmError
from ..kernel_build import address, kernel_source, load

__all__ = ["NAME", "SPEC_LAYOUT", "library", "sample", "status"]

#: The kernel's name: ``fmu_src/kernels/env_sampler.c``.
NAME = "env_sampler"
#: Doubles of a drawn obstacle's constructor numbers (``ARGS``).
ARGS = 11
#: Obstacles the kernel's buffers hold (``MAX_OBSTACLES``).
MAX_OBSTACLES = 16
_FAMILY = {"paper": 0, "body": 1, "clutter": 2}
_status: dict[str, Any] = {}


def _numpy_random() -> tuple[Path, Path]:
    """numpy's C include folder and its random library ``libnpyrandom.a``."""
    root = Path(np.__file__).parent
    return Path(np.get_include()), root / "random" / "lib" / "libnpyrandom.a"


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """The loaded kernel function (built if needed), or ``None`` (see :func:`status`)."""
    inc, lib_a = _numpy_random()
    if not lib_a.is_file() or not (inc / "numpy" / "random" / "bitgen.h").is_file():
        _status["reason"] = f"numpy's C random library is not installed here ({lib_a})"
        return None
    lib, _status["reason"] = load(NAME, ("softarm_env_sample", "softarm_env_spec_doubles", "softarm_env_probe"),
                                  include_dirs=[kernel_source(NAME).parent, inc],
                                  link=[str(lib_a), f"-DSOFTARM_NUMPY_VERSION=\"{np.__version__}\""])
    if lib is None:
        return None
    fn, n_spec = lib.softarm_env_sample, lib.softarm_env_spec_doubles
    P, I = ctypes.c_void_p, ctypes.c_int
    fn.restype = I
    fn.argtypes = [P, I, P, I, P, I, P, P, I, I, P, P, P, P]
    n_spec.restype = I
    if not _draws_as_numpy(lib):
        _status["reason"] = (f"numpy's C random library ({lib_a}) does not draw as numpy.random.Generator "
                             f"{np.__version__} does here: the environments are drawn in Python")
        return None
    _status["spec_doubles"] = int(n_spec())
    return fn


#: Rounds of :func:`_draws_as_numpy`'s probe.
PROBE_ROUNDS = 64


def _probe_generators() -> tuple[np.random.Generator, np.random.Generator]:
    """Two generators in the same state: one drawn from by the kernel, one by numpy."""
    return np.random.default_rng(20261222), np.random.default_rng(20261222)


def _draws_as_numpy(lib: Any) -> bool:
    """Whether the kernel's draws through numpy's C library are the Generator's: ``PROBE_ROUNDS``
    rounds of each kind of draw the sampler makes, from two generators of one seed."""
    probe = lib.softarm_env_probe
    probe.restype = None
    probe.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
    out = np.empty(5 * PROBE_ROUNDS)
    a, b = _probe_generators()
    probe(a.bit_generator.ctypes.bit_generator.value, PROBE_ROUNDS, address(out))
    want = [v for _ in range(PROBE_ROUNDS) for v in (b.random(), b.normal(0.0, 0.02), float(b.integers(1, 4)),
                                                    float(b.integers(9)), float(b.integers(1)))]
    return out.tolist() == want and a.random() == b.random()


def status() -> str:
    """``"loaded <path>"``, or why the kernel is not available (after :func:`library` was called)."""
    library()
    return _status.get("reason", "not loaded")


#: The spec's fields in the order of the kernel's ``spec_t``, with their number of values; a
#: field the spec's class lacks (``clutter``'s walls, ``paper``'s boxes) is packed as zeros.
SPEC_LAYOUT: tuple[tuple[str, int], ...] = (
    ("goal_distance", 2), ("goal_height", 2), ("n_obstacles", 2), ("along", 2), ("lateral_sigma", 1), ("yaw", 1),
    ("max_walls", 1), ("max_fences", 1), ("wall_width", 2), ("wall_top", 1), ("plate_width", 2),
    ("plate_height", 2), ("plate_dip", 2), ("sphere_radius", 2), ("sphere_lift", 2), ("float_radius", 2),
    ("float_vertical", 2), ("float_plate", 4), ("low_radius", 2), ("low_depth", 2), ("box_side", 2),
    ("box_height", 2), ("curtain_width", 2), ("curtain_dip", 2), ("fence_width", 2), ("fence_height", 2),
    ("min_gap", 1), ("vertical", 2), ("rect_width", 2), ("rect_height", 2), ("rect_yaw", 1), ("p_sphere", 1))


@functools.lru_cache(maxsize=64)
def _spec_array(spec: Any, r: float, goal_margin: float, sensor_range: float, gap_slack: float) -> np.ndarray:
    """:func:`_spec_numbers` as a read-only array, once per spec (the specs are frozen)."""
    a = np.array(_spec_numbers(spec, r, goal_margin, sensor_range, gap_slack), dtype=float)
    a.flags.writeable = False
    return a


def _spec_numbers(spec: Any, r: float, goal_margin: float, sensor_range: float, gap_slack: float) -> list[float]:
    """The spec's numbers in the kernel's ``spec_t`` order (:data:`SPEC_LAYOUT`), then the rules'
    constants, each computed as the Python rules compute it."""
    out: list[float] = []
    for name, count in SPEC_LAYOUT:
        v = np.ravel(np.asarray(getattr(spec, name, [0.0] * count), dtype=float)).tolist()
        if len(v) != count:
            raise ParameterError(f"{type(spec).__name__}.{name} = {getattr(spec, name)!r}: expected {count} number(s)")
        out += v
    return out + [float(r), r + goal_margin, sensor_range + goal_margin, float(goal_margin), float(gap_slack)]


def sample(rng: np.random.Generator, spec: Any, family: str, kinds: tuple[str, ...], tip0: np.ndarray,
           body0: np.ndarray, r: float, *, all_kinds: tuple[str, ...], family_kinds: tuple[str, ...],
           goal_margin: float, sensor_range: float, gap_slack: float, max_tries: int,
           obstacle_tries: int) -> tuple[np.ndarray, list[tuple[str, str, list[float]]]] | None:
    """One environment drawn from ``rng`` by the compiled sampler, or ``None`` where it does not apply.

    Parameters
    ----------
    rng : numpy.random.Generator
        Advanced in place, as the Python sampler advances it.
    spec : PaperSpec, BodySpec or ClutterSpec
    family : {"paper", "body", "clutter"}
    kinds : tuple of str
        The spec's kinds (``clutter``: ignored).
    tip0, body0 : arrays
        The start tip (3,) and backbone (N_BODY, 3).
    all_kinds, family_kinds
        ``ALL_KINDS`` (the kernel's kind codes) and the kinds this family can draw.

    Returns
    -------
    (goal (3,), [(kind, class name, constructor numbers), ...])

    Raises
    ------
    SoftArmError
        No valid environment in ``max_tries`` attempts (as ``generate`` raises it).
    """
    fn = library()
    if fn is None or family not in _FAMILY or int(spec.n_obstacles[1]) > MAX_OBSTACLES:
        return None
    if family != "clutter" and not all(k in family_kinds for k in kinds):
        return None  # the Python sampler names the bad kind when it draws it
    codes = np.array([all_kinds.index(k) for k in kinds] if family != "clutter" else [0], dtype=np.int32)
    try:
        nums = _spec_array(spec, r, goal_margin, sensor_range, gap_slack)
    except (ParameterError, TypeError, ValueError):
        return None  # a malformed spec: the Python sampler says what is wrong with it
    if len(nums) != _status["spec_doubles"]:
        raise SoftArmError(f"the environment kernel reads {_status['spec_doubles']} spec numbers, "
                           f"{len(nums)} were packed: the kernel and softarm_fmu.evaluation.env_kernel disagree")
    t0 = np.ascontiguousarray(tip0, dtype=float).reshape(3)
    b0 = np.ascontiguousarray(body0, dtype=float).reshape(-1, 3)
    goal = np.empty(3)
    kind = np.empty(MAX_OBSTACLES, dtype=np.int32)
    cls = np.empty(MAX_OBSTACLES, dtype=np.int32)
    args = np.empty((MAX_OBSTACLES, ARGS))
    bg = rng.bit_generator
    with bg.lock:
        n = fn(bg.ctypes.bit_generator.value, _FAMILY[family], address(nums), len(nums), address(codes),
               len(codes), address(t0), address(b0), int(max_tries), int(obstacle_tries), address(goal),
               address(kind), address(cls), address(args))
    if n < 0:
        return None
    if n == 0:
        return goal, []
    names = ("sphere", "rectangle", "box")
    return goal, [(all_kinds[int(kind[j])], names[int(cls[j])], args[j].tolist()) for j in range(n)]

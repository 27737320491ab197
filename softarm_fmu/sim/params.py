"""``--param NAME=VALUE``: controller gains by name, FMU parameters as ``plant.NAME``.

``plant.tau[3]=0`` sets element 3 (1-based); ``plant.tau=0`` all elements;
``plant.q_max=1,1,5,5,5,2.5e5`` all elements given.  Later assignments win, also over
an element assigned in between (``plant.tau=0.2 plant.tau[3]=0 plant.tau=0.3`` gives
``tau[3] = 0.3``).

Plant values are checked against :data:`PLANT_BOUNDS` before any run
(:func:`check_plant_parameters`): physically motivated ranges, wide enough for any
soft arm one would model with this plant and narrow enough that the beam
kinematics stay finite (``r = 1e-300`` divided by zero, ``E = 1e-300`` gave NaN
set-points).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ..errors import ParameterError

__all__ = ["PLANT_PREFIX", "PLANT_BOUNDS", "parse_params", "check_plant_parameters"]

PLANT_PREFIX = "plant."


# --------------------------------------------------------------------------- parameters

#: Allowed range of each plant parameter (every element), SI units, with the reason.
#: ``q_min`` / ``q_max`` are per actuator (base x, base y [m], tendons f1-f3 [N], pressure p [Pa]).
PLANT_BOUNDS: dict[str, tuple[tuple[float, float], ...] | tuple[float, float]] = {
    "r": (1e-4, 1.0),        # cross-section radius: 0.1 mm (a thread) to 1 m
    "E": (1e2, 1e12),        # Young's modulus: soft gels (~1 kPa) up to diamond
    "p0": (1e3, 1e8),        # relaxed (absolute) pressure: near vacuum to 1000 bar
    "l0": (1e-3, 10.0),      # relaxed length: 1 mm to 10 m
    "tau": (0.0, 1e3),       # actuator time constants (0 = ideal)
    "rate_max": (0.0, 1e12),  # rate limits (0 = none)
    "q_min": ((-1e3, 1e3),) * 2 + ((0.0, 1e6),) * 3 + ((0.0, 1e9),),
    "q_max": ((-1e3, 1e3),) * 2 + ((0.0, 1e6),) * 3 + ((0.0, 1e9),),
}
_WHY = {"r": "m", "E": "Pa", "p0": "Pa", "l0": "m", "tau": "s", "rate_max": "per s"}


def check_plant_parameters(fmu: Any, plant: Mapping[str, Any]) -> dict[str, Any]:
    """Resolve the plant assignments against ``fmu`` and check them against :data:`PLANT_BOUNDS`.

    Returns :meth:`~softarm_fmu.fmi.FMUFile.resolve_parameters` (base name -> all values).
    Only parameters that were assigned are checked (and ``q_min <= q_max`` when either was).

    Raises
    ------
    ParameterError
        Naming the parameter (``plant.r``, ``plant.q_max[6]``), its value and the allowed range.
    """
    import numpy as np

    resolved = fmu.resolve_parameters(dict(plant))
    for base, vals in resolved.items():
        bounds = PLANT_BOUNDS.get(base)
        if bounds is None:
            continue
        vals = np.asarray(vals, dtype=float).reshape(-1)
        per_element = isinstance(bounds[0], tuple)
        for i, v in enumerate(vals):
            if per_element:
                lo, hi = bounds[i] if i < len(bounds) else (-math.inf, math.inf)
            else:
                lo, hi = bounds
            if not lo <= v <= hi:
                name = f"{PLANT_PREFIX}{base}" + (f"[{i + 1}]" if vals.size > 1 else "")
                raise ParameterError(f"{name} = {v:g} is outside its allowed range [{lo:g}, {hi:g}]"
                                     + (f" {_WHY[base]}" if base in _WHY else ""))
    if "q_min" in resolved or "q_max" in resolved:
        def value(n: str) -> Any:
            if n in resolved:
                return np.asarray(resolved[n], dtype=float).reshape(-1)
            start = fmu.variable(n).start if fmu.has(n) else None
            return None if start is None else np.asarray(start, dtype=float).reshape(-1)

        lo_v, hi_v = value("q_min"), value("q_max")
        if lo_v is not None and hi_v is not None and lo_v.shape == hi_v.shape:
            bad = np.flatnonzero(lo_v > hi_v)
            if bad.size:
                i = int(bad[0])
                raise ParameterError(f"{PLANT_PREFIX}q_min[{i + 1}] = {lo_v[i]:g} exceeds "
                                     f"{PLANT_PREFIX}q_max[{i + 1}] = {hi_v[i]:g}")
    return resolved


def _parse_value(name: str, text: str) -> float | list[float]:
    parts = [p for p in str(text).replace(";", ",").split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"parameter {name!r}: value {text!r} is not a number "
                             "(expected a float or a comma-separated list of floats)") from None
    if not all(math.isfinite(v) for v in vals):
        raise ParameterError(f"parameter {name!r}: value {text!r} is not finite")
    return vals[0] if len(vals) == 1 else vals


def parse_params(items: Sequence[str] | Mapping[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``NAME=VALUE`` items into controller-gain overrides and plant parameters.

    Parameters
    ----------
    items : sequence of "NAME=VALUE" strings, or a mapping NAME -> value
        ``plant.``-prefixed names are FMU parameters, the others controller gains.

    Returns
    -------
    (gains, plant) : tuple of dict
        Gain overrides (for :func:`softarm_fmu.controller.gains.gains_from_overrides`) and plant
        parameters without the prefix (for :meth:`softarm_fmu.fmi.FMUFile.resolve_parameters`).

    Raises
    ------
    ParameterError
        For an item without ``=``, an empty name, or a plant value that is not a number.
    """
    gains: dict[str, Any] = {}
    plant: dict[str, Any] = {}
    if items is None:
        return gains, plant
    pairs: list[tuple[str, Any]]
    if isinstance(items, Mapping):
        pairs = [(str(k), v) for k, v in items.items()]
    else:
        pairs = []
        for it in items:
            if "=" not in str(it):
                raise ParameterError(f"--param {it!r}: expected NAME=VALUE, e.g. K_v=40 or plant.tau[3]=0")
            k, v = str(it).split("=", 1)
            pairs.append((k.strip(), v.strip()))
    for k, v in pairs:
        if not k:
            raise ParameterError(f"parameter with empty name (value {v!r})")
        if k.startswith(PLANT_PREFIX):
            name = k[len(PLANT_PREFIX):]
            if not name:
                raise ParameterError(f"parameter {k!r}: missing FMU parameter name after 'plant.'")
            # a later assignment wins, also over an element assigned in between: re-inserting
            # the key moves it after that element (the assignments are applied in order)
            plant.pop(name, None)
            plant[name] = _parse_value(k, v) if isinstance(v, str) else v
        else:
            gains[k] = v
    return gains, plant

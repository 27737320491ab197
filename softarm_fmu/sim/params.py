"""``--param NAME=VALUE``: controller gains by name, FMU parameters as ``plant.NAME``.

``plant.tau[3]=0`` sets element 3 (1-based); ``plant.tau=0`` all elements;
``plant.q_max=1,1,5,5,5,2.5e5`` all elements given.  Later assignments win, also over
an element assigned in between (``plant.tau=0.2 plant.tau[3]=0 plant.tau=0.3`` gives
``tau[3] = 0.3``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ..errors import ParameterError

__all__ = ["PLANT_PREFIX", "parse_params"]

PLANT_PREFIX = "plant."


# --------------------------------------------------------------------------- parameters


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

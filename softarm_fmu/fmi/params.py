"""Parameter assignments by name, checked against an FMU's model description."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError, VariableError
from .names import parse_element_name

if TYPE_CHECKING:  # pragma: no cover
    from .description import FMUFile

__all__ = ["resolve_parameters", "assign_elements"]


def assign_elements(ref: Any, idx: Sequence[int] | None, value: Any, cur: np.ndarray | None, what: str,
                    error: Callable[[str], Exception]) -> np.ndarray:
    """Whole-variable values of ``ref`` after ``ref[idx] = value``.

    Parameters
    ----------
    ref : VariableRef
        The variable (``size``, ``start``, ``flat_index``).
    idx : tuple of int or None
        1-based element index of a structured name, or ``None`` for the whole variable.
    value : float or sequence of float
        One value (an element, or broadcast to the whole variable) or one per element.
    cur : ndarray or None
        The values so far (``None``: the start values, NaN where there is none); updated in place.
    what : str
        How the messages name the assignment (``"plant parameter 'tau[2]'"``).
    error : callable
        The exception class (or factory) raised with the message.

    Raises
    ------
    Exception
        ``error(message)`` if the value is not a finite number or its count fits neither
        one element nor the whole variable.
    """
    try:
        vals = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise error(f"{what} = {value!r} is not a number") from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise error(f"{what} = {value!r} is not a finite number")
    if cur is None:
        cur = ref.start.copy() if ref.start is not None else np.full(ref.size, np.nan)
    k = ref.flat_index(idx)
    if k is not None:
        if vals.size != 1:
            raise error(f"{what} is one element; got {vals.size} values")
        cur[k] = vals[0]
    elif vals.size in (1, ref.size):
        cur[:] = vals
    else:
        raise error(f"{what} has {ref.size} elements; got {vals.size} values (give 1 or {ref.size})")
    return cur


def resolve_parameters(fmu: "FMUFile", params: Mapping[str, float | Sequence[float]]) -> dict[str, np.ndarray]:
    """Check parameter assignments and turn them into whole-variable values.

    Keys are ``NAME`` (a scalar, or a whole array: one value broadcast to all
    elements or one value per element) or ``NAME[i]`` / ``NAME[i,j]`` (one
    element, 1-based as in FMI 2.0 structured names; for an FMI 3.0 array the
    other elements keep their start values or earlier assignments).  Later keys
    override earlier ones.

    Returns
    -------
    dict
        Base name -> flat array of all its elements' values.

    Raises
    ------
    ParameterError
        If a name is unknown or not a Float64 parameter, an index is out of
        range, or a value is not a finite number; the message names it.
    """
    arrays: dict[str, np.ndarray] = {}
    for key, value in params.items():
        base, idx = parse_element_name(str(key))
        try:
            ref = fmu.variable(base)
        except VariableError:
            raise ParameterError(
                f"unknown plant parameter {key!r}; the FMU {fmu.path.name!r} has {fmu.parameter_names()}"
            ) from None
        if ref.causality != "parameter":
            raise ParameterError(
                f"{key!r} is not a parameter of {fmu.path.name!r} (causality {ref.causality!r}); "
                f"parameters: {fmu.parameter_names()}"
            )
        if ref.type != "Float64":
            raise ParameterError(f"plant parameter {key!r} is {ref.type}; only Float64 can be set")
        cur = assign_elements(ref, idx, value, arrays.get(base), f"plant parameter {key!r}", ParameterError)
        arrays[base] = cur
    for base, cur in arrays.items():
        if np.any(np.isnan(cur)):
            raise ParameterError(
                f"array parameter {base!r} has no start values for all elements; set it whole"
            )
    return arrays

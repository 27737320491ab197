"""Variable names of FMUs: FMI 2.0 structured names, FMI types, start values, FMI versions.

Arrays are addressed by their base name in both FMI versions: FMI 2.0 has only
scalars, so an array ``q`` is the set of structured names ``q[1]`` ... ``q[6]``
(``J[1,1]`` ... ``J[3,6]``, 1-based, row-major); FMI 3.0 declares one array variable.
"""
from __future__ import annotations

import re
from typing import Sequence

import numpy as np

from ..errors import FMUError, ParameterError

__all__ = ["parse_element_name", "element_of", "fmi_type", "parse_start", "fmi_major_version",
           "STATUS", "ERROR_STATUS", "status_name"]

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: Statuses at or above this one are errors (Discard included: the step was not done).
ERROR_STATUS = 2

_ELEMENT_RE = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<idx>\s*\d+\s*(?:,\s*\d+\s*)*)\]$")
#: FMI 2.0 derivative of an array element: ``der(q[3])`` is element 3 of ``der(q)``.
_DER_ELEMENT_RE = re.compile(r"^der\((?P<base>[^\[\]()]+)\[(?P<idx>\d+(?:,\d+)*)\]\)$")


def status_name(status: int) -> str:
    """``"OK"``, ``"Warning"``, ... for an FMI status code (the number itself if unknown)."""
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


def parse_element_name(name: str) -> tuple[str, tuple[int, ...] | None]:
    """Split ``"tau[3]"`` into ``("tau", (3,))`` and ``"r"`` into ``("r", None)``.

    Indices are 1-based, as in FMI 2.0 structured names.

    Raises
    ------
    ParameterError
        If the brackets are malformed or an index is < 1.
    """
    name = name.strip()
    if "[" not in name and "]" not in name:
        return name, None
    m = _ELEMENT_RE.match(name)
    if m is None:
        raise ParameterError(
            f"malformed variable name {name!r}; expected NAME or NAME[i] or NAME[i,j] (1-based)"
        )
    idx = tuple(int(s) for s in m.group("idx").split(","))
    if any(i < 1 for i in idx):
        raise ParameterError(f"index in {name!r} must be >= 1 (FMI structured names are 1-based)")
    return m.group("base").strip(), idx


def element_of(name: str) -> tuple[str, tuple[int, ...]] | None:
    """``("q", (3,))`` for the FMI 2.0 element name ``"q[3]"``, ``("der(q)", (3,))`` for
    ``"der(q[3])"``, ``None`` for a name that is not an array element."""
    m = _DER_ELEMENT_RE.match(name)
    if m is not None:
        return f"der({m.group('base')})", tuple(int(s) for s in m.group("idx").split(","))
    m = _ELEMENT_RE.match(name)
    if m is not None:
        return m.group("base"), tuple(int(s) for s in m.group("idx").split(","))
    return None


def fmi_type(t: str) -> str:
    """FMI 3.0 type name of an FMI 2.0 or 3.0 type (``Real`` -> ``Float64``)."""
    return {"Real": "Float64", "Integer": "Int32"}.get(t, t)


def parse_start(values: Sequence[str | None]) -> np.ndarray | None:
    """Start values as a flat float array (FMI 3.0 arrays: space-separated), ``None`` if any is missing."""
    if any(v is None for v in values):
        return None
    try:
        out: list[float] = []
        for v in values:
            out.extend(float(s) for s in str(v).split())
    except ValueError:
        return None
    return np.asarray(out, dtype=float)


def fmi_major_version(version: str, where: str = "FMU") -> int:
    """2 or 3 from an ``fmiVersion`` attribute (``"2.0"``, ``"3.0"``).

    Raises
    ------
    FMUError
        For any other version, naming ``where``.
    """
    v = str(version).strip()
    if v.startswith("2."):
        return 2
    if v.startswith("3."):
        return 3
    raise FMUError(f"{where} is FMI {v!r}; expected FMI 2.0 or 3.0")

"""Value-reference layout of the project's small Co-Simulation models (SoftArmNav, SoftArmSupply).

Their declarations (``nav_variables``, ``supply_variables``) list the variables once; this
module gives every variable its value references, the same way for both: ``0`` is time,
then all Float64 scalars, then Int32, then Boolean, each type contiguous and in
declaration order.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Sequence

from ..errors import VariableError
from ..variables import Variable

__all__ = ["TYPES", "VR_TIME", "Layout", "layout"]

#: Order of the types in the value-reference layout.
TYPES: tuple[str, ...] = ("Float64", "Int32", "Boolean")
#: Value reference of the independent variable (FMI 3.0 only).
VR_TIME = 0


@dataclass(frozen=True)
class Layout:
    """A model's variables with their value references."""

    model: str
    variables: tuple[Variable, ...]

    @property
    def first_vr(self) -> dict[str, int]:
        """First value reference of each type present."""
        return {t: min(v.vr for v in self.variables if v.type == t) for t in TYPES
                if any(v.type == t for v in self.variables)}

    @property
    def count(self) -> dict[str, int]:
        """Number of scalars of each type."""
        return {t: sum(v.size for v in self.variables if v.type == t) for t in TYPES}

    def exports(self) -> tuple[tuple[Variable, ...], dict[str, int], dict[str, int], Callable[[str], Variable]]:
        """What a table module exports: ``VARIABLES, FIRST_VR, COUNT, by_name``."""
        return self.variables, self.first_vr, self.count, self.by_name

    def by_name(self, name: str) -> Variable:
        """The variable called ``name`` (:class:`VariableError` listing the known names)."""
        for v in self.variables:
            if v.name == name:
                return v
        raise VariableError(f"no {self.model} variable {name!r}; known: {[v.name for v in self.variables]}")


def layout(model: str, decl: Sequence[Variable]) -> Layout:
    """Assign value references to ``decl`` (see the module docstring)."""
    out: dict[str, Variable] = {}
    vr = VR_TIME + 1
    for t in TYPES:
        for v in decl:
            if v.type == t:
                out[v.name] = replace(v, vr=vr)
                vr += v.size
    return Layout(model, tuple(out[v.name] for v in decl))

"""FMU files: the model description read once and indexed by variable base name.

:class:`FMUFile` reads and extracts an FMU once (FMI 2.0 or 3.0, Co-Simulation) and
resolves variables **by name**: a scalar, an FMI 3.0 array, or the complete set of an
FMI 2.0 array's structured names (``q[1]`` ... ``q[6]``), each with its shape, value
references, causality, variability and start values (:class:`VarRef`).  Nothing here
is specific to the SoftArm model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from ..errors import FMUError, ParameterError, VariableError
from .extract import extract_fmu
from .names import element_of, fmi_major_version, fmi_type, parse_start

if TYPE_CHECKING:  # pragma: no cover
    from .instance import FMUInstance

__all__ = ["VarRef", "FMUFile", "load_fmu"]


@dataclass(frozen=True)
class VarRef:
    """A (scalar or array) variable of an FMU, resolved by name.

    Attributes
    ----------
    name : str
        Base name (``"q"``, ``"J"``, ``"r"``).
    type : str
        ``"Float64"`` (FMI 2.0 ``Real``), ``"Boolean"``, or another FMI type name.
    shape : tuple of int
        ``()`` for scalars.
    vrs : tuple of int
        FMI 2.0: one value reference per element (row-major).
        FMI 3.0: the single value reference of the (array) variable.
    causality, variability : str
        As declared in the model description.
    start : numpy.ndarray or None
        Start values (flattened, row-major) or ``None`` if not all elements have one.
    """

    name: str
    type: str
    shape: tuple[int, ...]
    vrs: tuple[int, ...]
    causality: str
    variability: str
    start: np.ndarray | None

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        return math.prod(self.shape)  # 1 for a scalar's shape ()

    def flat_index(self, idx: tuple[int, ...] | None) -> int | None:
        """Row-major 0-based index of the 1-based element ``idx`` (``None`` -> ``None``).

        Raises
        ------
        ParameterError
            If ``idx`` has the wrong rank or lies outside the shape.
        """
        if idx is None:
            return None
        shape = self.shape if self.shape else (1,)
        if len(idx) != len(shape) or any(not 1 <= i <= n for i, n in zip(idx, shape)):
            raise ParameterError(
                f"index {list(idx)} out of range for {self.name!r} of shape {list(self.shape)} "
                "(1-based)"
            )
        return int(np.ravel_multi_index(tuple(i - 1 for i in idx), shape))


class FMUFile:
    """An FMU read and extracted once; instantiate it as often as needed.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file (or an already extracted folder).

    Attributes
    ----------
    path : Path
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    unzipdir : Path
        Folder the FMU was extracted to.

    Raises
    ------
    FMUError
        If the file does not exist, cannot be read, or has no Co-Simulation interface.
    """

    def __init__(self, path: str | Path) -> None:
        from fmpy import read_model_description

        self.path = Path(path).resolve()
        if not self.path.exists():
            raise FMUError(f"FMU {str(self.path)!r} does not exist")
        try:
            md = read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises plain Exceptions
            raise FMUError(f"cannot read the model description of {str(self.path)!r}: {exc}") from exc
        if md.coSimulation is None:
            raise FMUError(f"FMU {str(self.path)!r} has no Co-Simulation interface (expected one)")
        self.fmi_version = fmi_major_version(str(md.fmiVersion), f"FMU {str(self.path)!r}")
        self.model_description = md
        if self.path.is_dir():
            self.unzipdir = self.path
        else:
            self.unzipdir = extract_fmu(self.path)
        self._by_name = {v.name: v for v in md.modelVariables}
        self._elements: dict[str, list[tuple[tuple[int, ...], object]]] = {}
        if self.fmi_version == 2:
            for v in md.modelVariables:
                el = element_of(v.name)
                if el is not None:
                    self._elements.setdefault(el[0], []).append((el[1], v))
        self._cache: dict[str, VarRef] = {}
        #: The library FMPy loaded for the first instance and its FMI functions' ctypes prototypes
        #: (name -> (argtypes, restype)), reused by later instances (:class:`softarm_fmu.fmi.instance._Library`).
        self._prototypes: tuple[str, dict[str, tuple[object, object]]] | None = None
        self._library: Any = None

    @property
    def model_identifier(self) -> str:
        """The Co-Simulation model identifier (name of the shared library)."""
        return self.model_description.coSimulation.modelIdentifier

    def has(self, name: str) -> bool:
        """Whether the FMU declares a variable (scalar or array) called ``name``."""
        try:
            self.variable(name)
        except VariableError:
            return False
        return True

    def variable(self, name: str) -> VarRef:
        """Resolve the variable ``name`` (base name, no index).

        Raises
        ------
        VariableError
            If the FMU has no such variable (a ``KeyError``; the message names the FMU).
        FMUError
            If an FMI 2.0 array's structured names do not form a complete array.
        """
        if name in self._cache:
            return self._cache[name]
        ref = self._resolve(name)
        self._cache[name] = ref
        return ref

    def _resolve(self, name: str) -> VarRef:
        sv = self._by_name.get(name)
        if sv is not None:
            shape = tuple(int(n) for n in (getattr(sv, "shape", None) or ()))
            start = parse_start([sv.start])  # FMI 3.0 arrays: space-separated list
            if start is not None and start.size != (int(np.prod(shape)) if shape else 1):
                start = None
            return VarRef(name, fmi_type(sv.type), shape, (int(sv.valueReference),),
                          str(sv.causality), str(sv.variability), start)
        elems = self._elements.get(name)
        if not elems:
            raise VariableError(f"FMU {self.path.name!r} has no variable {name!r}")
        rank = {len(i) for i, _ in elems}
        if len(rank) != 1:
            raise FMUError(f"FMU {self.path.name!r}: elements of {name!r} have mixed ranks {sorted(rank)}")
        shape = tuple(max(i[d] for i, _ in elems) for d in range(rank.pop()))
        n = int(np.prod(shape))
        table: dict[int, object] = {}
        for idx, v in elems:
            table[int(np.ravel_multi_index(tuple(i - 1 for i in idx), shape))] = v
        if len(table) != n:
            raise FMUError(
                f"FMU {self.path.name!r}: array {name!r} of shape {list(shape)} has "
                f"{len(table)} of its {n} elements declared"
            )
        svs = [table[k] for k in range(n)]
        types = {fmi_type(v.type) for v in svs}
        if len(types) != 1:
            raise FMUError(f"FMU {self.path.name!r}: elements of {name!r} have mixed types {sorted(types)}")
        first = svs[0]
        return VarRef(name, types.pop(), shape, tuple(int(v.valueReference) for v in svs),
                      str(first.causality), str(first.variability), parse_start([v.start for v in svs]))

    def parameter_names(self) -> list[str]:
        """Base names of all variables with causality ``parameter``."""
        names: list[str] = []
        for v in self.model_description.modelVariables:
            base = v.name
            el = element_of(v.name) if self.fmi_version == 2 else None
            if el is not None:
                base = el[0]
            if str(v.causality) == "parameter" and base not in names:
                names.append(base)
        return names

    def resolve_parameters(self, params: Mapping[str, float | Sequence[float]]) -> dict[str, np.ndarray]:
        """Check parameter assignments; see :func:`softarm_fmu.fmi.params.resolve_parameters`."""
        from .params import resolve_parameters

        return resolve_parameters(self, params)

    def instantiate(self, instance_name: str = "instance", logging_on: bool = False) -> "FMUInstance":
        """Load the shared library and instantiate a Co-Simulation slave."""
        from .instance import instantiate

        return instantiate(self, instance_name, logging_on)

    def shared_library(self) -> Any:
        """The library of the instances after the first, loaded and bound once
        (:class:`softarm_fmu.fmi.instance._Library`); unloaded when this object is collected,
        which its instances prevent while they exist (each holds its FMU file)."""
        if self._library is None:
            if self._prototypes is None:
                raise FMUError(f"FMU {self.path.name!r}: the shared library is made after a first instance")
            from .instance import _Library

            self._library = _Library(*self._prototypes)
        return self._library

    def __del__(self) -> None:
        lib = getattr(self, "_library", None)
        if lib is not None:
            self._library = None
            try:
                lib.freeLibrary()
            except Exception:  # at interpreter exit fmpy may be gone; the process unloads it anyway
                pass


_LOADED: dict[tuple[str, float, int], FMUFile] = {}


def load_fmu(path: str | Path) -> FMUFile:
    """Read and extract the FMU at ``path`` (cached per process by path, mtime and size)."""
    p = Path(path).resolve()
    try:
        st = p.stat()
        key = (str(p), st.st_mtime, st.st_size)
    except OSError as exc:
        raise FMUError(f"FMU {str(p)!r} does not exist") from exc
    f = _LOADED.get(key)
    if f is None:
        f = FMUFile(p)
        _LOADED[key] = f
    return f

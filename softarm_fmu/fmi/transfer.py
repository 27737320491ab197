"""Preallocated readers and writers: several Float64 variables in one FMI call.

The value references and the value buffer are ctypes arrays made once; the values are
exposed as numpy views on the buffer, so a co-simulation loop builds no Python lists
per call.
"""
from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .names import ERROR_STATUS

if TYPE_CHECKING:  # pragma: no cover
    from ..errors import FMUError
    from .description import VarRef
    from .instance import FMUInstance

__all__ = ["Float64Reader", "Float64Writer"]


class _Transfer:
    """Preallocated value references and value buffer for several Float64 variables."""

    def __init__(self, inst: "FMUInstance", refs: Sequence["VarRef"]) -> None:
        self.inst = inst
        self.refs = list(refs)
        n_values = sum(r.size for r in refs)
        vrs = [vr for r in refs for vr in r.vrs]
        self._vrs = (ctypes.c_uint32 * len(vrs))(*vrs)
        self._nvr = len(vrs)
        self._nval = n_values
        self._buf = (ctypes.c_double * max(n_values, 1))()
        #: numpy view on the whole ctypes buffer (shares memory).
        self.values = np.ctypeslib.as_array(self._buf)[:n_values]
        self._views: dict[str, np.ndarray] = {}
        off = 0
        for r in refs:
            v = self.values[off:off + r.size]
            self._views[r.name] = v.reshape(r.shape) if r.shape else v.reshape(())
            off += r.size

    def __getitem__(self, name: str) -> np.ndarray:
        """numpy view (shaped like the variable) on the buffer part of ``name``."""
        return self._views[name]

    def _call(self, fn: object, fname: str) -> None:
        st = self.inst._transfer_call(fn, self._vrs, self._nvr, self._buf, self._nval)
        if st >= ERROR_STATUS:
            raise self.error(fname, st)

    def error(self, fname: str, status: int) -> "FMUError":
        """The :class:`~softarm_fmu.errors.FMUError` of this transfer's call ``fname`` returning ``status``."""
        return self.inst.call_error(fname, self.refs, status)


class Float64Reader(_Transfer):
    """Reads several Float64 variables with one ``fmi2GetReal`` / ``fmi3GetFloat64`` call.

    After :meth:`read`, ``reader["q"]`` is a numpy view of shape ``(6,)`` on the
    ctypes buffer (overwritten by the next :meth:`read`: copy what you keep).
    """

    def read(self) -> np.ndarray:
        """Fetch the current values into the buffer; return the flat view."""
        self._call(self.inst._get, self.inst.get_name)
        return self.values


class Float64Writer(_Transfer):
    """Writes several Float64 variables with one ``fmi2SetReal`` / ``fmi3SetFloat64`` call.

    Fill ``writer.values`` (or ``writer["q_cmd"]``) in place, then :meth:`write`.
    """

    def write(self) -> None:
        """Send the buffer's values to the FMU."""
        self._call(self.inst._set, self.inst.set_name)

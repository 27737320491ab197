"""Telemetry channels a controller declares, so the master records them without probing.

Bottom layer: imported by controllers (which declare their channels) and by the master
(which allocates and fills them); imports nothing of the package.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Channel"]


@dataclass(frozen=True)
class Channel:
    """One recorded telemetry channel.

    Attributes
    ----------
    shape : tuple of int
        Shape of one sample (``()`` for a scalar).
    fill : float
        Value of a sample where nothing was reported (NaN, or -1 for an index).
    dtype : str
        numpy dtype of the recorded array.
    """

    shape: tuple[int, ...] = ()
    fill: float = math.nan
    dtype: str = "float64"

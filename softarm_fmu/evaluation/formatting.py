"""Numbers in tables: one formatter for the command line and the generated documents."""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["fmt"]


def fmt(v: Any, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    """``v`` (times ``scale``) with ``digits`` significant digits and ``unit``; ``-`` for None, yes/no for bools."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)) and scale == 1.0:
        return str(v)
    try:
        return f"{float(v) * scale:.{digits}g}{unit}"
    except (TypeError, ValueError):
        return str(v)

"""softarm-fmu: a co-simulation FMU and control-design toolbox for a soft inflatable arm.

The plant (beam kinematics on a planar mobile base plus actuator dynamics) is
an FMU built from ``fmu_src/``; the navigation controller of the paper runs in
Python and is co-simulated with it through FMPy; python-control analyses the
PD-stop and null-space loops.
"""
from __future__ import annotations

from pathlib import Path

__version__ = "0.1.0"

__all__ = ["build_fmu", "__version__"]


def build_fmu(fmi_version: int | str = 2, out_dir: str | Path | None = None) -> Path:
    """Build (or reuse, if up to date) the SoftArm FMU.

    See :func:`softarm_fmu.fmu.build.build_fmu`.
    """
    from .fmu.build import build_fmu as _build

    return _build(fmi_version, out_dir)

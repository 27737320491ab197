"""Where the project's files are."""
from __future__ import annotations

import os
from pathlib import Path

from .errors import BuildError

PACKAGE_DIR = Path(__file__).resolve().parent


def project_root() -> Path:
    """Root of the source checkout (holds ``fmu_src/`` and ``models/``).

    The package is used from an editable install (``pip install -e .``) or a
    checkout; ``SOFTARM_ROOT`` overrides the location.

    Raises
    ------
    BuildError
        If no directory with ``fmu_src/SoftArm`` is found.
    """
    env = os.environ.get("SOFTARM_ROOT")
    candidates = [Path(env)] if env else []
    candidates.append(PACKAGE_DIR.parent)
    for c in candidates:
        if (c / "fmu_src" / "SoftArm").is_dir():
            return c
    raise BuildError(
        f"cannot find fmu_src/SoftArm under {[str(c) for c in candidates]}; "
        "install the project from its checkout with 'pip install -e .' or set SOFTARM_ROOT"
    )


def fmu_src_dir() -> Path:
    """``fmu_src/SoftArm`` of the checkout."""
    return project_root() / "fmu_src" / "SoftArm"


def scenarios_dir() -> Path:
    """``models/scenarios`` of the checkout."""
    return project_root() / "models" / "scenarios"


def default_build_dir() -> Path:
    """Default output folder for built FMUs (``build/fmu`` in the checkout)."""
    return project_root() / "build" / "fmu"

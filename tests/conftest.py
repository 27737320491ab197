"""Shared pytest fixtures.

``fmu_paths`` builds both SoftArm FMUs once per test session with
:func:`softarm_fmu.fmu.build.build_fmu` (incremental: an up-to-date FMU in the
output folder is reused) and returns ``{2: Path, 3: Path}``; ``nav_paths`` the same
for the controller FMU SoftArmNav (:func:`softarm_fmu.fmu.nav_build.build_nav_fmu`).  The output
folder is ``build/fmu`` of the checkout, or ``$SOFTARM_TEST_FMU_DIR`` if set.  ``no_compiler``:
a test without a C compiler, where the compiled kernels fall back to Python.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_paths() -> dict[int, Path]:
    """Paths of the FMI 2.0 and FMI 3.0 SoftArm FMUs, built once per session."""
    from softarm_fmu.fmu.build import build_fmu

    out = os.environ.get("SOFTARM_TEST_FMU_DIR") or None
    return {v: build_fmu(v, out) for v in (2, 3)}


@pytest.fixture(scope="session")
def nav_paths() -> dict[int, Path]:
    """Paths of the FMI 2.0 and FMI 3.0 SoftArmNav FMUs, built once per session."""
    from softarm_fmu.fmu.nav_build import build_nav_fmu

    out = os.environ.get("SOFTARM_TEST_FMU_DIR") or None
    return {v: build_nav_fmu(v, out) for v in (2, 3)}


@pytest.fixture
def no_compiler(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):  # noqa: ANN201
    """A process in which no C compiler is found and the build folder is empty: the compiled
    kernels (tube closest approach, FMI exchange, obstacle distances, trajectory metrics, environment sampler) are reloaded from nothing and cannot be
    built; yields the build folder.  The kernels' caches are emptied before and after."""
    from softarm_fmu.evaluation import env_kernel, metrics_kernel
    from softarm_fmu.fmi import exchange
    from softarm_fmu.world import distance_kernel, tube_kernel

    caches = (tube_kernel.library, exchange.library, distance_kernel.library, metrics_kernel.library,
              env_kernel.library)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("SOFTARM_BUILD_DIR", str(tmp_path / "build"))
    for cached in caches:
        cached.cache_clear()
    yield tmp_path / "build"
    for cached in caches:
        cached.cache_clear()

"""Build hook: ship the top-level ``fmu_src/`` and ``models/`` inside the wheel.

The repository keeps the C sources (``fmu_src/<Model>/``) and the scenarios
(``models/``) at its top level.  When a wheel is built (``pip install .``,
``python -m build``), this hook copies both folders, whole, into
``softarm_fmu/_data/`` of the build tree only, where
:mod:`softarm_fmu.resources` finds them through ``importlib.resources``.
Nothing is copied in the repository, and an editable install
(``pip install -e .``) uses the top-level folders directly.

Everything else (metadata, dependencies, entry points) is in ``pyproject.toml``;
``MANIFEST.in`` puts both folders into the sdist so that a wheel can be built from it.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py as _build_py

HERE = Path(__file__).resolve().parent

#: Top-level folders shipped as package data, and where they go in the package.
DATA_DIRS = ("fmu_src", "models")
DATA_TARGET = Path("softarm_fmu") / "_data"

#: Never shipped (build products, editor and cache files).
_IGNORE = shutil.ignore_patterns("__pycache__", "*.py[cod]", "*.o", "*.so", "*.dylib", "*.dll",
                                 "*.fmu", "*.stamp", "*.lock", ".*", "*~")


class build_py(_build_py):
    """``build_py`` that also copies ``fmu_src/`` and ``models/`` into ``softarm_fmu/_data``."""

    def _data_files(self) -> list[tuple[Path, Path]]:
        """(source, destination relative to the build folder) of every shipped data file."""
        pairs: list[tuple[Path, Path]] = []
        for name in DATA_DIRS:
            top = HERE / name
            if not top.is_dir():
                raise SystemExit(f"setup.py: {top} is missing; build from a checkout or a complete sdist")
            for src in sorted(top.rglob("*")):
                rel = src.relative_to(HERE)
                if src.is_file() and not _ignored(rel):
                    pairs.append((src, DATA_TARGET / rel))
        return pairs

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # the editable install reads the top-level folders of the checkout
        for src, rel in self._data_files():
            dest = Path(self.build_lib) / rel
            self.mkpath(str(dest.parent))
            self.copy_file(str(src), str(dest), preserve_mode=False)

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = super().get_outputs(include_bytecode)
        if not getattr(self, "editable_mode", False):
            outputs += [str(Path(self.build_lib) / rel) for _, rel in self._data_files()]
        return outputs


def _ignored(rel: Path) -> bool:
    """``True`` if any part of ``rel`` matches the ignore patterns."""
    return any(_IGNORE(str(rel.parent), [part]) for part in rel.parts)


setup(cmdclass={"build_py": build_py})

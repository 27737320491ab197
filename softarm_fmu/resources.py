"""Where the project's files are.

Two layouts are supported:

* **a checkout** (or an editable install, ``pip install -e .``): the C sources
  and the scenarios are the top-level folders ``fmu_src/`` and ``models/`` of
  the repository, next to the package; built FMUs go to ``build/fmu`` there.
* **an installed wheel** (``pip install .`` or ``pip install softarm_fmu-*.whl``):
  the same two folders ship inside the package as ``softarm_fmu/_data/fmu_src``
  and ``softarm_fmu/_data/models`` (copied there by ``setup.py`` when the wheel
  is built; they are not in the repository); built FMUs go to a user cache
  folder, ``$XDG_CACHE_HOME/softarm-fmu/fmu`` (default ``~/.cache/softarm-fmu/fmu``),
  never into ``site-packages``.

Environment overrides: ``SOFTARM_ROOT`` names a folder laid out like a checkout
(holding ``fmu_src/SoftArm``; it wins over both layouts), ``SOFTARM_BUILD_DIR``
the folder of built FMUs (in either layout).
"""
from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

from .errors import BuildError

PACKAGE_DIR = Path(__file__).resolve().parent

#: Folder of the package data in an installed wheel (absent in a checkout).
DATA_DIRNAME = "_data"

#: The FMU model folder under ``fmu_src/`` that the build compiles.
DEFAULT_MODEL = "SoftArm"


def _has_sources(root: Path) -> bool:
    return (root / "fmu_src" / DEFAULT_MODEL).is_dir()


def checkout_root() -> Path | None:
    """Root of the source checkout (``SOFTARM_ROOT`` if set), or ``None`` in an installed wheel.

    Raises
    ------
    BuildError
        If ``SOFTARM_ROOT`` is set but holds no ``fmu_src/SoftArm``.
    """
    env = os.environ.get("SOFTARM_ROOT")
    if env:
        root = Path(env)
        if not _has_sources(root):
            raise BuildError(f"SOFTARM_ROOT={env!r} holds no fmu_src/{DEFAULT_MODEL}; "
                             "point it at a folder laid out like the repository, or unset it")
        return root
    root = PACKAGE_DIR.parent
    return root if _has_sources(root) else None


def package_data_dir() -> Path | None:
    """``softarm_fmu/_data`` of an installed wheel, or ``None`` if the package has none."""
    from importlib import resources

    d = resources.files(__package__).joinpath(DATA_DIRNAME)
    # A wheel installs as plain files, so the traversable is a real path; a package
    # imported from a zip archive has no usable C sources for the compiler anyway.
    if isinstance(d, Path) and _has_sources(d):
        return d
    return None


def data_root() -> Path:
    """Folder holding ``fmu_src/`` and ``models/``: the checkout, else the package data.

    Raises
    ------
    BuildError
        If neither is found.
    """
    root = checkout_root()
    if root is not None:
        return root
    data = package_data_dir()
    if data is not None:
        return data
    raise BuildError(
        f"cannot find fmu_src/{DEFAULT_MODEL}: not in a checkout ({PACKAGE_DIR.parent}) and the "
        f"installed package has no data folder ({PACKAGE_DIR / DATA_DIRNAME}); reinstall the "
        "package from a wheel or sdist built with its setup.py, or set SOFTARM_ROOT to a checkout"
    )


def project_root() -> Path:
    """Root of the source checkout (holds ``fmu_src/``, ``models/``, ``README.md``).

    ``SOFTARM_ROOT`` overrides the location.  For the C sources and scenarios
    use :func:`fmu_src_dir` / :func:`scenarios_dir`, which also work in an
    installed wheel.

    Raises
    ------
    BuildError
        If the package is not used from a checkout.
    """
    root = checkout_root()
    if root is None:
        raise BuildError(
            f"not in a source checkout: {PACKAGE_DIR.parent} has no fmu_src/{DEFAULT_MODEL} "
            "(the package is installed from a wheel); set SOFTARM_ROOT to a checkout, or give an "
            "explicit output folder"
        )
    return root


def is_installed() -> bool:
    """``True`` when the files come from an installed wheel's package data (no checkout)."""
    return checkout_root() is None


def fmu_src_root() -> Path:
    """``fmu_src/``: one sub-folder per FMU model (``SoftArm``, ...)."""
    return data_root() / "fmu_src"


def fmu_src_dir(model: str = DEFAULT_MODEL) -> Path:
    """``fmu_src/<model>`` (default ``fmu_src/SoftArm``) of the checkout or the package data."""
    return fmu_src_root() / model


def models_dir() -> Path:
    """``models/`` of the checkout or the package data."""
    return data_root() / "models"


def scenarios_dir() -> Path:
    """``models/scenarios`` of the checkout or the package data."""
    return models_dir() / "scenarios"


def user_cache_dir() -> Path:
    """The user's cache folder of the project: ``$XDG_CACHE_HOME/softarm-fmu`` or ``~/.cache/softarm-fmu``

    (on Windows ``%LOCALAPPDATA%/softarm-fmu/cache``)."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "softarm-fmu"
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "softarm-fmu" / "cache"
    return Path.home() / ".cache" / "softarm-fmu"


def default_build_dir() -> Path:
    """Default output folder for built FMUs.

    ``$SOFTARM_BUILD_DIR`` if set; else ``build/fmu`` of the checkout; else, in
    an installed wheel, ``fmu`` in the user cache folder (:func:`user_cache_dir`).
    """
    env = os.environ.get("SOFTARM_BUILD_DIR")
    if env:
        return Path(env).expanduser()
    root = checkout_root()
    if root is not None:
        return root / "build" / "fmu"
    return user_cache_dir() / "fmu"


__all__ = [
    "DATA_DIRNAME", "DEFAULT_MODEL", "PACKAGE_DIR", "checkout_root", "compiler", "data_root",
    "default_build_dir", "fmu_src_dir", "fmu_src_root", "is_installed", "models_dir",
    "package_data_dir", "project_root", "scenarios_dir", "source_commit", "user_cache_dir",
]


def source_commit() -> str:
    """Short commit of the checkout the package runs from (``+`` if tracked files differ), or the version.

    Generated documents carry it beside the command that made them.
    """
    import subprocess

    from . import __version__

    root = checkout_root()
    if root is None or not (root / ".git").exists():
        return f"softarm-fmu {__version__}"
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return f"softarm-fmu {__version__}"
    return head + ("+" if dirty else "")


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` if set, else ``cc``, else ``gcc``.

    Raises
    ------
    BuildError
        If none of them is on the ``PATH``.
    """
    env = os.environ.get("CC", "").strip()
    candidates = [shlex.split(env)] if env else [["cc"], ["gcc"]]
    for cmd in candidates:
        if cmd and shutil.which(cmd[0]):
            return cmd
    raise BuildError(f"no C compiler found (tried {[c[0] for c in candidates if c]}); "
                     "install gcc or clang, or set CC")


def fmi_headers_dir() -> Path:
    """Folder of the FMI 2.0 / 3.0 headers shipped with fmpy (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise BuildError(f"FMI headers not found in {d}; expected fmi2Functions.h and fmi3Functions.h "
                         "(reinstall fmpy==0.3.32)")
    return d

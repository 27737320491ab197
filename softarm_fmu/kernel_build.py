"""Compiling the toolbox's C kernels (``fmu_src/kernels/``) into shared libraries, on first use.

A kernel is one C99 file that :mod:`ctypes` loads: :mod:`softarm_fmu.world.tube_kernel` (the
tube's closest approach), :mod:`softarm_fmu.world.distance_kernel` (a recording's distances to
its obstacles), :mod:`softarm_fmu.evaluation.metrics_kernel` (its per-sample metrics),
:mod:`softarm_fmu.evaluation.env_kernel` (the bench's environments) and
:mod:`softarm_fmu.fmi.exchange` (set, doStep and get of an FMU in one call).  :func:`build` compiles it with the project's C compiler
(:func:`softarm_fmu.resources.compiler`) into ``kernels/`` of the build folder
(:func:`softarm_fmu.resources.default_build_dir`), named by the digest of its source, the
headers of its include folders and the command, so a changed source or header is rebuilt and
processes building at once each rename a whole library into place.  :func:`load` builds and loads
it, or says why it cannot be had here: each kernel module's ``library()`` and ``status()``.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Sequence

from .errors import BuildError
from .resources import compiler, default_build_dir, fmu_src_root

__all__ = ["FLAGS", "address", "build", "kernel_source", "load"]

#: Compiler flags of every kernel (besides include folders, the source, ``-o`` and ``-lm``):
#: ``-ffp-contract=off``, no fused multiply-add, so that a kernel repeating numpy's arithmetic
#: rounds as numpy does.  ``-O3 -fno-math-errno`` lets the compiler vectorise loops over points
#: (``sqrt`` need not set ``errno``): the obstacle distances of a recording take half the time,
#: with the same values (IEEE arithmetic in the same order; nothing reassociated, no fast math).
FLAGS: tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O3", "-fno-math-errno", "-fPIC",
                          "-shared", "-ffp-contract=off")


def kernel_source(name: str) -> Path:
    """``fmu_src/kernels/<name>.c`` of the checkout or the installed package data."""
    return fmu_src_root() / "kernels" / f"{name}.c"


def _digest(src: Path, include_dirs: Sequence[Path], cmd: Sequence[str]) -> str:
    h = hashlib.sha256(src.read_bytes())
    for d in include_dirs:
        for header in sorted(Path(d).glob("*.h")):
            h.update(header.name.encode() + b"\0" + header.read_bytes())
    h.update(shlex.join(cmd).encode())
    return h.hexdigest()[:16]


def build(name: str, include_dirs: Sequence[Path] = (), out_dir: Path | None = None,
          link: Sequence[str] = ()) -> Path:
    """The shared library of kernel ``name``, compiled unless it is already there.

    Parameters
    ----------
    name : str
        The kernel: ``fmu_src/kernels/<name>.c``.
    include_dirs : sequence of Path
        ``-I`` folders (their ``*.h`` files count in the digest).
    out_dir : Path, optional
        Where the library goes (default ``kernels/`` of the build folder).
    link : sequence of str
        Further arguments after the source (static libraries to link, defines); they count in
        the digest.

    Returns
    -------
    Path
        ``<out_dir>/<name>-<digest>.so``; libraries of the same kernel with another digest
        are removed (a process that loaded one keeps its mapping).

    Raises
    ------
    BuildError
        No compiler, or the compiler failed (its command and output in the message).
    OSError
        ``out_dir`` cannot be written.
    """
    src = kernel_source(name)
    out_dir = default_build_dir() / "kernels" if out_dir is None else Path(out_dir)
    cc = compiler()
    incs = [f"-I{d}" for d in include_dirs]
    lib = out_dir / f"{name}-{_digest(src, include_dirs, [*cc, *FLAGS, *incs, *link])}.so"
    if lib.is_file():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}-", suffix=".so", dir=out_dir)
    os.close(fd)
    cmd = [*cc, *FLAGS, *incs, str(src), *link, "-o", tmp, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
        if proc.returncode != 0:
            raise BuildError(f"compiling the kernel {name} failed (exit {proc.returncode}):\n"
                             f"$ {shlex.join(cmd)}\n{proc.stdout}{proc.stderr}".rstrip())
        os.replace(tmp, lib)  # atomic
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for old in out_dir.glob(f"{name}-*.so"):
        if old != lib:
            try:
                old.unlink()
            except OSError:
                pass
    return lib


def address(a: Any) -> int:
    """The address of a C-contiguous numpy array's data, for a kernel's ``c_void_p`` argument.

    ``ctypes.addressof(ctypes.c_char.from_buffer(a))``: a third of what ``a.ctypes.data`` costs
    (measured here 0.5 against 1.5 us; a study's run passes about 30 arrays to the kernels outside
    its loop), else ``a.ctypes.data`` (a read-only or empty array, which ``from_buffer`` refuses).
    """
    import ctypes

    try:
        return ctypes.addressof(ctypes.c_char.from_buffer(a))
    except (TypeError, ValueError, BufferError):
        return a.ctypes.data


def load(name: str, symbols: Sequence[str], include_dirs: Sequence[Path] = (),
         link: Sequence[str] = ()) -> tuple[Any, str]:
    """Kernel ``name`` built (:func:`build`) and loaded with :mod:`ctypes`: ``(library, "loaded <path>")``,
    or ``(None, why not)`` -- no compiler, a compile error, a folder that cannot be written, a library
    that cannot be loaded or lacks one of ``symbols`` -- as ``"TypeName: message"``, what each kernel
    module's ``status()`` reports before its callers compute the same values without it."""
    import ctypes

    try:
        path = build(name, include_dirs=include_dirs, link=link)
        lib = ctypes.CDLL(str(path))
        for sym in symbols:
            getattr(lib, sym)
    except (BuildError, OSError, AttributeError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    return lib, f"loaded {path}"

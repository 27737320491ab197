"""Compile the C sources in ``fmu_src/SoftArm`` and zip the SoftArm FMU (FMI 2.0 or 3.0).

Compile rule (agreed with the C sources): every ``*.c`` in ``fmu_src/SoftArm``
except ``fmi3Functions.c`` for FMI 2.0 and except ``fmi2Functions.c`` for
FMI 3.0; include directories ``sources/`` and the FMI headers of the installed
fmpy (``fmpy/c-code``); flags :data:`CFLAGS` and ``-lm``.

The FMU holds ``modelDescription.xml``, ``binaries/<platform>/SoftArm.<ext>``
and ``sources/`` (the C files of that FMI version, every header, and for FMI 3.0
``buildDescription.xml``; FMI 2.0 lists the files in ``<SourceFiles>``), so
``fmutool -compile-sources`` or ``fmpy compile`` rebuilds it on another platform.

Building is incremental: a content digest of the sources, the variable table,
the generator code and the compiler command is stored next to the FMU
(``<fmu>.stamp``); :func:`build_fmu` recompiles only when the FMU or its stamp
is missing, the digest differs or the FMU file no longer has the size and SHA-256
the stamp recorded.  The content digest (the same without the
compiler) and the rendered model description of each FMI version give that
version's ``guid`` / ``instantiationToken`` (:func:`~.model_description.fmu_token`),
so the FMI 2.0 and 3.0 tokens differ.

Cross platforms (opt-in, ``softarm build --platforms linux64,win64,darwin64``): besides
the binary of this machine (always built, ``linux64`` here) the same sources are compiled
with ``python -m ziglang cc`` (the ``ziglang`` package, extra ``[cross]``) for
:data:`CROSS_PLATFORMS`: ``win64`` gives ``binaries/win64/<id>.dll`` (FMI 2.0) /
``binaries/x86_64-windows/<id>.dll`` (FMI 3.0), a PE32+ DLL against the Universal CRT;
``darwin64`` gives ``binaries/darwin64/<id>.dylib`` (FMI 2.0, x86_64) /
``binaries/x86_64-darwin/<id>.dylib`` and ``binaries/aarch64-darwin/<id>.dylib`` (FMI 3.0,
one thin Mach-O per platform tuple, macOS 11 or newer, arm64 ad-hoc signed by the linker).
Each cross binary's export table is read (:mod:`.binformat`) and must hold exactly the FMI
functions.  The platform set (and zig's version) is part of the build digest.

The sources come from :func:`softarm_fmu.resources.fmu_src_dir`: ``fmu_src/SoftArm``
of the checkout, or the package data of an installed wheel (read only: ``vr.h``
is then generated into the FMU without touching the installed file).  The
default output folder is :func:`softarm_fmu.resources.default_build_dir`.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import importlib.util
import ctypes
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Iterator, Sequence

from . import binformat, codegen, model_description as md
from .. import variables
from ..errors import BuildError
from ..outdir import check_out_dir
from ..resources import compiler, default_build_dir, fmi_headers_dir, fmu_src_dir, package_data_dir

#: Compiler flags (besides include directories, definitions, sources, output and ``-lm``).
CFLAGS: tuple[str, ...] = (
    "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
)
#: Libraries to link.
LIBS: tuple[str, ...] = ("-lm",)

#: Glue file of each FMI version; the other version's glue is excluded from a build.
GLUE = {2: "fmi2Functions.c", 3: "fmi3Functions.c"}
#: The folder of the glue shared by the project's FMUs (``fmu_src/common``).
COMMON = "common"
#: Headers of ``fmu_src/common`` the plant's glue includes too (copied into its ``sources/``).
SHARED_HEADERS: tuple[str, ...] = ("fmi2_log.h",)

#: The platform of this machine's compiler (always built) and the default platform set.
NATIVE_PLATFORM = "linux64"
DEFAULT_PLATFORMS: tuple[str, ...] = (NATIVE_PLATFORM,)
#: Cross platforms: name -> ``(zig target, library suffix, {FMI version: binaries/ folder})``
#: per binary.  FMI 2.0 has no folder for arm64 macOS (its ``darwin64`` is x86_64).
CROSS_PLATFORMS: dict[str, tuple[tuple[str, str, dict[int, str]], ...]] = {
    "win64": (("x86_64-windows-gnu", ".dll", {2: "win64", 3: "x86_64-windows"}),),
    "darwin64": (("x86_64-macos.11.0", ".dylib", {2: "darwin64", 3: "x86_64-darwin"}),
                 ("aarch64-macos.11.0", ".dylib", {3: "aarch64-darwin"})),
}
#: Every platform name ``--platforms`` accepts, in the order they are built.
PLATFORM_NAMES: tuple[str, ...] = (NATIVE_PLATFORM, *CROSS_PLATFORMS)
#: Flags of the cross builds besides :data:`CFLAGS` (``-s``: no debug info, no ``.pdb``).
CROSS_CFLAGS: tuple[str, ...] = ("-s",)

#: Functions declared ``FMIx_Export fmixNameTYPE fmixName;`` in the FMI headers.
_EXPORT_RE = r"FMI{v}_Export\s+fmi{v}\w+TYPE\s+(fmi{v}\w+)\s*;"


def required_functions(fmi_version: int | str) -> list[str]:
    """Every function the FMI headers declare for ``fmi_version`` (all must be exported).

    An importer binds them all when it loads the library (fmpy does), so the
    binary must export each one, even those that only return an error.
    """
    import re

    v = fmi_major(fmi_version)
    text = (fmi_headers_dir() / f"fmi{v}Functions.h").read_text()
    names = re.findall(_EXPORT_RE.format(v=v), text)
    if not names:
        raise BuildError(f"no exported functions found in fmi{v}Functions.h of {fmi_headers_dir()}")
    return names


#: Python modules whose code shapes the FMU (part of the digest).
_GENERATOR_MODULES = (codegen, md, variables)

#: Fixed timestamp of the zip members (reproducible archives).
_ZIP_DATE = (2024, 1, 1, 0, 0, 0)


# --------------------------------------------------------------------------- platform
def fmi_major(fmi_version: int | str) -> int:
    """2 or 3 from ``2``, ``"2"``, ``"2.0"``, ``3``, ``"3.0"``.

    Raises
    ------
    BuildError
        For any other value.
    """
    s = str(fmi_version).strip()
    major = s.split(".")[0]
    if major in ("2", "3") and s in (major, f"{major}.0"):
        return int(major)
    raise BuildError(f"unsupported FMI version {fmi_version!r}; expected 2 or 3 (or '2.0', '3.0')")


def platform_dir(fmi_version: int | str) -> str:
    """``binaries/`` sub-folder of this machine.

    FMI 3.0 uses the platform tuple (``x86_64-linux``, ``aarch64-linux``,
    ``x86_64-darwin`` ...).  FMI 2.0 names only ``linux32/64``, ``darwin32/64``
    and ``win32/64``; on a 64-bit ARM host we follow fmpy, which looks for
    ``linux64`` / ``darwin64`` there.
    """
    import fmpy

    return fmpy.platform if fmi_major(fmi_version) == 2 else fmpy.platform_tuple


def library_suffix() -> str:
    """Shared library suffix of this machine (``.so``, ``.dylib``, ``.dll``)."""
    import fmpy

    return fmpy.sharedLibraryExtension


def parse_platforms(platforms: str | Sequence[str] | None) -> tuple[str, ...]:
    """The platform set of a build from ``"linux64,win64"`` or a sequence (``None``: default).

    ``all`` means every platform; the native ``linux64`` is always included; the result is
    in :data:`PLATFORM_NAMES` order without repeats.

    Raises
    ------
    BuildError
        For an unknown name.
    """
    if platforms is None:
        return DEFAULT_PLATFORMS
    items = platforms.split(",") if isinstance(platforms, str) else list(platforms)
    names = {p.strip() for p in items if p.strip()}
    if "all" in names:
        names = set(PLATFORM_NAMES)
    unknown = sorted(names - set(PLATFORM_NAMES))
    if unknown:
        raise BuildError(f"unknown platform(s) {unknown}; expected a comma list of {list(PLATFORM_NAMES)} or all")
    names.add(NATIVE_PLATFORM)
    return tuple(p for p in PLATFORM_NAMES if p in names)


def zig_command() -> list[str]:
    """``[python, -m, ziglang]`` -- the cross compiler of the ``ziglang`` package.

    Raises
    ------
    BuildError
        If ``ziglang`` is not installed (one line naming the package).
    """
    if importlib.util.find_spec("ziglang") is None:
        raise BuildError("cross-compiling for win64/darwin64 needs the Python package 'ziglang' "
                         "(pip install ziglang, or pip install 'softarm-fmu[cross]')")
    return [sys.executable, "-m", "ziglang"]


@functools.lru_cache(maxsize=None)
def _zig_version(cmd: tuple[str, ...]) -> str:
    try:
        proc = subprocess.run(list(cmd) + ["version"], capture_output=True, text=True, errors="replace",
                              timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"cannot run {shlex.join(cmd)} version: {exc}") from None
    if proc.returncode != 0:
        raise BuildError(f"{shlex.join(cmd)} version failed: {proc.stderr.strip()}")
    return proc.stdout.strip()


def cross_targets(fmi_version: int | str, platforms: Sequence[str]) -> list[tuple[str, str, str]]:
    """``(zig target, suffix, binaries/ folder)`` of every cross binary of this platform set."""
    v = fmi_major(fmi_version)
    return [(target, suffix, folders[v]) for p in platforms for target, suffix, folders in CROSS_PLATFORMS.get(p, ())
            if v in folders]


# --------------------------------------------------------------------------- sources
def source_files(fmi_version: int | str, src: Path | None = None) -> tuple[list[Path], list[Path]]:
    """C files and headers of a build, sorted by name.

    Returns
    -------
    (list of Path, list of Path)
        The ``*.c`` files for this FMI version and every ``*.h``.

    Raises
    ------
    BuildError
        If the folder has no C file or lacks the glue of this version.
    """
    v = fmi_major(fmi_version)
    src = Path(src) if src is not None else fmu_src_dir()
    other = GLUE[5 - v]
    c_files = sorted(p for p in src.glob("*.c") if p.name != other)
    names = [p.name for p in c_files]
    if GLUE[v] not in names:
        raise BuildError(f"{src} has no {GLUE[v]} (FMI {v}.0 glue); C files found: {names}")
    return c_files, sorted(list(src.glob("*.h")) + shared_headers(src), key=lambda p: p.name)


def common_dir(src: Path | None = None) -> Path:
    """``fmu_src/common`` next to the model folder ``src`` (default: the sources in use)."""
    return (Path(src) if src is not None else fmu_src_dir()).parent / COMMON


def shared_headers(src: Path | None = None) -> list[Path]:
    """The headers of :data:`SHARED_HEADERS` in :func:`common_dir` (the plant's build ships them too).

    Raises
    ------
    BuildError
        If one is missing, or the model folder holds a file of the same name.
    """
    src = Path(src) if src is not None else fmu_src_dir()
    out = []
    for name in SHARED_HEADERS:
        p = common_dir(src) / name
        if not p.is_file():
            raise BuildError(f"{p} not found: the plant's FMI glue includes {name} from {common_dir(src)}")
        if (src / name).exists():
            raise BuildError(f"{src} and {common_dir(src)} both hold {name}; a file name must be unique in sources/")
        out.append(p)
    return out


def ensure_vr_header(src: Path | None = None) -> bool:
    """Regenerate ``vr.h`` if it differs from the variable table.

    Returns
    -------
    bool
        ``True`` if the file was (re)written.
    """
    src = Path(src) if src is not None else fmu_src_dir()
    path = src / codegen.HEADER_RELPATH.name
    text = codegen.vr_header()
    if path.is_file() and path.read_text() == text:
        return False
    path.write_text(text)
    print(f"softarm build: regenerated {path} from softarm_fmu/variables.py", file=sys.stderr)
    return True


def content_digest(src: Path | None = None) -> str:
    """SHA-256 over every C source and header, the variable table and the generator code.

    This digest (shared by the FMI 2.0 and 3.0 builds) and each version's model
    description give that version's token (:func:`~.model_description.fmu_token`).
    """
    src = Path(src) if src is not None else fmu_src_dir()
    h = hashlib.sha256()
    for p in sorted(list(src.glob("*.c")) + list(src.glob("*.h")) + shared_headers(src), key=lambda p: p.name):
        h.update(b"src\0" + p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(b"table\0" + repr(variables.VARIABLES).encode() + b"\0")
    for mod in _GENERATOR_MODULES + (sys.modules[__name__],):
        h.update(b"gen\0" + mod.__name__.encode() + b"\0" + Path(mod.__file__).read_bytes() + b"\0")
    return h.hexdigest()


def build_digest(fmi_version: int | str, content: str, cc: Sequence[str],
                 platforms: Sequence[str] = DEFAULT_PLATFORMS) -> str:
    """Digest of one build: content digest, FMI version, compiler command and its version, platforms.

    With a cross platform, the zig version too (:func:`zig_command`: a ``BuildError`` without ziglang).
    """
    try:
        ver = subprocess.run(list(cc) + ["--version"], capture_output=True, text=True,
                             errors="replace", check=False).stdout
    except OSError as exc:
        raise BuildError(f"cannot run the C compiler {cc[0]!r}: {exc}") from None
    h = hashlib.sha256()
    for part in (content, str(fmi_major(fmi_version)), shlex.join(cc), ver, " ".join(CFLAGS + LIBS),
                 str(fmi_headers_dir()), platform_dir(fmi_version)):
        h.update(part.encode() + b"\0")
    platforms = tuple(platforms)
    if platforms != DEFAULT_PLATFORMS:
        h.update(b"platforms\0" + ",".join(platforms).encode() + b"\0")
        if cross_targets(fmi_version, platforms):
            h.update(b"zig\0" + _zig_version(tuple(zig_command())).encode() + b"\0"
                     + " ".join(CROSS_CFLAGS).encode() + b"\0")
    return h.hexdigest()


def fmu_filename(fmi_version: int | str) -> str:
    """File name of the FMU: ``SoftArm-fmi2.fmu`` or ``SoftArm-fmi3.fmu``."""
    return f"{md.MODEL_IDENTIFIER}-fmi{fmi_major(fmi_version)}.fmu"


# --------------------------------------------------------------------------- compile + package
def _compile(stage: Path, fmi_version: int, c_names: Sequence[str], cc: Sequence[str],
             identifier: str = md.MODEL_IDENTIFIER) -> Path:
    """Compile ``stage/sources`` into ``stage/binaries/<platform>/<identifier>.<ext>``."""
    out = stage / "binaries" / platform_dir(fmi_version) / (identifier + library_suffix())
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = (list(cc) + list(CFLAGS) + ["-Isources", f"-I{fmi_headers_dir()}"]
           + [f"sources/{n}" for n in c_names] + ["-o", str(out.relative_to(stage))] + list(LIBS))
    try:
        proc = subprocess.run(cmd, cwd=stage, capture_output=True, text=True, errors="replace")
    except OSError as exc:
        raise BuildError(f"cannot run the C compiler {cc[0]!r}: {exc}") from None
    if proc.returncode != 0 or not out.is_file():
        raise BuildError(
            f"compiling the FMI {fmi_version}.0 {identifier} FMU failed (exit {proc.returncode}):\n"
            f"$ {shlex.join(cmd)}\n{proc.stdout}{proc.stderr}".rstrip()
        )
    return out


def _compile_cross(stage: Path, fmi_version: int, c_names: Sequence[str], platforms: Sequence[str],
                   identifier: str = md.MODEL_IDENTIFIER) -> list[Path]:
    """Cross-compile ``stage/sources`` for every cross binary of ``platforms`` (in parallel).

    Each compiler runs in a scratch folder outside the FMU (zig writes an import library
    beside a DLL); only the library itself is copied to ``binaries/<folder>/``.  Its
    exports must be exactly :func:`required_functions` (Mach-O: plus the linker's own
    :data:`~.binformat.MACHO_LINKER_SYMBOLS`).
    """
    targets = cross_targets(fmi_version, platforms)
    if not targets:
        return []
    zig = zig_command()
    required = set(required_functions(fmi_version))
    sources = (stage / "sources").resolve()
    out: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="softarm-cross-") as scratch:
        jobs = []
        for target, suffix, folder in targets:
            work = Path(scratch) / folder
            work.mkdir()
            lib = work / (identifier + suffix)
            # a dylib records its install name: the build's scratch path unless told (reproducible builds)
            name = [f"-Wl,-install_name,@rpath/{lib.name}"] if suffix == ".dylib" else []
            cmd = (zig + ["cc", "-target", target] + list(CFLAGS) + list(CROSS_CFLAGS) + name
                   + [f"-I{sources}", f"-I{fmi_headers_dir()}"] + [str(sources / n) for n in c_names]
                   + ["-o", str(lib)] + list(LIBS))
            try:
                proc = subprocess.Popen(cmd, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True, errors="replace")
            except OSError as exc:
                raise BuildError(f"cannot run the cross compiler {zig[0]!r}: {exc}") from None
            jobs.append((target, folder, lib, cmd, proc))
        failures = []
        for target, folder, lib, cmd, proc in jobs:
            text, _ = proc.communicate()
            if proc.returncode != 0 or not lib.is_file():
                failures.append(f"compiling the FMI {fmi_version}.0 {identifier} FMU for {target} failed "
                                f"(exit {proc.returncode}):\n$ {shlex.join(cmd)}\n{text}".rstrip())
        if failures:
            raise BuildError("\n".join(failures))
        for target, folder, lib, cmd, proc in jobs:
            info, names = binformat.read_binary(lib)
            if info.format == "Mach-O 64":
                names -= binformat.MACHO_LINKER_SYMBOLS
            if names != required:
                raise BuildError(f"the FMI {fmi_version}.0 {identifier} binary for {target} exports "
                                 f"{sorted(names - required)} beyond and lacks {sorted(required - names)} of the "
                                 "FMI functions; it must export exactly them")
            dest = stage / "binaries" / folder / lib.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(lib, dest)
            out.append(dest)
    return out


def compile_binaries(stage: Path, fmi_version: int, c_names: Sequence[str], cc: Sequence[str],
                     platforms: Sequence[str] = DEFAULT_PLATFORMS,
                     identifier: str = md.MODEL_IDENTIFIER) -> list[Path]:
    """The native binary (exports checked by loading it) and the cross binaries of ``platforms``."""
    lib = (_compile(stage, fmi_version, c_names, cc) if identifier == md.MODEL_IDENTIFIER
           else _compile(stage, fmi_version, c_names, cc, identifier=identifier))
    missing = exported_missing(lib, required_functions(fmi_version))
    if missing:
        raise BuildError(f"the FMI {fmi_version}.0 {identifier} binary does not export {missing}; every FMI "
                         "function must be exported (declare it through the FMI headers' FMI2_Export / FMI3_Export)")
    return [lib] + _compile_cross(stage, fmi_version, c_names, platforms, identifier)


def exported_missing(library: Path, names: Sequence[str]) -> list[str]:
    """Names in ``names`` that the shared library ``library`` does not export."""
    import fmpy

    try:
        lib = ctypes.CDLL(str(library))
    except OSError as exc:
        raise BuildError(f"the compiled library {library} does not load: {exc}") from None
    try:
        return [n for n in names if not hasattr(lib, n)]
    finally:
        fmpy.freeLibrary(lib._handle)


def fmu_token(fmi_version: int | str, content: str | None = None, src: Path | None = None) -> str:
    """The ``guid`` / ``instantiationToken`` a build of ``fmi_version`` gets.

    ``content`` defaults to :func:`content_digest` of ``src`` (default: the sources in use).
    """
    v = fmi_major(fmi_version)
    src = Path(src) if src is not None else fmu_src_dir()
    content = content if content is not None else content_digest(src)
    c_files, _ = source_files(v, src)
    return md.fmu_token(v, content, [p.name for p in c_files] if v == 2 else ())


def _is_package_data(src: Path) -> bool:
    """``True`` if ``src`` lies in the installed package data (not to be written to)."""
    data = package_data_dir()
    if data is None:
        return False
    try:
        Path(src).resolve().relative_to(data.resolve())
    except ValueError:
        return False
    return True


def _stage(stage: Path, v: int, token: str, src: Path, cc: Sequence[str],
           platforms: Sequence[str] = DEFAULT_PLATFORMS) -> None:
    c_files, headers = source_files(v, src)
    sources = stage / "sources"
    sources.mkdir(parents=True)
    for p in c_files + headers:
        shutil.copyfile(p, sources / p.name)
    # vr.h always comes from the variable table (the same text ensure_vr_header keeps
    # in a checkout; in an installed wheel the shipped file is not rewritten).
    (sources / codegen.HEADER_RELPATH.name).write_text(codegen.vr_header())
    c_names = [p.name for p in c_files]
    if v == 2:
        xml = md.fmi2_model_description(token, c_names)
    else:
        xml = md.fmi3_model_description(token)
        (sources / "buildDescription.xml").write_text(md.build_description(c_names))
    (stage / "modelDescription.xml").write_text(xml)
    compile_binaries(stage, v, c_names, cc, platforms)


def _zip(stage: Path, target: Path) -> None:
    files = sorted(p for p in stage.rglob("*") if p.is_file())
    tmp = target.with_name(target.name + f".tmp{os.getpid()}")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in files:
            info = zipfile.ZipInfo(p.relative_to(stage).as_posix(), date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if p.suffix in (".so", ".dylib", ".dll") else 0o644) << 16
            zf.writestr(info, p.read_bytes())
    os.replace(tmp, target)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Exclusive lock on ``path`` (concurrent builders wait instead of racing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX
        yield
        return
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def stamp_path(fmu: Path) -> Path:
    """Where the build digest of ``fmu`` is stored."""
    return fmu.with_name(fmu.name + ".stamp")


def read_stamp(fmu: Path) -> dict | None:
    """The stamp of ``fmu`` (digest, token, sources, compiler), or ``None`` if absent or unreadable."""
    try:
        return json.loads(stamp_path(fmu).read_text())
    except (OSError, ValueError):
        return None


def is_up_to_date(fmi_version: int | str, out_dir: str | Path | None = None,
                  platforms: str | Sequence[str] | None = None) -> bool:
    """``True`` if the FMU in ``out_dir`` exists and matches the current sources.

    ``platforms``: the platform set it must have been built for; ``None``: any set the
    stamp records (so a cross build is not called stale by a caller that needs only the
    native binary), see :func:`reusable`.
    """
    v = fmi_major(fmi_version)
    out = Path(out_dir) if out_dir is not None else default_build_dir()
    fmu = out / fmu_filename(v)
    content = content_digest()
    return reusable(fmu, read_stamp(fmu), v, content, compiler(), fmu_token(v, content), platforms)[0]


def reusable(fmu: Path, stamp: dict | None, fmi_version: int, content: str, cc: Sequence[str], token: str,
             platforms: str | Sequence[str] | None) -> tuple[bool, tuple[str, ...], str]:
    """``(up to date, platform set to build, its digest)`` of ``fmu`` against its stamp.

    With ``platforms=None`` an FMU whose stamp records another platform set (a cross
    build) and is otherwise up to date is reused; if it is stale, the default set is built.
    """
    if platforms is None:
        recorded = tuple(stamp.get("platforms") or ()) if isinstance(stamp, dict) else ()
        if recorded and recorded != DEFAULT_PLATFORMS and set(recorded) <= set(PLATFORM_NAMES):
            try:
                digest = build_digest(fmi_version, content, cc, recorded)
            except BuildError:  # ziglang gone: rebuild natively
                digest = ""
            if digest and _stamp_matches(fmu, stamp, digest, token):
                return True, recorded, digest
    wanted = parse_platforms(platforms)
    digest = build_digest(fmi_version, content, cc, wanted)
    return _stamp_matches(fmu, stamp, digest, token), wanted, digest


def _stamp_matches(fmu: Path, stamp: dict | None, digest: str, token: str) -> bool:
    """``True`` if ``fmu`` exists and its stamp has this build digest and token.

    The token is checked too, so an FMU written by an older token scheme (whose
    digest may coincide) is rebuilt, and so are the FMU's own size and digest, so a
    truncated, damaged or replaced FMU file is rebuilt (the inputs alone would call it
    up to date).
    """
    return (fmu.is_file() and stamp is not None and stamp.get("digest") == digest
            and stamp.get("token") == token and _fmu_intact(fmu, stamp))


def fmu_file_digest(fmu: Path) -> str:
    """SHA-256 of the FMU file itself (the stamp records it: a truncated or replaced FMU is rebuilt)."""
    h = hashlib.sha256()
    with open(fmu, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fmu_intact(fmu: Path, stamp: dict) -> bool:
    """``True`` if ``fmu`` has the size and digest its stamp recorded when it was written."""
    try:
        return (fmu.stat().st_size == stamp.get("fmu_size")
                and fmu_file_digest(fmu) == stamp.get("fmu_sha256"))
    except OSError:
        return False


def build_fmu(fmi_version: int | str = 2, out_dir: str | Path | None = None, *, force: bool = False,
              platforms: str | Sequence[str] | None = None) -> Path:
    """Build the SoftArm FMU, or reuse it if it is up to date.

    Parameters
    ----------
    fmi_version : int or str
        2 or 3 (``"2.0"``, ``"3.0"`` accepted).
    out_dir : str or Path, optional
        Output folder; created if needed.  Default: ``$SOFTARM_BUILD_DIR``, else
        ``build/fmu`` of the checkout, else (installed wheel) the user cache folder
        ``$XDG_CACHE_HOME/softarm-fmu/fmu`` (``~/.cache/softarm-fmu/fmu``).
    force : bool
        Rebuild even if the stamp says the FMU is up to date.
    platforms : str or sequence of str, optional
        Binaries to include: ``"linux64,win64,darwin64"`` (or ``"all"``, or a sequence; the
        native ``linux64`` is always built; cross platforms need ``ziglang``).  ``None``:
        reuse an up-to-date FMU of any platform set, else build ``linux64`` only.

    Returns
    -------
    pathlib.Path
        Absolute path of ``SoftArm-fmi2.fmu`` / ``SoftArm-fmi3.fmu``.

    Raises
    ------
    BuildError
        If no compiler is found, the sources are incomplete, compilation fails
        (the message holds the compiler's output), the binary lacks FMI functions, or a
        cross platform is asked for without ``ziglang``.
    """
    v = fmi_major(fmi_version)
    if platforms is not None:
        platforms = parse_platforms(platforms)
    out = (Path(out_dir) if out_dir is not None else default_build_dir()).resolve()
    check_out_dir(out, option="output folder")  # a file, under a file, not writable: OutputError
    out.mkdir(parents=True, exist_ok=True)
    src = fmu_src_dir()
    fmu = out / fmu_filename(v)
    with _locked(out / f".{fmu.name}.lock"):
        if not _is_package_data(src):
            ensure_vr_header(src)
        cc = compiler()
        content = content_digest(src)
        stamp = read_stamp(fmu)
        token = fmu_token(v, content, src)
        fresh, wanted, digest = reusable(fmu, stamp, v, content, cc, token, platforms)
        if not force and fresh:
            return fmu
        with tempfile.TemporaryDirectory(prefix="softarm-fmu-", dir=out) as tmp:
            stage = Path(tmp) / "fmu"
            _stage(stage, v, token, src, cc, wanted)
            binaries = sorted(p.relative_to(stage).as_posix() for p in (stage / "binaries").rglob("*") if p.is_file())
            _zip(stage, fmu)
        c_files, headers = source_files(v, src)
        info = {"digest": digest, "content_digest": content, "token": token, "fmi_version": v,
                "platform": platform_dir(v), "platforms": list(wanted), "binaries": binaries,
                "compiler": shlex.join(cc),
                "sources": [p.name for p in c_files + headers],
                "fmu_size": fmu.stat().st_size, "fmu_sha256": fmu_file_digest(fmu)}
        stamp_path(fmu).write_text(json.dumps(info, indent=1) + "\n")
        return fmu


def cli_build(args: argparse.Namespace) -> int:
    """``softarm build``: build the requested FMU(s) and print one path per line.

    ``args.model``: ``"SoftArm"`` (the plant; the default when the namespace has no
    ``model``), ``"SoftArmNav"`` (the controller FMU, :mod:`.nav_build`),
    ``"SoftArmSupply"`` (the pneumatic supply, :mod:`.supply_build`) or ``"all"`` (the
    command line's default: the plant in every requested FMI version, then the controller,
    then the supply).  ``args.platforms``: ``"linux64,win64,darwin64"``; ``None`` (no ``--platforms``): an
    up-to-date FMU is kept whatever its platform set, a stale one is rebuilt for linux64 only.
    """
    from .nav_build import build_nav_fmu
    from .supply_build import build_supply_fmu

    which = getattr(args, "fmi", "all") or "all"
    versions = (2, 3) if which == "all" else (fmi_major(which),)
    model = getattr(args, "model", None) or md.MODEL_IDENTIFIER
    builders = {"SoftArm": [build_fmu], "SoftArmNav": [build_nav_fmu], "SoftArmSupply": [build_supply_fmu],
                "all": [build_fmu, build_nav_fmu, build_supply_fmu]}
    if model not in builders:
        raise BuildError(f"unknown model {model!r}; expected one of {list(builders)}")
    asked = getattr(args, "platforms", None)
    platforms = parse_platforms(asked) if asked is not None else None  # None: keep an up-to-date cross build
    if platforms and (cross_targets(2, platforms) or cross_targets(3, platforms)):
        zig_command()  # no ziglang: one line before anything is built
    for b in builders[model]:  # model by model (the plant first), each in every requested FMI version
        for v in versions:
            print(b(v, getattr(args, "out", None), force=bool(getattr(args, "force", False)),
                    platforms=platforms))
    return 0

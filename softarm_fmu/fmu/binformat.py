"""Read the header and the export table of a shared library of any of the FMU's platforms.

The cross-compiled binaries (:mod:`softarm_fmu.fmu.build`, ``--platforms win64,darwin64``)
cannot be loaded on the build machine, so what they are and what they export is read from
the files themselves:

* PE32+ (Windows DLL): COFF header (machine, DLL flag), optional header magic, the export
  directory's name table;
* Mach-O 64 (macOS dylib): header (CPU type, ``MH_DYLIB``), the load commands, the export
  trie (``LC_DYLD_INFO(_ONLY)`` / ``LC_DYLD_EXPORTS_TRIE``: what dyld binds), the symbol
  table (``LC_SYMTAB``: external defined symbols), ``LC_CODE_SIGNATURE`` (arm64 macOS
  loads only signed code; an ad-hoc signature is enough);
* ELF 64 (Linux): only the header (class, machine, ``ET_DYN``).

Names are returned as a C program declares them (the Mach-O leading underscore removed).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError

_PE_MACHINES = {0x8664: "x86_64", 0xAA64: "aarch64", 0x14C: "i686"}
_MACHO_CPUS = {0x01000007: "x86_64", 0x0100000C: "aarch64"}
_ELF_MACHINES = {62: "x86_64", 183: "aarch64"}

_LC_SYMTAB = 0x2
_LC_CODE_SIGNATURE = 0x1D
_LC_BUILD_VERSION = 0x32
_LC_DYLD_INFO = 0x22
_LC_DYLD_INFO_ONLY = 0x80000022
_LC_DYLD_EXPORTS_TRIE = 0x80000033
_MH_DYLIB = 6

#: Symbols the Mach-O linker itself defines in every dylib (C names): the image header and
#: the DSO handle; they are exported beside the FMI functions whatever the sources say.
MACHO_LINKER_SYMBOLS = frozenset({"_mh_dylib_header", "__dso_handle"})


@dataclass(frozen=True)
class BinaryInfo:
    """What a library file is.

    Attributes
    ----------
    format : str
        ``"PE32+"``, ``"Mach-O 64"`` or ``"ELF 64"``.
    arch : str
        ``"x86_64"`` or ``"aarch64"`` (FMI 3.0 platform-tuple names).
    shared_library : bool
        A DLL (PE ``IMAGE_FILE_DLL``), ``MH_DYLIB`` or ELF ``ET_DYN``.
    signed : bool
        Mach-O only: has ``LC_CODE_SIGNATURE``.
    min_os : str
        Mach-O only: the minimum macOS of ``LC_BUILD_VERSION`` (``"11.0"``), else ``""``.
    """

    format: str
    arch: str
    shared_library: bool
    signed: bool = False
    min_os: str = ""


def _bad(path: Path | str, why: str) -> BuildError:
    return BuildError(f"{path}: not a readable shared library ({why})")


# --------------------------------------------------------------------------- PE
def _pe(data: bytes, path: Path | str) -> tuple[BinaryInfo, set[str]]:
    (pe_off,) = struct.unpack_from("<I", data, 0x3C)
    if data[pe_off:pe_off + 4] != b"PE\0\0":
        raise _bad(path, "no PE signature")
    machine, nsec, _, _, _, opt_size, chars = struct.unpack_from("<HHIIIHH", data, pe_off + 4)
    opt = pe_off + 24
    (magic,) = struct.unpack_from("<H", data, opt)
    if magic != 0x20B:
        raise _bad(path, f"optional header magic {magic:#x}, not PE32+")
    exp_rva, _exp_size = struct.unpack_from("<II", data, opt + 112)  # data directory 0: exports
    sections = []
    for k in range(nsec):
        s = opt + opt_size + 40 * k
        vsize, va, rawsize, rawptr = struct.unpack_from("<IIII", data, s + 8)
        sections.append((va, max(vsize, rawsize), rawptr))

    def off(rva: int) -> int:
        for va, size, raw in sections:
            if va <= rva < va + size:
                return rva - va + raw
        raise _bad(path, f"RVA {rva:#x} in no section")

    def cstr(o: int) -> str:
        return data[o:data.index(b"\0", o)].decode("ascii")

    names: set[str] = set()
    if exp_rva:
        e = off(exp_rva)
        n_names, names_rva = struct.unpack_from("<I", data, e + 24)[0], struct.unpack_from("<I", data, e + 32)[0]
        for k in range(n_names):
            (rva,) = struct.unpack_from("<I", data, off(names_rva) + 4 * k)
            names.add(cstr(off(rva)))
    info = BinaryInfo("PE32+", _PE_MACHINES.get(machine, f"machine {machine:#x}"), bool(chars & 0x2000))
    return info, names


# --------------------------------------------------------------------------- Mach-O
def _uleb(data: bytes, o: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = data[o]
        o += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, o


def _trie(data: bytes, start: int, size: int) -> set[str]:
    """Names of the terminal nodes of a Mach-O export trie."""
    out: set[str] = set()
    stack = [(0, "")]
    seen: set[int] = set()
    while stack:
        node, prefix = stack.pop()
        if node in seen or node >= size:
            continue
        seen.add(node)
        o = start + node
        terminal, o = _uleb(data, o)
        if terminal:
            out.add(prefix)
        o += terminal
        nchildren = data[o]
        o += 1
        for _ in range(nchildren):
            end = data.index(b"\0", o)
            edge = data[o:end].decode("ascii")
            child, o = _uleb(data, end + 1)
            stack.append((child, prefix + edge))
    return out


def _macho_commands(data: bytes) -> list[tuple[int, int]]:
    ncmds = struct.unpack_from("<I", data, 16)[0]
    cmds, o = [], 32
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, o)
        cmds.append((cmd, o))
        o += size
    return cmds


def _strip_underscore(name: str) -> str:
    return name[1:] if name.startswith("_") else name


def _macho(data: bytes, path: Path | str) -> tuple[BinaryInfo, set[str]]:
    _, cpu, _, filetype = struct.unpack_from("<IiiI", data, 0)
    names: set[str] | None = None
    signed, min_os = False, ""
    for cmd, o in _macho_commands(data):
        if cmd in (_LC_DYLD_INFO, _LC_DYLD_INFO_ONLY):
            exp_off, exp_size = struct.unpack_from("<II", data, o + 40)
            if exp_size:
                names = _trie(data, exp_off, exp_size)
        elif cmd == _LC_DYLD_EXPORTS_TRIE:
            exp_off, exp_size = struct.unpack_from("<II", data, o + 8)
            names = _trie(data, exp_off, exp_size)
        elif cmd == _LC_CODE_SIGNATURE:
            signed = True
        elif cmd == _LC_BUILD_VERSION:
            (minos,) = struct.unpack_from("<I", data, o + 12)
            min_os = f"{minos >> 16}.{(minos >> 8) & 0xFF}"
    info = BinaryInfo("Mach-O 64", _MACHO_CPUS.get(cpu & 0xFFFFFFFF, f"cputype {cpu:#x}"),
                      filetype == _MH_DYLIB, signed, min_os)
    return info, {_strip_underscore(n) for n in (names or set())}


def macho_symtab_exports(path: Path | str) -> set[str]:
    """External defined symbols of a Mach-O 64 file's ``LC_SYMTAB`` (leading ``_`` removed).

    A second reading beside the export trie :func:`exported_symbols` uses.
    """
    data = Path(path).read_bytes()
    if data[:4] != b"\xcf\xfa\xed\xfe":
        raise _bad(path, "not a little-endian Mach-O 64 file")
    out: set[str] = set()
    for cmd, o in _macho_commands(data):
        if cmd != _LC_SYMTAB:
            continue
        symoff, nsyms, stroff, _ = struct.unpack_from("<IIII", data, o + 8)
        for k in range(nsyms):
            strx, ntype, _, _, _ = struct.unpack_from("<IBBHQ", data, symoff + 16 * k)
            if ntype & 0xE0:  # stab
                continue
            if ntype & 0x01 and (ntype & 0x0E) == 0x0E:  # N_EXT and N_SECT: defined here, visible
                end = data.index(b"\0", stroff + strx)
                out.add(_strip_underscore(data[stroff + strx:end].decode("ascii")))
    return out


# --------------------------------------------------------------------------- entry points
def read_binary(path: Path | str) -> tuple[BinaryInfo, set[str]]:
    """``(info, exported names)`` of a PE32+ or Mach-O 64 library; ELF: ``(info, empty set)``.

    Raises
    ------
    BuildError
        If the file is none of these or is truncated.
    """
    data = Path(path).read_bytes()
    try:
        if data[:2] == b"MZ":
            return _pe(data, path)
        if data[:4] == b"\xcf\xfa\xed\xfe":
            return _macho(data, path)
        if data[:4] == b"\x7fELF":
            if data[4] != 2:
                raise _bad(path, "32-bit ELF")
            (etype, machine) = struct.unpack_from("<HH", data, 16)
            return BinaryInfo("ELF 64", _ELF_MACHINES.get(machine, f"machine {machine}"), etype == 3), set()
    except (struct.error, IndexError, ValueError, UnicodeDecodeError) as exc:
        raise _bad(path, f"truncated or malformed: {exc}") from None
    raise _bad(path, f"unknown magic {data[:4]!r}")


def binary_info(path: Path | str) -> BinaryInfo:
    """Format, architecture and kind of a library file (:class:`BinaryInfo`)."""
    return read_binary(path)[0]


def exported_symbols(path: Path | str) -> set[str]:
    """Names a PE32+ DLL (export directory) or Mach-O dylib (export trie) exports."""
    info, names = read_binary(path)
    if info.format == "ELF 64":
        raise BuildError(f"{path}: reading ELF exports is not implemented here (load it with ctypes)")
    return names


__all__ = ["MACHO_LINKER_SYMBOLS", "BinaryInfo", "read_binary", "binary_info", "exported_symbols", "macho_symtab_exports"]

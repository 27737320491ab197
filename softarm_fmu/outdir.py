"""Output folders of the commands: checked before any work, replaced as a whole.

Every command that writes results (``softarm run``, ``demo``, ``bench``, ``analyze``)

1. checks ``--out`` before it computes anything (:func:`check_out_dir`): the folder, or
   its nearest existing parent, must be a writable folder, not a file or a path under
   a file; an existing folder may only hold what a ``softarm`` command writes there
   (so ``--out ~`` cannot replace a home folder);
2. writes into a fresh temporary folder beside ``--out`` (:func:`staged_dir`) and, when
   everything is written, puts it in place of ``--out`` in one rename (an atomic
   exchange where the system has one, ``renameat2(RENAME_EXCHANGE)`` on Linux; else
   the old folder is moved aside first) and removes the old folder.

A reader therefore sees the old complete result or the new complete one, never a mix
(no stale picture beside a new ``trajectory.csv``, no half-written file).  If the
command fails or is interrupted while writing, the temporary folder is removed and
``--out`` is left as it was.

This module is at the bottom of the package: it imports only :mod:`softarm_fmu.errors`.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, Collection, Iterator

from .errors import OutputError, ParameterError

__all__ = ["check_out_dir", "staged_dir", "replace_dir", "json_safe", "replace_section", "read_section"]

_TMP_TAG = ".tmp-"
_OLD_TAG = ".old-"


def _flag(option: str) -> str:
    return f"{option} " if option else ""


def check_out_dir(out: str | Path, *, option: str = "--out", allowed: Collection[str] | None = None) -> Path:
    """Check that ``out`` can become a result folder; returns it as an absolute path.

    Creates the missing parents of ``out`` (not ``out`` itself) and checks that the parent
    is a writable folder.  ``allowed`` names what an existing ``out`` may hold (it is
    replaced as a whole); ``None`` accepts anything.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    raw = str(out)
    if not raw or "\0" in raw:
        raise OutputError(f"{_flag(option)}{raw!r}: not a folder name")
    p = Path(os.path.abspath(os.path.expanduser(raw)))
    if p.parent == p:
        raise OutputError(f"{_flag(option)}{raw}: the root folder cannot be a result folder")
    # the nearest existing ancestor must be a folder (not a file: "a path under a file")
    anc = p
    while not anc.exists() and not anc.is_symlink():
        anc = anc.parent
    if anc != p and not anc.is_dir():
        raise OutputError(f"{_flag(option)}{raw}: {anc} is a file, not a folder")
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise OutputError(f"{_flag(option)}{raw}: is a file, not a folder")
        if allowed is not None:
            try:
                names = sorted(os.listdir(p))
            except OSError as exc:
                raise OutputError(f"{_flag(option)}{raw}: cannot read the folder: {exc.strerror}") from None
            foreign = [n for n in names if n not in allowed]
            if foreign:
                shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                raise OutputError(f"{_flag(option)}{raw}: the folder holds files softarm did not write "
                                  f"({shown}); it would be replaced as a whole: choose a new or empty folder")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{_flag(option)}{raw}: cannot create {exc.filename or p.parent}: "
                          f"{exc.strerror or exc}") from None
    for d in ([p] if p.is_dir() else []) + [p.parent]:
        # a real probe: os.access says yes to root on a read-only file system
        try:
            os.rmdir(tempfile.mkdtemp(prefix=f".{p.name}{_TMP_TAG}probe-", dir=d))
        except OSError as exc:
            raise OutputError(f"{_flag(option)}{raw}: the folder {d} is not writable "
                              f"({exc.strerror or exc})") from None
    return p


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (Linux ``renameat2``); ``False`` if not supported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def replace_dir(new: Path, out: Path) -> None:
    """Put the folder ``new`` in place of ``out`` (absent or a folder) and remove the old one."""
    new, out = Path(new), Path(out)
    if out.is_dir() and not out.is_symlink():
        if _exchange(new, out):
            shutil.rmtree(new, ignore_errors=True)  # ``new`` now holds the old folder
            return
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}{_OLD_TAG}", dir=out.parent))
        os.rmdir(old)
        os.rename(out, old)
        try:
            os.rename(new, out)
        except BaseException:
            os.rename(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
        return
    if out.is_symlink() or out.exists():
        os.unlink(out)
    os.rename(new, out)


@contextlib.contextmanager
def staged_dir(out: str | Path) -> Iterator[Path]:
    """A temporary folder beside ``out`` that replaces ``out`` when the block ends normally.

    On an exception (``KeyboardInterrupt`` included) the temporary folder is removed and
    ``out`` is left untouched.
    """
    out = Path(os.path.abspath(out))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{_TMP_TAG}", dir=out.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it 0700
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def json_safe(x: Any) -> Any:
    """``x`` with every non-finite float (NaN, +-inf) replaced by ``None`` (JSON ``null``).

    Walks dicts, lists and tuples; numpy scalars and arrays become Python numbers and lists.
    """
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    tolist = getattr(x, "tolist", None)
    if tolist is not None and type(x).__module__ == "numpy":
        return json_safe(tolist())
    return x


def replace_section(path: str | Path, begin: str, end: str, body: str) -> None:
    """Put ``body`` between the markers ``begin`` and ``end`` of the document ``path`` (a generated
    section of a hand-written document), through a temporary file beside it: an interrupted write
    leaves the old document.  A document that does not exist yet is the section alone.

    Raises
    ------
    ParameterError
        The document exists but lacks the markers (naming it and them); it is left as it was.
    """
    path = Path(path)
    text = path.read_text() if path.is_file() else f"{begin}\n{end}\n"
    if begin not in text or end not in text:
        raise ParameterError(f"{path}: no {begin} ... {end} section to replace")
    a, b = text.index(begin) + len(begin), text.index(end)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text[:a] + "\n" + body.rstrip("\n") + "\n" + text[b:])
    tmp.replace(path)


def read_section(path: str | Path, begin: str, end: str) -> str:
    """The text between the markers of :func:`replace_section`, stripped."""
    text = Path(path).read_text()
    return text[text.index(begin) + len(begin):text.index(end)].strip()

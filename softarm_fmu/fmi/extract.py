"""Extracted FMU folders: each is removed at interpreter exit and on SIGTERM.

FMPy extracts an FMU into a fresh temporary folder; this module keeps the list and
removes them when the process ends, including when it is terminated by SIGTERM
(a bench worker, ``softarm run`` killed by a job scheduler), so no extracted FMU is
left behind in the temporary folder.
"""
from __future__ import annotations

import atexit
import os
import shutil
import signal
import threading
from pathlib import Path
from types import FrameType

from ..errors import FMUError

__all__ = ["extract_fmu", "remove_extracted"]

_EXTRACTED: list[Path] = []
#: Re-entrant: SIGTERM can arrive while this thread is inside :func:`remove_extracted` (a pool
#: worker running its exit handlers when the pool terminates it), and the handler calls it again.
_LOCK = threading.RLock()
_SIGTERM_INSTALLED = [False]


def remove_extracted() -> None:
    """Remove every folder this process extracted (idempotent)."""
    with _LOCK:
        dirs = list(_EXTRACTED)
        _EXTRACTED.clear()
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def _on_sigterm(signum: int, frame: FrameType | None) -> None:  # pragma: no cover - signal path
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM during the clean-up ends the process
    remove_extracted()
    os.kill(os.getpid(), signal.SIGTERM)


def _install_sigterm() -> None:
    """Clean up on SIGTERM too (only from the main thread, only over the default handler)."""
    if _SIGTERM_INSTALLED[0] or threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)
    _SIGTERM_INSTALLED[0] = True


atexit.register(remove_extracted)


def extract_fmu(path: Path) -> Path:
    """Extract the FMU at ``path`` into a new temporary folder (removed when the process ends).

    Raises
    ------
    FMUError
        If the file cannot be extracted (not a zip file, truncated, unreadable).
    """
    from fmpy import extract

    try:
        d = Path(extract(str(path)))
    except Exception as exc:
        raise FMUError(f"cannot extract {str(path)!r}: {exc}") from exc
    with _LOCK:
        _EXTRACTED.append(d)
    _install_sigterm()
    return d

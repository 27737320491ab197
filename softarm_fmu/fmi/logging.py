"""Routing of FMU log messages to the instance that logged them.

FMPy's native logger proxy formats the variadic FMI 2.0 message and keeps a single
Python target; the target here dispatches on the ``componentEnvironment`` (FMI 2.0) or
``instanceEnvironment`` (FMI 3.0) pointer, which each instance sets to its own key, so
several instances in one process keep separate logs.
"""
from __future__ import annotations

import ctypes
import itertools
import threading
from collections import deque
from typing import Any

from .names import status_name

__all__ = ["LogSink", "register", "unregister", "fmi2_callbacks", "fmi3_logger"]

_MAX_MESSAGES = 200


class LogSink:
    """The most recent log messages of one instance (at most 200)."""

    def __init__(self) -> None:
        self.messages: deque[tuple[int, str, str]] = deque(maxlen=_MAX_MESSAGES)

    def text(self, last: int = 20) -> str:
        """The last ``last`` messages, one per line."""
        items = list(self.messages)[-last:]
        return "\n".join(f"  [{status_name(s)}] {c}: {m}" for s, c, m in items)


_SINKS: dict[int, LogSink] = {}
_KEYS = itertools.count(1)
_LOCK = threading.Lock()
_CALLBACKS: dict[str, Any] = {}


def register(sink: LogSink) -> int:
    """A new environment key whose messages go to ``sink``."""
    with _LOCK:
        key = next(_KEYS)
        _SINKS[key] = sink
    return key


def unregister(key: int) -> None:
    """Stop routing ``key`` (messages then print as FMPy would)."""
    with _LOCK:
        _SINKS.pop(key, None)


def _dispatch(env: int | None, status: int, category: bytes | None, message: bytes | None) -> None:
    sink = _SINKS.get(int(env or 0))
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    if sink is None:  # not one of ours (or already gone): keep fmpy's behaviour
        print(f"[{status_name(status)}] {text}")
        return
    sink.messages.append((int(status), cat, text))


def _fmi2_logger_py(env, instance_name, status, category, message):  # noqa: ANN001
    _dispatch(env, status, category, message)


def _fmi3_logger_py(env, status, category, message):  # noqa: ANN001
    _dispatch(env, status, category, message)


def fmi2_callbacks(env: int) -> Any:
    """An ``fmi2CallbackFunctions`` routing the FMU's log to the sink of ``env``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if "fmi2" not in _CALLBACKS:
        _CALLBACKS["fmi2"] = (
            fmi2CallbackLoggerTYPE(_fmi2_logger_py),
            fmi2CallbackAllocateMemoryTYPE(calloc),
            fmi2CallbackFreeMemoryTYPE(free),
        )
    logger, alloc, dealloc = _CALLBACKS["fmi2"]
    cb = fmi2CallbackFunctions()
    cb.logger = logger
    cb.allocateMemory = alloc
    cb.freeMemory = dealloc
    cb.componentEnvironment = env
    addLoggerProxy(ctypes.byref(cb))
    return cb


def fmi3_logger() -> Any:
    """The ``fmi3LogMessageCallback`` (one per process; instances differ by environment)."""
    from fmpy.fmi3 import fmi3LogMessageCallback

    if "fmi3" not in _CALLBACKS:
        _CALLBACKS["fmi3"] = fmi3LogMessageCallback(_fmi3_logger_py)
    return _CALLBACKS["fmi3"]

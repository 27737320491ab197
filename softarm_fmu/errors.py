"""Typed exceptions of softarm-fmu: one class per kind of error.

Each subclasses :class:`SoftArmError` and the builtin a caller would catch for that
kind (``except KeyError`` still catches an unknown variable, ``except ValueError`` a
bad parameter), so the messages name the offending value and what was expected.

This module is the bottom of the package: every layer may import it, it imports nothing.
"""
from __future__ import annotations

from typing import Any

__all__ = [
    "SoftArmError",
    "BuildError",
    "VariableError",
    "ScenarioError",
    "ParameterError",
    "OutputError",
    "FMUError",
    "ValidationError",
    "RunIncomplete",
    "RunInterrupted",
    "WorkerDied",
]


class SoftArmError(Exception):
    """Base class of all softarm-fmu errors."""


class BuildError(SoftArmError, RuntimeError):
    """The FMU could not be compiled or packaged."""


class VariableError(SoftArmError, KeyError):
    """An FMU or the variable declaration has no variable of that name (or shape, or type)."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class ScenarioError(SoftArmError, ValueError):
    """A scenario file is malformed; the message names the file, key and value."""


class ParameterError(SoftArmError, ValueError):
    """A controller or plant parameter is unknown or has a bad value."""


class OutputError(SoftArmError, OSError):
    """An output folder (``--out``) cannot be used: a file, under a file, not writable, foreign files."""

    def __str__(self) -> str:  # OSError would format (errno, strerror) pairs
        return str(self.args[0]) if self.args else ""


class ValidationError(SoftArmError, ValueError):
    """A validation tool rejected an FMU or could not check it."""


class FMUError(SoftArmError, RuntimeError):
    """An FMU call failed, or an FMU file cannot be used.

    Attributes
    ----------
    function : str or None
        The FMI function that failed (``"fmi2DoStep(t=0.1, h=0.02)"``), if any.
    status : str or None
        Its status (``"Error"``, ``"Fatal"``, ...), if it returned one.
    log : str
        The FMU's most recent log messages, one per line (may be empty).
    """

    def __init__(self, message: str, *, function: str | None = None, status: str | None = None,
                 log: str = "") -> None:
        super().__init__(message)
        self.function = function
        self.status = status
        self.log = log


class RunIncomplete(SoftArmError, RuntimeError):
    """A run ended before its end time; :attr:`partial` holds what was recorded.

    The original error is the ``__cause__`` (``raise RunIncomplete(...) from exc``).

    Attributes
    ----------
    partial : object
        The partial result: a :class:`softarm_fmu.sim.cosim.CosimResult` from the master,
        a :class:`softarm_fmu.sim.run.RunOutcome` from the scenario runner.
    """

    def __init__(self, message: str, partial: Any) -> None:
        super().__init__(message)
        self.partial = partial


class RunInterrupted(RunIncomplete):
    """The run was interrupted (Ctrl-C / SIGINT); :attr:`partial` holds what was recorded."""


class WorkerDied(SoftArmError, RuntimeError):
    """A worker process of a study ended while it ran a run (killed, out of memory, a crash in an
    FMU): the row of that run, when it died there again on its retry."""

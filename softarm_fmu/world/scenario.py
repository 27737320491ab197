"""Navigation scenarios: TOML files under ``models/scenarios/``.

Schema (all lengths in m, times in s)::

    name = "fig5"                 # string
    duration = 40.0               # > 0
    description = "..."           # optional string

    [start]                       # optional; default: variables.Q_START_DEFAULT
    q = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]   # base x, y, f1, f2, f3, p

    [[goals]]                     # one or more, reached in order
    position = [x, y, z]
    tolerance = 0.002             # optional, > 0

    [[obstacles]]                 # zero or more
    type = "sphere"               # center = [x,y,z], radius > 0
    type = "rectangle"            # center, u = [..], v = [..] (unit, perpendicular),
                                  # size = [along u, along v] > 0
    type = "box"                  # center, size = [x, y, z] > 0 (axis-aligned)

``name`` must be a plain file-name component (it names the output folder: no ``/``,
no ``..``).  Goal positions and obstacle centres lie within ``+-WORKSPACE_M`` (100 m)
of the origin, sizes and radii are at most ``2 * WORKSPACE_M``.  The file must be
UTF-8.  Unknown keys are errors (they are usually typos), and so is a goal inside a
solid obstacle.  Every error is a :class:`~softarm_fmu.errors.ScenarioError`
whose message names the file, the key (e.g. ``obstacles[2].radius``) and the
offending value.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, ScenarioError
from .obstacles import Box, Obstacle, Rectangle, Sphere
from ..resources import scenarios_dir
from ..variables import Q_START_DEFAULT

#: Names of the scenarios shipped in ``models/scenarios``.
BUILTIN = ("fig5", "fig6", "fig7")

#: Default goal tolerance [m].
DEFAULT_TOLERANCE = 0.002

#: Workspace bound [m]: every coordinate of a goal or obstacle centre lies within
#: +-WORKSPACE_M of the origin, and every obstacle size / radius is at most 2 * WORKSPACE_M
#: (the arm is ~0.1 m long on a base that moves at most 1 m; 1e300 m made the metrics infinite).
WORKSPACE_M = 100.0

#: Longest scenario name (it becomes a folder name).
NAME_MAX = 100
_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,%d}" % (NAME_MAX - 1))


@dataclass
class Goal:
    """A goal position and the distance within which it counts as reached."""

    position: NDArray[np.float64]
    tolerance: float = DEFAULT_TOLERANCE

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float)
        if self.position.shape != (3,) or not np.all(np.isfinite(self.position)):
            raise ParameterError(f"goal position must be 3 finite numbers, got {self.position!r}")
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ParameterError(f"goal tolerance must be a positive number, got {self.tolerance!r}")
        self.tolerance = float(self.tolerance)


@dataclass
class Scenario:
    """A navigation task: start configuration, goals in order, obstacles."""

    name: str
    duration: float
    q_start: NDArray[np.float64]
    goals: list[Goal]
    obstacles: list[Obstacle] = field(default_factory=list)
    source: Path | None = None
    description: str = ""


class _Ctx:
    """Error formatting for one file."""

    def __init__(self, path: Path | str) -> None:
        self.path = path

    def err(self, key: str, value: Any, expected: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {key} = {value!r}: expected {expected}")

    def number(self, tbl: dict[str, Any], key: str, where: str, *, positive: bool = False,
               default: float | None = None, bound: float | None = None) -> float:
        full = f"{where}{key}"
        if key not in tbl:
            if default is not None:
                return default
            raise ScenarioError(f"{self.path}: missing key {full!r}")
        v = tbl[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(full, v, "a finite number")
        if positive and not v > 0:
            raise self.err(full, v, "a number > 0")
        if bound is not None and abs(v) > bound:
            raise self.err(full, v, f"a number within +-{bound:g} m (the workspace bound)")
        return float(v)

    def vector(self, tbl: dict[str, Any], key: str, where: str, n: int, *,
               positive: bool = False, bound: float | None = None) -> NDArray[np.float64]:
        full = f"{where}{key}"
        if key not in tbl:
            raise ScenarioError(f"{self.path}: missing key {full!r}")
        v = tbl[key]
        ok = isinstance(v, list) and len(v) == n and all(
            not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in v)
        if not ok:
            raise self.err(full, v, f"a list of {n} finite numbers")
        if positive and any(x <= 0 for x in v):
            raise self.err(full, v, f"a list of {n} numbers > 0")
        if bound is not None and any(abs(x) > bound for x in v):
            raise self.err(full, v, f"a list of {n} numbers within +-{bound:g} m (the workspace bound)")
        return np.array(v, dtype=float)

    def keys(self, tbl: dict[str, Any], allowed: set[str], where: str) -> None:
        for k in tbl:
            if k not in allowed:
                raise self.err(f"{where}{k}", tbl[k], f"no such key; allowed: {', '.join(sorted(allowed))}")


def _obstacle(ctx: _Ctx, tbl: Any, i: int) -> Obstacle:
    where = f"obstacles[{i}]."
    if not isinstance(tbl, dict):
        raise ctx.err(f"obstacles[{i}]", tbl, "a table")
    kind = tbl.get("type")
    if kind == "sphere":
        ctx.keys(tbl, {"type", "center", "radius"}, where)
        return Sphere(ctx.vector(tbl, "center", where, 3, bound=WORKSPACE_M),
                      ctx.number(tbl, "radius", where, positive=True, bound=2 * WORKSPACE_M))
    if kind == "box":
        ctx.keys(tbl, {"type", "center", "size"}, where)
        return Box(ctx.vector(tbl, "center", where, 3, bound=WORKSPACE_M),
                   ctx.vector(tbl, "size", where, 3, positive=True, bound=2 * WORKSPACE_M))
    if kind == "rectangle":
        ctx.keys(tbl, {"type", "center", "u", "v", "size"}, where)
        c = ctx.vector(tbl, "center", where, 3, bound=WORKSPACE_M)
        u = ctx.vector(tbl, "u", where, 3)
        v = ctx.vector(tbl, "v", where, 3)
        for name, a in (("u", u), ("v", v)):
            if abs(np.linalg.norm(a) - 1.0) > 1e-3:
                raise ctx.err(f"{where}{name}", tbl[name], "a unit vector (length 1 within 1e-3)")
        if abs(float(u @ v)) > 1e-3:
            raise ctx.err(f"{where}v", tbl["v"], f"a vector perpendicular to u = {tbl['u']!r}")
        return Rectangle(c, u, v, ctx.vector(tbl, "size", where, 2, positive=True, bound=2 * WORKSPACE_M))
    raise ctx.err(f"{where}type", kind, 'one of "sphere", "rectangle", "box"')


def parse_scenario(data: dict[str, Any], source: Path | str = "<scenario>") -> Scenario:
    """Validate a parsed TOML document and build the :class:`Scenario`.

    Raises
    ------
    ScenarioError
        Naming ``source``, the key and the value of the first problem found.
    """
    ctx = _Ctx(source)
    ctx.keys(data, {"name", "duration", "description", "start", "goals", "obstacles"}, "")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ctx.err("name", name, "a non-empty string")
    if not _NAME_RE.fullmatch(name) or name in (".", ".."):
        raise ctx.err("name", name, "a plain file-name component (letters, digits, '.', '_', '-', "
                      f"at most {NAME_MAX} characters, not starting with '.' or '-'; it names the output folder)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.err("description", description, "a string")
    duration = ctx.number(data, "duration", "", positive=True)

    start = data.get("start", {})
    if not isinstance(start, dict):
        raise ctx.err("start", start, "a table with key q")
    ctx.keys(start, {"q"}, "start.")
    q_start = ctx.vector(start, "q", "start.", 6) if "q" in start else np.array(Q_START_DEFAULT)

    goals_raw = data.get("goals")
    if not isinstance(goals_raw, list) or not goals_raw:
        raise ctx.err("goals", goals_raw, "one or more [[goals]] tables")
    goals: list[Goal] = []
    for i, g in enumerate(goals_raw):
        where = f"goals[{i}]."
        if not isinstance(g, dict):
            raise ctx.err(f"goals[{i}]", g, "a table")
        ctx.keys(g, {"position", "tolerance"}, where)
        goals.append(Goal(ctx.vector(g, "position", where, 3, bound=WORKSPACE_M),
                          ctx.number(g, "tolerance", where, positive=True, default=DEFAULT_TOLERANCE,
                                     bound=2 * WORKSPACE_M)))

    obs_raw = data.get("obstacles", [])
    if not isinstance(obs_raw, list):
        raise ctx.err("obstacles", obs_raw, "a list of [[obstacles]] tables")
    obstacles = [_obstacle(ctx, o, i) for i, o in enumerate(obs_raw)]

    for i, g in enumerate(goals):
        for j, ob in enumerate(obstacles):
            if float(ob.signed_distance(g.position)) < 0.0:
                raise ctx.err(f"goals[{i}].position", g.position.tolist(),
                              f"a point outside the obstacles (it is inside obstacles[{j}])")
    return Scenario(name=name, duration=duration, q_start=q_start, goals=goals, obstacles=obstacles,
                    source=Path(source) if not str(source).startswith("<") else None,
                    description=description)


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """Path of a built-in scenario name (``fig5``, ...) or of a TOML file.

    Raises
    ------
    ScenarioError
        If the name is not built in and no such file exists.
    """
    s = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in s and "\\" not in s and not s.endswith(".toml"):
        p = scenarios_dir() / f"{s}.toml"
        if p.is_file():
            return p
        raise ScenarioError(f"{s}: no such built-in scenario (known: {', '.join(BUILTIN)}) "
                            f"and not a path to a .toml file")
    p = Path(name_or_path)
    if not p.is_file():
        raise ScenarioError(f"{p}: scenario file not found")
    return p


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    name_or_path : str or Path
        A built-in name (``fig5``, ``fig6``, ``fig7``: ``models/scenarios/NAME.toml``)
        or the path of a TOML file.

    Raises
    ------
    ScenarioError
        Unknown name, missing file, TOML syntax error or invalid content; the
        message names the file, the key and the value.
    """
    path = resolve_scenario_path(name_or_path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                            f"{exc.start}); TOML files must be UTF-8") from None
    except RecursionError:
        raise ScenarioError(f"{path}: nested too deeply (arrays or tables inside each other "
                            "beyond what a scenario needs)") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    return parse_scenario(data, path)

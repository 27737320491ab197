"""The FMU's variable table for ``README.md``, generated from :mod:`softarm_fmu.variables`.

``README.md`` holds the table between the markers :data:`BEGIN` and
:data:`END`; :func:`replace_table` rewrites that region and
``tests/test_codegen.py`` checks that the committed README matches.
``python -m softarm_fmu.fmu.readme_table`` updates ``README.md`` in place.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import SoftArmError
from ..variables import VARIABLES, VR_TIME, Variable

BEGIN = "<!-- variables:begin -->"
END = "<!-- variables:end -->"


def _shape(v: Variable) -> str:
    return "×".join(str(d) for d in v.shape) if v.shape else "1"


def _units(v: Variable) -> str:
    if v.type == "Boolean":
        return "Boolean"
    common = v.common_unit()
    if common is not None:
        return common
    if len(v.shape) >= 2:  # the same units in every row (last index)
        cols = v.shape[-1]
        row = v.units[:cols]
        if all(v.units[i:i + cols] == row for i in range(0, v.size, cols)):
            return "each row: " + ", ".join(row)
    return ", ".join(v.units)


def _start(v: Variable) -> str:
    if v.start is None:
        return "—"
    if len(set(v.start)) == 1 and v.size > 1:
        return f"{v.start[0]:g} (all)"
    return ", ".join(f"{x:g}" for x in v.start)


def _vrs(v: Variable) -> str:
    return str(v.vr) if v.size == 1 else f"{v.vr}–{v.vr + v.size - 1}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def variables_table() -> str:
    """Markdown table of every FMU variable (one row per variable, declaration order).

    Columns: name, causality, variability, shape, unit, value references
    (FMI 2.0 element ``k`` has ``vr + k``; FMI 3.0 uses the first one for the
    array), start value and meaning.  The first row is FMI 3.0's ``time``.
    """
    rows = [
        "| name | causality | variability | shape | unit | value reference(s) | start | meaning |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
        f"| `time` | independent | continuous | 1 | s | {VR_TIME} (FMI 3.0 only) | — | simulation time |",
    ]
    for v in VARIABLES:
        rows.append("| " + " | ".join(_cell(c) for c in (
            f"`{v.name}`", v.causality, v.variability, _shape(v), _units(v), _vrs(v), _start(v),
            v.description,
        )) + " |")
    return "\n".join(rows) + "\n"


def replace_table(readme: str) -> str:
    """``readme`` with the region between :data:`BEGIN` and :data:`END` replaced by the table.

    Raises
    ------
    SoftArmError
        If the markers are missing, repeated or in the wrong order.
    """
    if readme.count(BEGIN) != 1 or readme.count(END) != 1:
        raise SoftArmError(f"README must contain {BEGIN!r} and {END!r} exactly once each; found "
                           f"{readme.count(BEGIN)} and {readme.count(END)}")
    head, rest = readme.split(BEGIN)
    old, tail = rest.split(END)
    if END in head:
        raise SoftArmError(f"{END!r} comes before {BEGIN!r} in README")
    return head + BEGIN + "\n" + variables_table() + END + tail


def table_in(readme: str) -> str:
    """The text currently between the markers (without them), for comparison with the table."""
    if readme.count(BEGIN) != 1 or readme.count(END) != 1:
        raise SoftArmError(f"README must contain {BEGIN!r} and {END!r} exactly once each")
    return readme.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n") + "\n"


def update_readme(path: str | Path) -> bool:
    """Rewrite the table in the README at ``path``; return ``True`` if the file changed."""
    path = Path(path)
    old = path.read_text()
    new = replace_table(old)
    if new != old:
        path.write_text(new)
        return True
    return False


if __name__ == "__main__":  # pragma: no cover
    from ..resources import project_root

    readme = project_root() / "README.md"
    print(f"{readme}: {'updated' if update_readme(readme) else 'up to date'}")

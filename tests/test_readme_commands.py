"""README.md's command table is the command line: every verb it lists exists, every option it
shows is one that verb accepts (with the values it shows), and every verb is listed."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from softarm_fmu.cli import parser

README = Path(__file__).resolve().parents[1] / "README.md"
ROW = re.compile(r"^\| `softarm ([a-z-]+)([^`]*)` \|")


def _verbs() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _rows() -> list[tuple[str, str]]:
    rows = [(m.group(1), m.group(2)) for m in map(ROW.match, README.read_text().splitlines()) if m]
    assert rows, "README.md has no command table"
    return rows


def test_every_verb_is_in_the_table() -> None:
    assert sorted(_verbs()) == sorted({v for v, _ in _rows()})


@pytest.mark.parametrize("verb, usage", _rows())
def test_options_shown_are_accepted(verb: str, usage: str) -> None:
    p = _verbs()[verb]
    opts = p._option_string_actions
    for flag, values in re.findall(r"(--[a-z][a-z-]*)(?: ([a-z0-9]+(?:\\\|[a-z0-9]+)+))?", usage):
        assert flag in opts, f"README: softarm {verb} {flag}: not an option of {verb} ({sorted(opts)})"
        choices = opts[flag].choices
        if values and choices is not None:
            shown = values.split("\\|")
            assert set(shown) <= set(map(str, choices)), f"README: softarm {verb} {flag} {shown} vs {choices}"

"""docs/python.md runs as it stands: its ``python`` blocks, in order, in one namespace, and
every line they print is the one its ``# -> ...`` comment shows (``...``: anything)."""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "python.md"


def _blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)


def _expected(code: str) -> list[str]:
    return re.findall(r"# -> (.*)$", code, flags=re.M)


def _matches(shown: str, printed: str) -> bool:
    pattern = ".*?".join(re.escape(part) for part in shown.split("..."))
    return re.fullmatch(pattern, printed) is not None


@pytest.mark.parametrize("shown, printed, ok", [
    ("3 4 [0.30..., 0.95...]", "3 4 [0.300641842582402, 0.9544127391902995]", True),
    ("3 4 [0.30..., 0.95...]", "3 4 [0.310641842582402, 0.9544127391902995]", False),
    ("True", "True", True),
    ("True", "True 4", False),
])
def test_the_comparison_of_shown_and_printed_lines(shown: str, printed: str, ok: bool) -> None:
    assert _matches(shown, printed) is ok


def test_the_document_has_its_examples() -> None:
    blocks = _blocks()
    assert len(blocks) == 4 and all(_expected(b) for b in blocks)


@pytest.mark.slow
def test_the_python_examples_run_and_print_what_they_show(fmu_paths, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # anything an example writes goes here
    ns: dict = {"__name__": "docs_python"}
    for i, code in enumerate(_blocks()):
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(buf):
                exec(compile(code, f"{DOC.name} block {i + 1}", "exec"), ns)
        except Exception as exc:  # name the block
            raise AssertionError(f"{DOC.name} block {i + 1} failed: {type(exc).__name__}: {exc}") from exc
        printed = buf.getvalue().splitlines()
        shown = _expected(code)
        assert len(printed) == len(shown), (i + 1, printed, shown)
        for s, p in zip(shown, printed):
            assert _matches(s, p), f"{DOC.name} block {i + 1} shows {s!r} but prints {p!r}"

"""docs/systems.md's engine table is what ``python -m softarm_fmu.studies.systems`` gives today."""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("libcosimpy")
pytest.importorskip("fmu_manipulation_toolbox")

from softarm_fmu.studies.systems import BEGIN, COMMAND, END, engines_table  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "systems.md"


@pytest.mark.slow
def test_the_engine_table_is_not_stale(fmu_paths) -> None:
    text = DOC.read_text()
    assert COMMAND in text
    committed = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip()
    assert committed == engines_table().strip(), f"docs/systems.md is stale; regenerate it with {COMMAND}"

"""docs/supply.md's tables are what ``python -m softarm_fmu.studies.supply`` gives today."""
from __future__ import annotations

from pathlib import Path

import pytest

from softarm_fmu.studies.supply import BEGIN, COMMAND, END, tables

DOC = Path(__file__).resolve().parents[1] / "docs" / "supply.md"


@pytest.mark.slow
def test_the_supply_tables_are_not_stale(fmu_paths) -> None:
    text = DOC.read_text()
    assert COMMAND in text
    committed = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip()
    assert committed == tables().strip(), f"docs/supply.md is stale; regenerate it with {COMMAND}"

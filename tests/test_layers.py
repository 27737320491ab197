"""The package's layers import in one direction only (see README, "Layout").

Every ``import`` / ``from ... import`` of every module of ``softarm_fmu`` is read with
:mod:`ast` (including imports inside functions) and resolved to the sub-package it
names; a layer may import only the layers listed for it here.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

import softarm_fmu

PKG = Path(softarm_fmu.__file__).resolve().parent
BOTTOM = {"errors", "resources", "kernel_build", "variables", "telemetry", "outdir", "__version__"}
#: layer -> the layers it may import (the bottom layer is always allowed)
ALLOWED: dict[str, set[str]] = {
    "bottom": set(),
    "world": set(),
    "controller": {"world"},
    "fmi": set(),
    "fmu": {"fmi"},
    "evaluation": {"world", "controller"},
    "sim": {"world", "controller", "fmu", "fmi", "evaluation"},
    "studies": {"world", "controller", "fmu", "fmi", "evaluation", "sim"},
    "analysis": {"world", "controller", "fmu", "fmi", "evaluation", "sim"},
    "cli": {"world", "controller", "fmu", "fmi", "evaluation", "sim", "studies", "analysis"},
    # softarm_fmu/__init__.py: the façade (build_fmu, imported lazily inside the function)
    "facade": {"world", "controller", "fmu", "fmi", "evaluation", "sim", "studies", "analysis"},
}


def _layer_of_module(parts: list[str]) -> str:
    """Layer of the module ``softarm_fmu.<parts...>``."""
    if parts == ["__init__"]:
        return "facade"
    if not parts or parts[0] in BOTTOM:
        return "bottom"
    if parts[0] == "cli":
        return "cli"
    return parts[0]


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "_data" not in p.parts)


def _imports(path: Path) -> list[tuple[int, list[str]]]:
    """(line, target module parts under softarm_fmu) of every import of the package in ``path``."""
    rel = path.relative_to(PKG).with_suffix("").parts
    pkg_parts = list(rel[:-1]) if rel[-1] != "__init__" else list(rel[:-1])
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - (node.level - 1)] if node.level > 1 else list(pkg_parts)
                target = base + (node.module.split(".") if node.module else [])
                if not node.module:  # from . import a, b
                    for a in node.names:
                        out.append((node.lineno, target + [a.name]))
                    continue
                out.append((node.lineno, target))
            elif node.module and node.module.split(".")[0] == "softarm_fmu":
                out.append((node.lineno, node.module.split(".")[1:]))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "softarm_fmu":
                    out.append((node.lineno, a.name.split(".")[1:]))
    return out


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_imports_go_down_the_layers_only(path: Path) -> None:
    rel = path.relative_to(PKG).with_suffix("").parts
    me = _layer_of_module(list(rel))
    bad = []
    for line, target in _imports(path):
        layer = _layer_of_module(target)
        if layer in ("bottom", me):
            continue
        if layer not in ALLOWED[me]:
            bad.append(f"line {line}: imports softarm_fmu.{'.'.join(target)} (layer {layer!r})")
    assert not bad, f"{path.relative_to(PKG)} (layer {me!r}) may import only {sorted(ALLOWED[me])}: {bad}"


def test_the_layer_table_covers_every_sub_package() -> None:
    subs = {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    tops = {p.stem for p in PKG.glob("*.py")}
    assert tops <= BOTTOM | {"__init__", "cli"}, f"top-level modules outside the bottom layer: {sorted(tops - BOTTOM - {'__init__', 'cli'})}"
    assert subs <= set(ALLOWED), f"sub-packages without a layer rule: {sorted(subs - set(ALLOWED))}"
    assert "control" not in subs  # python-control owns that name


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The import resolution is not vacuous: it finds the controller's import of world."""
    found = [t for _, t in _imports(PKG / "controller" / "core.py")]
    assert ["world", "scenario"] in found and ["variables"] in found


@pytest.mark.parametrize("sub", sorted(ALLOWED.keys() - {"bottom", "cli", "facade"}))
def test_each_sub_package_says_what_it_owns_and_may_import(sub: str) -> None:
    doc = ast.get_docstring(ast.parse((PKG / sub / "__init__.py").read_text())) or ""
    assert "May import" in doc, f"softarm_fmu/{sub}/__init__.py has no 'May import' line"

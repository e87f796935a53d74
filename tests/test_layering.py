"""Structure: dependencies flow sim -> model -> inference -> CLI; packaging lists every package."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _hgm_imports(path: Path) -> set[str]:
    return {n for n in _imports(path) if n == "hgm" or n.startswith("hgm.")}


@pytest.mark.parametrize("path", sorted((ROOT / "sim").rglob("*.py")), ids=lambda p: p.name)
def test_sim_knows_nothing_of_the_model(path):
    """sim/ imports only hgm.errors, hgm.fileio and hgm.sim.*."""
    allowed = ("hgm.errors", "hgm.fileio", "hgm.sim")
    bad = [n for n in _hgm_imports(path) if not n.startswith(allowed)]
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize(
    "path", sorted(p for p in (ROOT / "hgm").glob("*.py")), ids=lambda p: p.name
)
def test_model_does_not_import_inference_or_cli(path):
    """The world model (hgm/*.py outside cli/) imports neither hgm.inference nor hgm.cli."""
    if path.name == "__main__.py":  # `python -m hgm` is the command line itself
        return
    bad = [n for n in _hgm_imports(path) if n.startswith(("hgm.inference", "hgm.cli"))]
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize("path", sorted((ROOT / "inference").rglob("*.py")), ids=lambda p: p.name)
def test_inference_does_not_import_cli(path):
    """inference/ never imports the command line."""
    bad = [n for n in _hgm_imports(path) if n.startswith("hgm.cli")]
    assert not bad, f"{path.name} imports {bad}"


def test_every_package_directory_is_installed():
    """Each directory holding an __init__.py is listed in pyproject's packages."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapping = {v: k for k, v in cfg["package-dir"].items()}
    found = set()
    for init in ROOT.glob("*/**/__init__.py"):
        rel = init.parent.relative_to(ROOT)
        top = rel.parts[0]
        if top not in mapping:
            continue
        found.add(".".join([mapping[top], *rel.parts[1:]]))
    assert found == listed

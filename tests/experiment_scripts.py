"""Loading a script of ``experiments/`` as a module (shared by the tests that call one)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

#: The repository's experiments folder.
EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def load_script(name: str) -> ModuleType:
    """``experiments/<name>.py`` executed as a fresh module named ``name`` (not put in
    ``sys.modules``: each call gives its own copy)."""
    spec = importlib.util.spec_from_file_location(name, EXPERIMENTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod

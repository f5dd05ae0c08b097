"""Load a script of the repository (``agents/scripts/*.py``, ``benchmarks/*.py``) as a module,
for the tests of those scripts (they are not part of the package)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def load(relpath: str, name: str | None = None) -> ModuleType:
    """The module of ``REPO / relpath``, executed once per call under ``name``."""
    path = REPO / relpath
    spec = importlib.util.spec_from_file_location(name or f"repo_script_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod

"""Where the bundle recipe lives, and loading its scripts (``packaging/`` is not a package:
PyInstaller runs those files as scripts)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGING = ROOT / "packaging"


def load_script(name: str):
    """Import ``packaging/<name>.py`` as a module (fresh each call)."""
    path = PACKAGING / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_packaging_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod

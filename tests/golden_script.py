"""``scripts/golden_control.py`` loaded as a module, for the tests that fly its golden sets (it is a script, not
part of the package)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "golden_control.py"
_SPEC = importlib.util.spec_from_file_location("golden_control", SCRIPT)
golden_control = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(golden_control)

"""Whether the benchmarks' charts can be drawn, and a one-line reason when they cannot.

matplotlib comes with the ``bench`` extra. Without it, ``import matplotlib`` may still succeed:
colour-science puts a ``MagicMock`` in ``sys.modules["matplotlib"]`` for its plotting stubs, and a
chart drawn with it fails late and obscurely (after the whole measurement). So scripts check first.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

INSTALL = "make bench (or pip install -e '.[bench]')"


def have_matplotlib() -> bool:
    """True if the real matplotlib is importable (not colour-science's stand-in)."""
    mod = sys.modules.get("matplotlib")
    if mod is not None:
        return isinstance(mod, types.ModuleType) and getattr(mod, "__file__", None) is not None
    return importlib.util.find_spec("matplotlib") is not None


def require_matplotlib(script: str) -> None:
    """Exit at once, with one line naming the script and the fix, when the charts cannot be drawn."""
    if not have_matplotlib():
        raise SystemExit(f"{Path(script).name}: its chart needs matplotlib: {INSTALL}")

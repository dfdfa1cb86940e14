"""What the benchmark scripts share: the best-of timing, and whether their charts can be drawn
(with a one-line reason when they cannot).

matplotlib comes with the ``bench`` extra. Without it, ``import matplotlib`` may still succeed:
colour-science puts a ``MagicMock`` in ``sys.modules["matplotlib"]`` for its plotting stubs, and a
chart drawn with it fails late and obscurely (after the whole measurement). So scripts check first.
"""

from __future__ import annotations

import importlib.util
import sys
import time
import types
from pathlib import Path

import numpy as np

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


def best_of(run, repeat: int) -> float:
    """Best wall time (s) of ``run()`` over ``repeat`` runs, after one untimed run (builds and caches)."""
    run()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best

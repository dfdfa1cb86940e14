"""colour-science, imported on first use and quietly: the one place the package imports it.

Its top level costs seconds at start-up (it imports scipy, and matplotlib when installed) and warns on
stderr when matplotlib is absent (we plot nothing), so only the stages that need it call
``colour_science()``: spectral and CxF inks, CIEDE2000 in preflight and the references, sRGB
display colours of spot hints. The proof path of a job without those does not import it
(tests/test_startup.py)."""

from __future__ import annotations

import warnings
from functools import lru_cache


@lru_cache(maxsize=1)
def colour_science():
    """The ``colour`` package, imported once with its import-time warnings silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Matplotlib related API features are not available"
        import colour
    return colour

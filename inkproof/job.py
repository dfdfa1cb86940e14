"""The ``Job``: what every reader returns and every later stage consumes.

A job is a stack of named separations, each a float32 coverage plane in [0, 1] (1 = solid ink),
in print order, plus the resolution and where it came from. Process inks are named ``Cyan``,
``Magenta``, ``Yellow``, ``Black``; spot inks keep their name from the file.

Planes that are not printed as ink — die lines, crease and perforation lines, dimensions and
annotation (``technical``), white, varnish, foil, emboss and primer (``finishes``) — are not
separations: the readers put them in ``Job.technical`` and ``Job.finishes`` with their class
(``inkproof.separations``), before any ink is resolved.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PROCESS_INKS = ("Cyan", "Magenta", "Yellow", "Black")
MM_PER_INCH = 25.4


@dataclass(frozen=True)
class SpotHint:
    """What the job file itself says a spot ink looks like: a PDF colorant's alternate colour
    (``source="file alternate"``, ISO 32000-1 §8.6.6.4) or Photoshop's DisplayInfo (resource 1077,
    ``source="Photoshop display colour"``).

    ``color_space`` is ``"Lab"``, ``"RGB"``, ``"CMYK"``, ``"Gray"`` or ``"HSB"`` (Photoshop may give
    others, which are kept by name) and ``values`` the solid's components in that space's natural
    units (Lab: L 0–100, a/b −128–127; RGB/CMYK/Gray/HSB: fractions 0–1; Gray 1 = white);
    ``solidity`` the ink's opacity 0–1 (Photoshop), ``tints`` the alternate along the tint
    ((level, values) pairs, levels ascending in [0, 1], the PDF tint transform evaluated by the PDF
    engine; empty for Photoshop). ``description`` says where the colour came from (the PDF's alternate
    space). The ink library and ``--inks`` come first; ``inkproof.inks.InkLibrary.for_job`` turns a
    hint into an ink only for a separation they do not define.
    """

    color_space: str
    values: tuple[float, ...]
    solidity: float | None = None
    source: str = field(default="Photoshop display colour", repr=False)
    tints: tuple[tuple[float, tuple[float, ...]], ...] = field(default=(), repr=False)
    description: str = field(default="", repr=False)


@dataclass(frozen=True)
class Separation:
    """One ink plate: ``coverage`` is H×W float32 in [0, 1], 1 = solid ink."""

    name: str
    coverage: np.ndarray
    hint: SpotHint | None = None

    @property
    def is_process(self) -> bool:
        return self.name in PROCESS_INKS


@dataclass(frozen=True)
class Job:
    """A print job: separations in print order, resolution in dpi (x, y), provenance."""

    separations: tuple[Separation, ...]
    dpi: tuple[float, float]
    source: Path
    icc_profile: bytes | None = None
    icc_description: str | None = None
    notes: tuple[str, ...] = field(default=())
    #: technical planes (``inkproof.separations.TechnicalPlane``, kind ``technical``): not inked
    technical: tuple = field(default=())
    #: finishing planes (kind ``finishing``: white, varnish, foil, emboss, primer): not inked yet (#14)
    finishes: tuple = field(default=())

    def __post_init__(self):
        shapes = {s.coverage.shape for s in self.separations + self.technical + self.finishes}
        if len(shapes) > 1:
            raise ValueError(f"separations differ in size: {sorted(shapes)}")
        for s in self.separations:
            if s.coverage.dtype != np.float32 or s.coverage.ndim != 2:
                raise ValueError(f"separation {s.name!r} must be a 2-D float32 plane")

    @property
    def not_inked(self) -> tuple:
        """``technical`` then ``finishes``: every plane of the file that the proof does not ink."""
        return self.technical + self.finishes

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.separations)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return self.separations[0].coverage.shape if self.separations else (0, 0)

    @property
    def size_mm(self) -> tuple[float, float]:
        """(width, height) in millimetres."""
        h, w = self.shape
        return (w * MM_PER_INCH / self.dpi[0], h * MM_PER_INCH / self.dpi[1])

    def coverage(self, name: str) -> np.ndarray | None:
        """The coverage plane of ink ``name``, or None when the job has no such separation."""
        for s in self.separations:
            if s.name == name:
                return s.coverage
        return None

    def cmyk(self) -> np.ndarray:
        """H×W×4 float32 process coverage (absent process plates are zero)."""
        h, w = self.shape
        out = np.zeros((h, w, 4), np.float32)
        for i, name in enumerate(PROCESS_INKS):
            plane = self.coverage(name)
            if plane is not None:
                out[..., i] = plane
        return out

    @property
    def spots(self) -> tuple[Separation, ...]:
        return tuple(s for s in self.separations if not s.is_process)

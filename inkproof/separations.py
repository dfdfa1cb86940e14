"""Which separations print as ink: technical and finishing planes are taken out of the job.

A packaging or label file carries more than the inks a press prints: the die line a cutter follows,
crease and perforation lines, dimensions, annotation and legend plates, and plates for finishing
steps — opaque white, varnish, foil, emboss/deboss, primer — that are made by other machines or
inks the proof does not model yet (issue #14 renders finishes). Proofed as inks they are wrong (a
magenta die line across the artwork) or an error (an unknown spot). Every plane is classified:

| class       | roles                                                            | in the proof            |
|-------------|------------------------------------------------------------------|-------------------------|
| ``ink``     | process and spot inks                                            | inked                   |
| ``technical``| cutting, creasing, perforating, dimensions, annotation, legend, positions, registration, bleed, structural | not inked; cutting/creasing/perforating drawn as a thin overlay (``--no-marks`` off) |
| ``finishing``| white, varnish, foil, emboss, deboss, braille, primer             | not inked; listed       |

Two sources, each documented in docs/separations.md:

* **Separation names** (``classify_name``): the words of ``NAME_RULES`` below, matched per word of
  the name (case- and accent-insensitive: ``Stanze``, ``Weiß``, ``Prägung`` …). A word matches a
  rule if it equals one of the rule's words or, for German compounds, ends with one of its
  suffixes (``Glanzlack``, ``Deckweiß``; ``Black`` is never varnish). A foil word together with a
  colour word (``Gold Foil``, ``Silver foil``) stays an ink: it names a metallic colour, which the
  ink library proofs as metal.
* **ISO 19593-1 processing steps** (``classify_step``): a PDF optional-content group whose
  dictionary carries ``/GTS_Metadata << /GTS_ProcStepsGroup /Structural /GTS_ProcStepsType
  /Cutting >>`` (ISO 19593-1:2018 "Graphic technology — Use of PDF to associate processing steps and
  content data — Part 1: Processing steps for packaging and labels", Tables 2 and 3; the key names
  and allowed values as the PDF Association's Arlington model lists them,
  ``tsv/latest/GTS_ProcStepsGroup.tsv``). Groups: Structural, Dimensions, Braille, Legend,
  Positions, White, Varnish, Primer, PlateMaking; types (Structural and Positions): Cutting,
  PartialCutting, Creasing, CuttingCreasing, Perforating, Bleed, FoilStamping, ColdFoilStamping,
  Embossing, Debossing, … ``inkproof.io.procsteps`` reads them.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["NAME_RULES", "PlaneClass", "TechnicalPlane", "classify_name", "classify_step", "DRAWN_ROLES",
           "INK", "not_inked_note", "split_job", "split_planes"]

Kind = Literal["ink", "technical", "finishing"]

#: Roles drawn as a line overlay on the proof (``render.draw_marks``): the cutter's and creaser's paths.
DRAWN_ROLES = ("cutting", "creasing", "perforating")


@dataclass(frozen=True)
class PlaneClass:
    """What a plane is: ``kind`` (ink / technical / finishing), its ``role`` (``"cutting"``,
    ``"varnish"``…; None for inks), and ``reason`` — the matched word or the ISO 19593 step."""

    kind: Kind
    role: str | None = None
    reason: str = ""

    @property
    def inked(self) -> bool:
        return self.kind == "ink"

    @property
    def drawn(self) -> bool:
        """True for the roles drawn as an overlay line (cutting, creasing, perforating)."""
        return self.role in DRAWN_ROLES


INK = PlaneClass("ink")


@dataclass(frozen=True)
class TechnicalPlane:
    """A plane that is not printed as ink: its name, where it is, what it is.

    ``coverage``: H×W float32 in [0, 1] (in a ``Job``), or the engine's uint8 samples 0–255 in a
    PDF's ``PdfPageSamples`` (``inkproof.io.pdf``), as the job's own planes are stored. ``source``:
    ``"separation"`` (a plate of that name) or ``"iso19593"`` (an optional-content group's content,
    drawn without the others: ``inkproof.io.procsteps``)."""

    name: str
    coverage: np.ndarray
    cls: PlaneClass
    source: Literal["separation", "iso19593"] = "separation"

    def describe(self) -> dict:
        """The record proofs and reports list (JSON-ready)."""
        return {"name": self.name, "class": self.cls.kind, "role": self.cls.role, "from": self.source,
                "reason": self.cls.reason}


#: role → (kind, whole words, compound suffixes). Words are compared folded (lower case, accents
#: removed, ß → ss). Sources: the names RIPs and DTP tools use (Esko's ``CutContour`` /
#: ``Dieline``, Roland/Mimaki ``CutContour`` / ``PerfCutContour``, German ``Stanze`` / ``Rillung``
#: / ``Lack`` / ``Weiß`` / ``Prägung``, French ``Découpe`` / ``Rainage`` / ``Vernis`` / ``Blanc``).
NAME_RULES: dict[str, tuple[Kind, tuple[str, ...], tuple[str, ...]]] = {
    "cutting": ("technical",
                ("cut", "cuts", "cutting", "cutter", "cutline", "cutlines", "cutcontour", "contourcut", "die",
                 "dies", "dieline", "dielines", "diecut", "diecutting", "stanze", "stanzen", "stanzung",
                 "stanzkontur", "stanzform", "stanzlinie", "decoupe", "troquel", "troquelado", "fustella",
                 "kisscut", "thrucut", "throughcut"),
                ("stanze", "stanzkontur", "stanzlinie", "cutcontour")),
    "creasing": ("technical",
                 ("crease", "creases", "creasing", "rill", "rille", "rillen", "rillung", "rilllinie",
                  "rainage", "hendido", "cordonatura", "fold", "folds", "folding", "falz", "falzlinie"),
                 ("rillung", "rilllinie", "falzlinie")),
    "perforating": ("technical",
                    ("perf", "perfs", "perforation", "perforating", "perfcutcontour", "perfo", "perforierung",
                     "perforiert"),
                    ("perforierung",)),
    "dimensions": ("technical", ("dimension", "dimensions", "bemassung", "masse", "cotes",
                                 "cotation", "measurements"), ("bemassung",)),
    "annotation": ("technical", ("annotation", "annotations", "info", "notes", "comment", "comments",
                                 "technical", "jobinfo"), ()),
    "legend": ("technical", ("legend", "legende", "leyenda"), ()),
    "positions": ("technical", ("positions", "position"), ()),
    "registration": ("technical", ("registration", "passer", "passkreuze", "all"), ()),
    "bleed": ("technical", ("bleed", "anschnitt"), ()),
    "white": ("finishing", ("white", "whites", "weiss", "blanc", "blanco", "bianco", "opaquewhite"),
              ("weiss",)),
    "varnish": ("finishing", ("varnish", "varnishes", "lack", "lacke", "vernis", "barniz", "vernice", "spotuv",
                              "uv", "coating", "overprintvarnish", "opv"),
                ("lack",)),
    "foil": ("finishing", ("foil", "foils", "folie", "hotfoil", "coldfoil", "foilstamping", "heissfolie",
                           "kaltfolie", "praegefolie", "pragefolie", "dorure"), ("folie",)),
    "emboss": ("finishing", ("emboss", "embossing", "embossed", "pragung", "praegung", "pragen", "blindpragung",
                             "gaufrage", "relief"), ("pragung", "praegung")),
    "deboss": ("finishing", ("deboss", "debossing", "debossed"), ()),
    "braille": ("finishing", ("braille", "blindenschrift"), ()),
    "primer": ("finishing", ("primer", "grundierung", "primaire", "imprimacion"), ()),
}

#: Words that never make a finishing plane by suffix (``Black`` ends in "lack").
_NOT_SUFFIX = frozenset({"black", "schwarzlack"})
#: Colour words: with a foil word they name a metallic colour (``Gold Foil``), which is an ink.
_COLOUR_WORDS = frozenset({"gold", "silver", "silber", "copper", "kupfer", "bronze", "argent", "or", "oro",
                           "plata", "argento", "rose", "red", "blue", "green", "metallic", "pantone"})
#: Words that only qualify a finish (``Hot foil``, ``Spot UV``, ``Matt varnish``): allowed with it.
_QUALIFIERS = frozenset({"hot", "cold", "heiss", "kalt", "spot", "matt", "matte", "gloss", "glanz", "satin",
                         "opaque", "deck", "line", "lines", "linie", "layer", "ebene", "plate", "contour",
                         "kontur", "mark", "marks", "stamping", "blind", "full", "partial", "kiss", "thru",
                         "through", "1", "2", "3", "4"})


def _fold(text: str) -> str:
    text = text.replace("ß", "ss").replace("ẞ", "ss")
    text = unicodedata.normalize("NFKD", text)
    return "".join(ch for ch in text if not unicodedata.combining(ch)).lower()


def _words(name: str) -> list[str]:
    """The name's folded words, split at anything but letters and digits (``CutContour`` is one
    word, ``Die_Cut`` two)."""
    return [w for w in re.split(r"[^0-9a-z]+", _fold(name)) if w]


def _match(word: str) -> str | None:
    """The role of one folded word: a whole-word match first (``perfcutcontour``), then a suffix."""
    for role, (_, whole, _) in NAME_RULES.items():
        if word in whole:
            return role
    if word in _NOT_SUFFIX:
        return None
    for role, (_, _, suffixes) in NAME_RULES.items():
        if any(word.endswith(s) and len(word) > len(s) + 1 for s in suffixes):
            return role
    return None


def classify_name(name: str) -> PlaneClass:
    """The class of a separation named ``name`` (see the module docstring and docs/separations.md).

    Process inks and names with no technical or finishing word are inks. A name whose words include
    one of ``NAME_RULES``'s is technical or finishing by its first such word, unless a foil word
    comes with a colour word (``Gold Foil``: an ink, proofed as metal). ``All`` (the PDF's
    registration colorant, ISO 32000-1 §8.6.6.4) is technical.

    >>> classify_name("Die Cut").role, classify_name("Weiß").kind, classify_name("Black").kind
    ('cutting', 'finishing', 'ink')
    >>> classify_name("Gold Foil").kind, classify_name("Hot foil").role
    ('ink', 'foil')
    """
    from inkproof.job import PROCESS_INKS

    if name in PROCESS_INKS:
        return INK
    words = _words(name)
    roles = [(w, _match(w)) for w in words]
    found = [(w, r) for w, r in roles if r is not None]
    if not found:
        return INK
    word, role = found[0]
    if role == "foil" and any(w in _COLOUR_WORDS for w in words):
        return INK
    kind = NAME_RULES[role][0]
    if kind == "finishing" and role in ("white", "varnish"):
        # a colour named after its look ("Warm White Pantone 9224", "Lack rot") is still an ink when the
        # other words are neither qualifiers nor finish words: only plain finish names are finishes
        others = [w for w, r in roles if r is None and w not in _QUALIFIERS]
        if others:
            return INK
    return PlaneClass(kind, role, f"name {name!r}: {word!r}")


#: ISO 19593-1:2018 Table 2 groups → (kind, role) when the type does not say more.
_GROUPS: dict[str, tuple[Kind, str]] = {
    "structural": ("technical", "structural"),
    "dimensions": ("technical", "dimensions"),
    "legend": ("technical", "legend"),
    "positions": ("technical", "positions"),
    "platemaking": ("technical", "platemaking"),
    "braille": ("finishing", "braille"),
    "white": ("finishing", "white"),
    "varnish": ("finishing", "varnish"),
    "primer": ("finishing", "primer"),
    # not groups in the standard but seen as groups in files (steps written with the type as group)
    "foilstamping": ("finishing", "foil"),
    "coldfoilstamping": ("finishing", "foil"),
    "embossing": ("finishing", "emboss"),
    "debossing": ("finishing", "deboss"),
}

#: ISO 19593-1:2018 Table 3 types → (kind, role).
_TYPES: dict[str, tuple[Kind, str]] = {
    "cutting": ("technical", "cutting"),
    "partialcutting": ("technical", "cutting"),
    "reversepartialcutting": ("technical", "cutting"),
    "cuttingcreasing": ("technical", "cutting"),
    "reversecuttingcreasing": ("technical", "cutting"),
    "partialcuttingcreasing": ("technical", "cutting"),
    "reversepartialcuttingcreasing": ("technical", "cutting"),
    "punching": ("technical", "cutting"),
    "creasing": ("technical", "creasing"),
    "reversecreasing": ("technical", "creasing"),
    "folding": ("technical", "creasing"),
    "perforating": ("technical", "perforating"),
    "bleed": ("technical", "bleed"),
    "foilstamping": ("finishing", "foil"),
    "coldfoilstamping": ("finishing", "foil"),
    "embossing": ("finishing", "emboss"),
    "debossing": ("finishing", "deboss"),
}


def classify_step(group: str | None, step_type: str | None) -> PlaneClass:
    """The class of an ISO 19593-1 processing step (``GTS_ProcStepsGroup``, ``GTS_ProcStepsType``:
    PDF names without the slash; either may be None). The type decides when it is one of Table 3's
    that changes the sheet (cutting, creasing, perforating, foil, emboss…), else the group; a step
    with neither is technical (``processing step``)."""
    g = _fold(group or "").replace(" ", "")
    t = _fold(step_type or "").replace(" ", "")
    reason = "ISO 19593-1 step " + "/".join(x for x in (group, step_type) if x)
    if t in _TYPES:
        kind, role = _TYPES[t]
    elif g in _GROUPS:
        kind, role = _GROUPS[g]
    else:
        kind, role = "technical", "processing step"
    return PlaneClass(kind, role, reason)


def split_planes(named: list[tuple[str, np.ndarray]]) -> tuple[list[tuple[str, np.ndarray]], list[TechnicalPlane]]:
    """(inks, technical-and-finishing planes) of ``named`` (name, plane) pairs, order kept."""
    inks, other = [], []
    for name, plane in named:
        cls = classify_name(name)
        if cls.inked:
            inks.append((name, plane))
        else:
            other.append(TechnicalPlane(name, plane, cls))
    return inks, other


def split_job(job, extra: tuple[TechnicalPlane, ...] = ()):
    """``job`` with every separation that is not an ink (``classify_name``) moved to ``Job.technical``
    or ``Job.finishes`` (with ``extra`` planes, e.g. ISO 19593 steps, added), and a note per plane
    saying it is not inked. A job with nothing to move is returned as it is."""
    from dataclasses import replace

    inks, other = split_planes([(s.name, s) for s in job.separations])
    other = [TechnicalPlane(t.name, t.coverage.coverage, t.cls) for t in other] + list(extra)
    if not other:
        return job
    return replace(job, separations=tuple(s for _, s in inks),
                   technical=job.technical + tuple(t for t in other if t.cls.kind == "technical"),
                   finishes=job.finishes + tuple(t for t in other if t.cls.kind == "finishing"),
                   notes=job.notes + tuple(not_inked_note(t.name, t.cls) for t in other))


def not_inked_note(name: str, cls: PlaneClass) -> str:
    """The note a proof shows for a plane ``name`` of class ``cls`` that it does not ink."""
    shown = (" — drawn as an overlay line (--no-marks hides it)" if cls.drawn else
             " — listed, not inked (finishes are rendered by the finish model, issue #14)"
             if cls.kind == "finishing" else "")
    return f"{name!r} is a {cls.kind} plane ({cls.role}; {cls.reason}): not inked{shown}"

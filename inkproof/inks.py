"""The ink library: separation names → ink definitions (``profiles/inks/*.toml`` + ``--inks FILE``).

Each TOML table is one ink, keyed by its separation name::

    [Gold]
    kind = "metallic"            # "process" | "spot" | "metallic"
    aliases = ["PANTONE 871 C"]  # other separation names that mean this ink
    lab_d50 = [49.9, 1.7, 23.8]  # CIELAB D50/2°, solid on the press's paper, 45/0
    opacity = 0.9                # 0 transparent … 1 hides what lies under it
    metal_f0 = [0.96, 0.79, 0.41]  # metallic only: linear Rec. 709 RGB at normal incidence, 0–1
    metal_n = [0.16, 0.42, 1.38]   # metallic, optional with metal_k: complex index n + ik (R, G, B)
    metal_k = [3.60, 2.47, 1.92]   #   whose normal-incidence reflectance must be metal_f0 (± 0.005)
    metal_fraction = 0.55        # metallic only: specular weight, 0–1
    roughness = 0.35             # metallic only: perceptual roughness, 0–1

The colour of the solid comes from exactly one of three keys:

    lab_d50 = [49.9, 1.7, 23.8]                                   # CIELAB D50/2°, as above
    reflectance = { start_nm = 380, step_nm = 10, values = [...] }  # reflectance factors 0–1
    cxf = "pantone.cxf"                 # a CxF3 file, path relative to this TOML file …
    cxf_name = "PANTONE 871 C"          # … the cc:Object Name, or a CxF/X-4 SpotInkName
    cxf_m_condition = "M1"              # only if the object has spectra in several M-conditions

From a spectrum, ``lab_d50`` is computed with colour-science (``sd_to_XYZ``, CIE 1931 2°, D50,
ASTM E308; ``inkproof.color.cxf.reflectance_to_lab_d50``) and the spectrum is kept as
``Ink.reflectance``. A CxF/X-4 file (ISO 17972-4) whose ``SpotInkCharacterisation`` is named by
``cxf_name`` also gives the ink's measured tone scale: tints over the substrate and, where measured,
over black (``Ink.tints``), which the overprint model uses (``inkproof.color.compose``). The same
"over black" data can be given in the TOML for the solid:

    lab_d50_over_black = [40.1, 1.2, 18.0]  # the solid printed over a solid black, CIELAB D50
    black_lab_d50 = [17.0, 0.5, 0.3]        # that black itself

A later file (``--inks``) overrides an ink key by key: ``[Gold]`` with only ``roughness = 0.2`` keeps
everything else of the shipped Gold; a later file that gives any colour key (``lab_d50``,
``reflectance``, ``cxf``) replaces all of the earlier colour keys. Lookup is by exact name, then by
alias, then case- and space-insensitively; an unknown name is an ``InkError`` naming the ink — never
a silent guess.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Literal, Mapping

import numpy as np

from inkproof.color.cxf import (CxfColor, Reflectance, check_reflectance, read_cxf,
                                reflectance_to_lab_d50)
from inkproof.errors import InkError, InkproofError
from inkproof.job import SpotHint
from inkproof.resources import profiles_dir

InkKind = Literal["process", "spot", "metallic", "technical"]
#: Where an ink's definition came from (recorded in proofs, batch.csv and preflight's ink table).
InkSource = Literal["library", "--inks", "file alternate", "Photoshop display colour", "metal model",
                    "technical"]
Lab = tuple[float, float, float]

#: Keys that define an ink's colour; a later file giving one of the first three replaces them all.
_COLOUR_SOURCES = ("lab_d50", "reflectance", "cxf")
_COLOUR_KEYS = (*_COLOUR_SOURCES, "cxf_name", "cxf_m_condition", "lab_d50_over_black", "black_lab_d50")


@dataclass(frozen=True)
class InkTints:
    """A spot ink's measured tone scale (the data a CxF/X-4 file or a Deshpande–Green chart gives).

    ``levels``: tint levels in (0, 1], ascending, the last 1 (the solid). ``lab_on_substrate[i]``:
    CIELAB D50 of ``levels[i]`` printed on the substrate; ``lab_on_black[i]`` (optional): the same
    printed over a solid black. ``substrate_lab``: the measured substrate (``None``: the press
    profile's paper is the substrate); ``black_lab``: the black the over-black tints were printed on
    (required with ``lab_on_black``).
    """

    levels: tuple[float, ...]
    lab_on_substrate: tuple[Lab, ...]
    lab_on_black: tuple[Lab, ...] | None = None
    substrate_lab: Lab | None = None
    black_lab: Lab | None = None


@dataclass(frozen=True)
class Ink:
    """One ink. Colour: ``lab_d50`` (L 0–100) of the solid on the substrate, resolved from the TOML's
    ``lab_d50``, ``reflectance`` or ``cxf`` (``colour_source`` says which); ``reflectance`` keeps the
    spectrum when there was one; ``tints`` the measured tone scale, if any. Gloss (metallic only):
    ``metal_f0`` linear Rec. 709 RGB in [0, 1], optionally the metal's complex index ``metal_n`` +
    i ``metal_k`` per channel (R, G, B at 650 / 550 / 450 nm), ``metal_fraction`` in [0, 1], ``roughness``
    (perceptual) in [0, 1]. ``opacity`` in [0, 1] (used where no over-black measurement exists)."""

    name: str
    kind: InkKind
    lab_d50: tuple[float, float, float]
    opacity: float = 0.0
    metal_f0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    metal_n: tuple[float, float, float] | None = None
    metal_k: tuple[float, float, float] | None = None
    metal_fraction: float = 0.0
    roughness: float = 1.0
    aliases: tuple[str, ...] = ()
    origin: str = ""
    reflectance: Reflectance | None = None
    tints: InkTints | None = None
    colour_source: str = "lab_d50"
    #: where the definition came from (``InkSource``) and what the proof must say about it
    source: str = "library"
    note: str = ""

    @property
    def is_metallic(self) -> bool:
        return self.kind == "metallic" and self.metal_fraction > 0.0


def _fold(name: str) -> str:
    return "".join(name.split()).casefold()


def _number(table: dict, key: str, default, lo: float, hi: float, where: str) -> float:
    value = table.get(key, default)
    if not isinstance(value, (int, float)) or not lo <= float(value) <= hi:
        raise InkError(f"ink {where}: {key!r} must be a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _triple(table: dict, key: str, default, where: str, lo=None, hi=None) -> tuple[float, float, float]:
    value = table.get(key, default)
    if value is None:
        raise InkError(f"ink {where}: {key!r} is required")
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(v, (int, float)) for v in value)):
        raise InkError(f"ink {where}: {key!r} must be a list of three numbers, got {value!r}")
    if lo is not None and not all(lo <= v <= hi for v in value):
        raise InkError(f"ink {where}: {key!r} values must lie in [{lo}, {hi}], got {value!r}")
    return tuple(float(v) for v in value)


#: Keys that describe the metal together (``_merge``).
_METAL_KEYS = ("metal_f0", "metal_n", "metal_k")
#: Largest difference allowed between ``metal_f0`` and the normal-incidence reflectance of
#: ``metal_n`` + i ``metal_k``: the shipped values are rounded to 3 decimals.
F0_FROM_NK_TOLERANCE = 0.005


def _complex_index(table: dict, metal_f0, where: str):
    """(metal_n, metal_k) or (None, None); both or neither, n in [0, 10], k in [0, 20], and their
    normal-incidence reflectance ((n − 1)² + k²) / ((n + 1)² + k²) within F0_FROM_NK_TOLERANCE
    of ``metal_f0`` (one description of the metal, not two)."""
    if ("metal_n" in table) != ("metal_k" in table):
        raise InkError(f"ink {where}: 'metal_n' and 'metal_k' go together")
    if "metal_n" not in table:
        return None, None
    n = _triple(table, "metal_n", None, where, 0.0, 10.0)
    k = _triple(table, "metal_k", None, where, 0.0, 20.0)
    f0 = [((a - 1) ** 2 + b * b) / ((a + 1) ** 2 + b * b) for a, b in zip(n, k)]
    if max(abs(x - y) for x, y in zip(f0, metal_f0)) > F0_FROM_NK_TOLERANCE:
        raise InkError(f"ink {where}: 'metal_n' + i 'metal_k' reflect {[round(x, 3) for x in f0]} at normal "
                       f"incidence, not 'metal_f0' {list(metal_f0)}")
    return n, k


def _lab(value, key: str, where: str) -> Lab:
    lab = _triple({key: value}, key, None, where)
    if not 0.0 <= lab[0] <= 100.0:
        raise InkError(f"ink {where}: L* must lie in [0, 100], got {lab[0]}")
    return lab


def _colour_from_reflectance(table: dict, where: str) -> tuple[Lab, Reflectance]:
    spec = table["reflectance"]
    if not isinstance(spec, dict) or set(spec) != {"start_nm", "step_nm", "values"}:
        raise InkError(f"ink {where}: 'reflectance' must be a table {{ start_nm, step_nm, values }}")
    if not isinstance(spec["values"], list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec["values"]):
        raise InkError(f"ink {where}: 'reflectance' values must be a list of numbers")
    try:
        refl = check_reflectance(spec["start_nm"], spec["step_nm"], spec["values"])
    except ValueError as e:
        raise InkError(f"ink {where}: 'reflectance' {e}") from None
    return _lab(reflectance_to_lab_d50(refl), "lab_d50", where), refl


def _cxf_lab(color: CxfColor, m_condition: str | None) -> tuple[Lab, Reflectance]:
    refl = color.spectrum(m_condition).reflectance
    return reflectance_to_lab_d50(refl), refl


def _colour_from_cxf(table: dict, where: str) -> tuple[Lab, Reflectance, InkTints | None, Path]:
    path, name, cond = table["cxf"], table.get("cxf_name"), table.get("cxf_m_condition")
    if not isinstance(path, str):
        raise InkError(f"ink {where}: 'cxf' must be a file name")
    if not isinstance(name, str) or not name:
        raise InkError(f"ink {where}: 'cxf' needs 'cxf_name' (the CxF object or spot ink to use)")
    if cond is not None and not isinstance(cond, str):
        raise InkError(f"ink {where}: 'cxf_m_condition' must be a string such as \"M1\"")
    path = Path(path)
    try:
        colors = read_cxf(path)
        group = [c for c in colors if c.spot_ink == name]
        if group:
            return (*_x4_characterisation(group, cond, where, path), path)
        hits = [c for c in colors if c.name == name]
        if len(hits) != 1:
            known = ", ".join(sorted({c.name for c in colors})[:8])
            raise InkError(f"ink {where}: {len(hits) or 'no'} CxF objects named {name!r} (the file has: "
                           f"{known}{', …' if len({c.name for c in colors}) > 8 else ''})", path)
        lab, refl = _cxf_lab(hits[0], cond)
    except InkError:
        raise
    except InkproofError as e:  # InputError from the CxF reader: say which ink asked for the file
        raise InkError(f"ink {where}: {e}") from None
    return lab, refl, None, path


def _x4_characterisation(group: list[CxfColor], cond: str | None, where: str,
                         path: Path) -> tuple[Lab, Reflectance, InkTints]:
    """Solid, tints and over-black tints of one CxF/X-4 SpotInkCharacterisation."""
    sets: dict[bool, dict[float, CxfColor]] = {False: {}, True: {}}
    for c in group:
        if c.tint is None:
            raise InkError(f"ink {where}: CxF object {c.name!r} has no tint level", path)
        if c.tint in sets[c.on_black]:
            raise InkError(f"ink {where}: two CxF measurements of tint {c.tint:.0%} over "
                           f"{'black' if c.on_black else 'the substrate'}", path)
        sets[c.on_black][c.tint] = c
    sub, blk = sets[False], sets[True]
    if 1.0 not in sub:
        raise InkError(f"ink {where}: the CxF/X-4 data has no 100% tint on the substrate", path)
    levels = tuple(sorted(t for t in sub if t > 0.0))
    lab_sub = tuple(_lab(_cxf_lab(sub[t], cond)[0], "lab_d50", where) for t in levels)
    substrate = _lab(_cxf_lab(sub[0.0], cond)[0], "lab_d50", where) if 0.0 in sub else None
    lab_blk = black = None
    if blk:
        if 0.0 not in blk or set(blk) - {0.0} != set(levels):
            raise InkError(f"ink {where}: the over-black tints ({', '.join(f'{t:.0%}' for t in sorted(blk))}) "
                           f"must be the substrate's tints plus 0% (the black itself)", path)
        lab_blk = tuple(_lab(_cxf_lab(blk[t], cond)[0], "lab_d50", where) for t in levels)
        black = _lab(_cxf_lab(blk[0.0], cond)[0], "lab_d50", where)
    _, refl = _cxf_lab(sub[1.0], cond)
    return lab_sub[-1], refl, InkTints(levels, lab_sub, lab_blk, substrate, black)


def _ink_from_table(name: str, table: dict, origin: str) -> Ink:
    where = f"{name!r} in {origin}"
    if not isinstance(table, dict):
        raise InkError(f"ink {where}: expected a table")
    kind = table.get("kind", "spot")
    if kind not in ("process", "spot", "metallic"):
        raise InkError(f"ink {where}: kind must be process, spot or metallic, got {kind!r}")
    metallic = kind == "metallic"
    given = [k for k in _COLOUR_SOURCES if k in table]
    if not given:
        raise InkError(f"ink {where}: 'lab_d50' is required (or 'reflectance', or 'cxf' with 'cxf_name')")
    if len(given) > 1:
        raise InkError(f"ink {where}: give one of 'lab_d50', 'reflectance', 'cxf', not {' and '.join(given)}")
    refl, tints, source = None, None, given[0]
    if source == "lab_d50":
        lab = _lab(table["lab_d50"], "lab_d50", where)
    elif source == "reflectance":
        lab, refl = _colour_from_reflectance(table, where)
    else:
        lab, refl, tints, cxf_path = _colour_from_cxf(table, where)
        source = f"cxf:{cxf_path}#{table['cxf_name']}"
    if ("lab_d50_over_black" in table) != ("black_lab_d50" in table):
        raise InkError(f"ink {where}: 'lab_d50_over_black' and 'black_lab_d50' go together")
    if "lab_d50_over_black" in table:
        if tints is not None:
            raise InkError(f"ink {where}: 'lab_d50_over_black' conflicts with the CxF/X-4 tints of 'cxf'")
        tints = InkTints((1.0,), (lab,), (_lab(table["lab_d50_over_black"], "lab_d50_over_black", where),),
                         None, _lab(table["black_lab_d50"], "black_lab_d50", where))
    metal_f0 = _triple(table, "metal_f0", None if metallic else (0.0, 0.0, 0.0), where, 0.0, 1.0)
    metal_n, metal_k = _complex_index(table, metal_f0, where) if metallic else (None, None)
    aliases = table.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
        raise InkError(f"ink {where}: aliases must be a list of strings")
    return Ink(
        name=name,
        kind=kind,
        lab_d50=tuple(float(v) for v in lab),
        opacity=_number(table, "opacity", 0.0, 0.0, 1.0, where),
        metal_f0=metal_f0,
        metal_n=metal_n,
        metal_k=metal_k,
        metal_fraction=_number(table, "metal_fraction", 0.0, 0.0, 1.0, where) if metallic else 0.0,
        roughness=_number(table, "roughness", 1.0, 0.0, 1.0, where),
        aliases=tuple(aliases),
        origin=origin,
        reflectance=refl,
        tints=tints,
        colour_source=source,
    )


def read_ink_file(path: str | Path) -> list[Ink]:
    """Inks defined in one TOML file (tables keyed by ink name). Malformed → ``InkError`` naming the file."""
    return [_ink_from_table(name, table, str(path)) for name, table in _read_tables(Path(path)).items()]


def _read_tables(path: Path) -> dict:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InkError("ink library file not found", path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InkError(f"cannot read ink library ({e.__class__.__name__})", path) from None
    except tomllib.TOMLDecodeError as e:
        raise InkError(f"not valid TOML: {e}", path) from None
    for table in data.values():  # a CxF file is named relative to the TOML file that names it
        if isinstance(table, dict) and isinstance(table.get("cxf"), str):
            table["cxf"] = str(path.parent / table["cxf"])
    return data


def _merge(base: dict, override: dict) -> dict:
    """``override`` over ``base`` key by key; colour keys go together (a new colour source replaces
    every earlier colour key, so a stale ``lab_d50`` never sits beside a new ``cxf``), and so do the
    metal's keys (a new ``metal_f0`` without ``metal_n``/``metal_k`` drops the earlier index)."""
    if any(k in override for k in _COLOUR_SOURCES):
        base = {k: v for k, v in base.items() if k not in _COLOUR_KEYS}
    if any(k in override for k in _METAL_KEYS):
        base = {k: v for k, v in base.items() if k not in _METAL_KEYS}
    return {**base, **override}


class InkLibrary:
    """Name → ``Ink`` lookup. Later files override earlier ones ink by ink."""

    def __init__(self, inks: Iterable[Ink], sources: Iterable[Path] = ()):
        self._inks: dict[str, Ink] = {}
        for ink in inks:
            self._inks[ink.name] = ink
        self.sources = tuple(sources)

    @classmethod
    def load(cls, extra: Iterable[str | Path] = ()) -> "InkLibrary":
        """The shipped library (``profiles/inks/*.toml``), then each ``extra`` file in order."""
        files = sorted((profiles_dir() / "inks").glob("*.toml")) + [Path(p) for p in extra]
        tables: dict[str, tuple[dict, str]] = {}
        for f in files:
            for name, table in _read_tables(f).items():
                if not isinstance(table, dict):
                    raise InkError(f"ink {name!r}: expected a table", f)
                base = tables.get(name, ({}, ""))[0]
                tables[name] = (_merge(base, table), str(f))  # a later file overrides key by key
        shipped = {str(f) for f in files[: len(files) - len(list(extra))]}
        inks = [replace(_ink_from_table(n, t, origin), source="library" if origin in shipped else "--inks")
                for n, (t, origin) in tables.items()]
        cxf_files = sorted({Path(t["cxf"]) for t, _ in tables.values() if isinstance(t.get("cxf"), str)})
        return cls(inks, [*files, *cxf_files])  # CxF files count in the library's digest

    def inks(self) -> list[Ink]:
        """Every ink of the library, in the order its files define them."""
        return list(self._inks.values())

    def __contains__(self, name: str) -> bool:
        return self.find(name) is not None

    def find(self, name: str) -> Ink | None:
        """The ink a separation called ``name`` means, or None."""
        if name in self._inks:
            return self._inks[name]
        for ink in reversed(list(self._inks.values())):  # later (user) definitions win
            if name in ink.aliases:
                return ink
        folded = _fold(name)
        for ink in reversed(list(self._inks.values())):
            if folded == _fold(ink.name) or folded in {_fold(a) for a in ink.aliases}:
                return ink
        return None

    def resolve(self, names: Iterable[str], *, source: str | Path | None = None) -> dict[str, Ink]:
        """Separation name → Ink for every name; the first unknown one raises ``InkError`` naming
        the file (``source``) and the ink. Inks the job itself defines are added by ``for_job``."""
        out = {}
        for name in names:
            ink = self.find(name)
            if ink is None:
                known = ", ".join(sorted(self._inks))
                raise InkError(
                    f"separation {name!r} has no ink definition and the file gives it no alternate colour; "
                    f"add it with --inks FILE (known: {known})", source)
            out[name] = ink
        return out

    def for_job(self, hints: Mapping[str, SpotHint | None], *, press=None, intent: str = "absolute",
                metallic: Iterable[str] = ()) -> "InkLibrary":
        """This library plus the inks a job defines itself: ``hints`` maps each separation name to
        what the file says it looks like (``Separation.hint``, None: nothing). Resolution order per
        separation — the first that applies wins, its ``Ink.source`` says which:

        1. the library and ``--inks`` files (``find``: name, alias, folded name) — "library" / "--inks";
        2. ``classify(name)`` says it is no ink (technical or finishing) — "technical", never printed;
        3. the file's own colour: a PDF alternate ("file alternate", its tint curve as ``Ink.tints``)
           or Photoshop's DisplayInfo ("Photoshop display colour", solidity as ``opacity``); CMYK
           through ``press`` (``inkproof.color.spot``);
        4. a name that reads as a metallic ink (``metal_family``) with no colour at all: the metal
           model itself (the library's Gold, Silver or Copper) — "metal model".

        A name that reads as metallic (or is in ``metallic``, ``--metallic NAME``) but resolved to
        a matte ink at 1 or 3 becomes metallic: its colour stays, its gloss is the model's (gold,
        silver or copper from the name, else from the colour's hue), and ``Ink.note`` says so.
        Names none of this resolves stay unknown: ``resolve`` raises for them."""
        forced_names = {_fold(n) for n in metallic}
        inks = dict(self._inks)
        for name, hint in hints.items():
            found = ink = self.find(name)
            if ink is None and classify(name) is not None:
                ink = Ink(name, "technical", (100.0, 0.0, 0.0), source="technical",
                          note=f"{name!r} is a {classify(name)} separation: listed, not printed as ink")
            elif ink is None and hint is not None:
                ink = _ink_from_hint(name, hint, press, intent)
            forced = _fold(name) in forced_names
            family = metal_family(name, None if ink is None else ink.lab_d50)
            if ink is None and family is not None and self._metal_model(family) is not None:
                model = self._metal_model(family)
                ink = replace(model, name=name, aliases=(), source="metal model",
                              note=f"{name!r} has no definition and no colour in the file: proofed with the "
                                   f"{family} metal model ({model.name} of {model.origin})")
            elif ink is not None and ink.kind == "spot" and (
                    forced or (family is not None and ink.source not in ("library", "--inks"))):
                ink = self._as_metal(name, ink, family or metal_family_from_lab(ink.lab_d50), forced)
            if ink is not None and ink is not found:
                inks[name] = ink
        return InkLibrary(inks.values(), self.sources)

    def _metal_model(self, family: str) -> Ink | None:
        ink = self._inks.get(_METAL_MODELS[family])
        return ink if ink is not None and ink.is_metallic else None

    def _as_metal(self, name: str, ink: Ink, family: str, forced: bool) -> Ink:
        model = self._metal_model(family)
        if model is None:
            return ink
        why = "--metallic" if forced else "its name"
        return replace(ink, kind="metallic", metal_f0=model.metal_f0, metal_n=model.metal_n, metal_k=model.metal_k,
                       metal_fraction=model.metal_fraction, roughness=model.roughness,
                       opacity=max(ink.opacity, model.opacity),
                       note=(f"{name!r} is proofed as metal ({family} model, from {why}); its colour is the "
                             f"{ink.source} {tuple(round(v, 1) for v in ink.lab_d50)}, a matte colour"))

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of the library files' contents (TOML and CxF), for provenance."""
        h = hashlib.sha256()
        for f in self.sources:
            h.update(Path(f).read_bytes())
        return h.hexdigest()[:16]


def metal_f0_array(ink: Ink) -> np.ndarray:
    """(3,) float32 linear Rec. 709 f0 of a metallic ink."""
    return np.asarray(ink.metal_f0, np.float32)


# --------------------------------------------------------------------------------------------
# Inks the job defines: names that say "metal", technical separations, the file's own colours

#: Metal family → the library ink whose gloss is the model for it.
_METAL_MODELS = {"gold": "Gold", "silver": "Silver", "copper": "Copper"}
#: Words that name a metal ink, whole words (case-insensitive, accents kept), with their family
#: ("metallic": a metal of unknown colour, chosen from the ink's hue). English, German, French,
#: Spanish, Italian, Portuguese, Dutch, Swedish. A word must stand alone ("Marigold", "Goldenrod",
#: "Frame" and "Coral" are not metallic; "Golden Yellow" is a yellow). German compounds ending in
#: -farbe / -folie / -druck ("Goldfarbe") count.
_METAL_WORDS = {
    "gold": "gold", "oro": "gold", "or": "gold", "ouro": "gold", "goud": "gold", "guld": "gold", "brass": "gold",
    "messing": "gold",
    "silver": "silver", "silber": "silver", "argent": "silver", "plata": "silver", "argento": "silver",
    "prata": "silver", "zilver": "silver", "aluminium": "silver", "aluminum": "silver", "platinum": "silver",
    "platin": "silver",
    "copper": "copper", "kupfer": "copper", "cuivre": "copper", "cobre": "copper", "rame": "copper",
    "koper": "copper", "koppar": "copper", "bronze": "copper", "bronce": "copper", "bronzo": "copper",
    "metallic": "metallic", "metallics": "metallic", "metal": "metallic", "metallisch": "metallic",
    "métallisé": "metallic", "metallise": "metallic", "métallique": "metallic", "metálico": "metallic",
    "metalico": "metallic", "metalizado": "metallic", "metallizzato": "metallic", "metallico": "metallic",
    "foil": "metallic", "folie": "metallic", "feuille": "metallic", "lamina": "metallic",
}
_WORD = re.compile(r"[^\W\d_]+", re.UNICODE)
_GERMAN_COMPOUND = re.compile(r"(.+?)(farbe|folie|druck|ton|lack)$")
#: PANTONE metallics: 871–877 C/U, PANTONE Metallics 8001–8965, Premium Metallics 10101–10399.
_PANTONE_METAL = re.compile(r"\bpantone\s*(?:metallic\s*)?(87[1-7]|8\d{3}|10[1-3]\d{2})\s*[a-z]{0,3}\s*$",
                            re.IGNORECASE)
_PANTONE_FAMILY = {"871": "gold", "872": "gold", "873": "gold", "874": "gold", "875": "gold", "876": "copper",
                   "877": "silver"}


def metal_family(name: str, lab_d50=None) -> str | None:
    """``"gold"``, ``"silver"`` or ``"copper"`` when ``name`` reads as a metallic ink, else None.

    By name: PANTONE 871–877 (C, U …; 871–875 gold, 876 copper/bronze, 877 silver), PANTONE
    Metallics 8xxx and Premium Metallics 10xxx, or a whole word of ``_METAL_WORDS``. A word naming
    no colour ("Metallic", "Foil", an 8xxx/10xxx number) takes its family from ``lab_d50`` (the ink's
    colour, ``metal_family_from_lab``; silver without one).

    >>> [metal_family(n) for n in ("PANTONE 872 C", "Goldfarbe", "Or 871", "Marigold", "Golden Yellow")]
    ['gold', 'gold', 'gold', None, None]
    >>> metal_family("PANTONE 10125 C", (60.0, 20.0, 30.0)), metal_family("Argento"), metal_family("Rame")
    ('copper', 'silver', 'copper')
    """
    m = _PANTONE_METAL.search(name.strip())
    family = None
    if m:
        family = _PANTONE_FAMILY.get(m[1], "metallic")
    else:
        for word in _WORD.findall(name.casefold()):
            c = _GERMAN_COMPOUND.fullmatch(word)
            hit = _METAL_WORDS.get(word) or (c and _METAL_WORDS.get(c[1]))
            if hit and (family is None or family == "metallic"):
                family = hit
    if family == "metallic":
        family = metal_family_from_lab(lab_d50) if lab_d50 is not None else "silver"
    return family


def metal_family_from_lab(lab_d50) -> str:
    """The metal a colour looks like: chroma C*ab < 12 → silver; hue 20–65° → copper; 65–115° → gold;
    any other hue (a tinted metallic: blue, green, red) → silver (aluminium pigment under a
    transparent colour, the usual make of coloured metallic inks)."""
    L, a, b = (float(v) for v in lab_d50)
    chroma, hue = float(np.hypot(a, b)), float(np.degrees(np.arctan2(b, a)) % 360.0)
    if chroma < 12.0:
        return "silver"
    if 20.0 <= hue < 65.0:
        return "copper"
    if 65.0 <= hue < 115.0:
        return "gold"
    return "silver"


#: Separation names that are no ink (the hook ``classify`` reads; the technical-separations work
#: fills in the full ISO 19593-1 list). Whole words, case-insensitive.
_TECHNICAL_WORDS = {"varnish": "finishing", "lack": "finishing", "lacquer": "finishing", "vernis": "finishing",
                    "cut": "technical", "cutting": "technical", "cutter": "technical", "diecut": "technical",
                    "die": "technical", "stanze": "technical", "stanzkontur": "technical", "crease": "technical",
                    "creasing": "technical", "rill": "technical", "dimensions": "technical",
                    "bemaßung": "technical", "annotation": "technical", "legend": "technical"}


def classify(name: str) -> str | None:
    """None for a printing ink, else what the separation is: ``"technical"`` (die line, crease,
    dimensions, annotations) or ``"finishing"`` (varnish). The single hook for technical and
    finishing separations (ISO 19593-1 processing steps): such a separation is listed, never
    printed as an ink, unless the ink library or ``--inks`` defines it.

    >>> classify("Varnish"), classify("Die Cut"), classify("PANTONE 485 C"), classify("Lackgrün")
    ('finishing', 'technical', None, None)
    """
    for word in _WORD.findall(name.casefold().lstrip("*")):
        if word in _TECHNICAL_WORDS:
            return _TECHNICAL_WORDS[word]
    return None


def _ink_from_hint(name: str, hint: SpotHint, press, intent: str) -> Ink | None:
    """The ink a job file's own colour for ``name`` defines (``InkLibrary.for_job`` step 3), or
    None when that colour cannot be read (an unknown colour space, CMYK without a press)."""
    from inkproof.color.spot import hint_lab_d50

    lab = hint_lab_d50(hint.color_space, hint.values, press, intent)
    if lab is None:
        return None
    tints = None
    if hint.tints:
        labs = [(t, hint_lab_d50(hint.color_space, v, press, intent)) for t, v in hint.tints]
        if all(lv is not None for _, lv in labs):
            zero = next((lv for t, lv in labs if t == 0.0), None)
            levels = [(t, lv) for t, lv in labs if t > 0.0]
            if levels and levels[-1][0] == 1.0:
                tints = InkTints(tuple(t for t, _ in levels), tuple(lv for _, lv in levels), None, zero, None)
                lab = levels[-1][1]
    described = f"{hint.color_space} {tuple(round(float(v), 3) for v in hint.values)}"
    if hint.description and hint.description != hint.color_space:
        described += f" ({hint.description})"
    return Ink(name, "spot", tuple(float(v) for v in lab),
               opacity=float(min(max(hint.solidity, 0.0), 1.0)) if hint.solidity is not None else 0.0,
               origin=f"{hint.source}: {described}", tints=tints, colour_source=hint.color_space,
               source=hint.source)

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
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Literal

import numpy as np

from inkproof.color.cxf import (CxfColor, Reflectance, check_reflectance, read_cxf,
                                reflectance_to_lab_d50)
from inkproof.errors import InkError, InkproofError
from inkproof.resources import profiles_dir

InkKind = Literal["process", "spot", "metallic"]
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
        inks = [_ink_from_table(n, t, origin) for n, (t, origin) in tables.items()]
        cxf_files = sorted({Path(t["cxf"]) for t, _ in tables.values() if isinstance(t.get("cxf"), str)})
        return cls(inks, [*files, *cxf_files])  # CxF files count in the library's digest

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
        """Separation name → Ink for every name; the first unknown one raises ``InkError``."""
        out = {}
        for name in names:
            ink = self.find(name)
            if ink is None:
                known = ", ".join(sorted(self._inks))
                raise InkError(
                    f"separation {name!r} has no ink definition (known: {known}); "
                    "add it with --inks FILE", source)
            out[name] = ink
        return out

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of the library files' contents (TOML and CxF), for provenance."""
        h = hashlib.sha256()
        for f in self.sources:
            h.update(Path(f).read_bytes())
        return h.hexdigest()[:16]


def metal_f0_array(ink: Ink) -> np.ndarray:
    """(3,) float32 linear Rec. 709 f0 of a metallic ink."""
    return np.asarray(ink.metal_f0, np.float32)

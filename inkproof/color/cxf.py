"""Spectral ink data: reflectance spectra → CIELAB D50, and the CxF3 (ISO 17972-1) reader.

Two things live here, both about measured spectra:

``Reflectance``
    A uniformly sampled reflectance factor spectrum (0–1), as an ink TOML gives it
    (``reflectance = { start_nm, step_nm, values }``) or a CxF3 ``ReflectanceSpectrum`` holds it.
    ``reflectance_to_lab_d50`` turns it into CIELAB D50/2° the way colour-science does:
    ``colour.sd_to_XYZ`` with the CIE 1931 2° colour matching functions, CIE illuminant D50 and the
    ASTM E308 weighting (``method="ASTM E308"``), then ``colour.XYZ_to_Lab`` with the CIE D50 white
    (x, y) = (0.3457, 0.3585) (CIE 15:2004 Table T.3 as colour-science ships it in
    ``CCS_ILLUMINANTS``). The ICC PCS white (0.9642, 1, 0.8249) used elsewhere in inkproof differs
    from it in the fifth digit (≤ 0.03 ΔE00 on any colour); we follow colour-science so that the Lab
    of a spectrum is exactly what ``colour`` computes for it.

``read_cxf(path) -> list[CxfColor]``
    The colour objects of a CxF3 file, the structure PantoneLIVE, GMG, EFI Fiery and X-Rite tools
    write (namespace ``http://colorexchangeformat.com/CxF3-core``)::

        cc:CxF
          cc:Resources
            cc:ObjectCollection
              cc:Object  Name= Id= ObjectType=
                cc:ColorValues
                  cc:ReflectanceSpectrum  ColorSpecification= StartWL=   "0.81 0.83 …"
                  cc:ColorCIELab          ColorSpecification=  cc:L cc:A cc:B
                cc:DeviceColorValues/cc:ColorCustom/cc:SpotColor/cc:Percentage   (tint, %)
            cc:ColorSpecificationCollection
              cc:ColorSpecification  Id=
                cc:TristimulusSpec   cc:Illuminant (D50) cc:Observer (2_Degree) cc:Method (E308_Table5)
                cc:MeasurementSpec   cc:MeasurementType, cc:GeometryChoice (45/0 …),
                                     cc:WavelengthRange StartWL= Increment=,
                                     cc:Device/cc:DeviceIllumination (M0_Incandescent … M3_Polarized),
                                     cc:Backing
          cc:CustomResources
            sic:SpotInkCharacterisation  SpotInkName=          (CxF/X-4, ISO 17972-4)
              sic:MeasurementSet  Background="Substrate" | "Black"
                sic:Measurement  TintLevel= (%)  ObjectRef= (a cc:Object Id)

    The element and attribute names of the core are those of the CxF3 schema (as generated from the
    XSD in colour-science's ``colour-cxf``); the wavelength ``Increment`` is read from the spectrum's
    ColorSpecification (``WavelengthRange``) and, where a writer put it on the
    ``ReflectanceSpectrum`` itself, from there. The CxF/X-4 ``SpotInkCharacterisation`` block is read
    by local name in any namespace (writers spell it -isation and -ization).

XML: ``xml.etree.ElementTree`` (stdlib). It never fetches external entities; files with a DTD
(``<!DOCTYPE``/``<!ENTITY``) are refused outright, since CxF needs none — so entity-expansion
attacks cannot start (and expat ≥ 2.4 limits them anyway). ``defusedxml`` is not needed for that.
Every problem is a one-line ``InputError`` naming the file.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from inkproof.color.science import colour_science as _colour  # colour-science on first use
from inkproof.errors import InputError

#: CxF3 core namespace (ISO 17972-1).
CXF3_NS = "http://colorexchangeformat.com/CxF3-core"
_NS = {"cc": CXF3_NS}
#: CIE D50 chromaticity, CIE 1931 2° observer (CIE 15:2004 Table T.3; equal to colour-science's
#: ``CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D50"]``, a test pins it).
XY_D50_CIE = np.array([0.34570, 0.35850], np.float64)
_CMFS_NAME = "CIE 1931 2 Degree Standard Observer"
#: A spectrum must cover the visible core for CIELAB to mean anything; ASTM E308 extends the ends
#: by their last values (its §7.3), which is harmless outside 400–700 nm but not across it.
MIN_START_NM, MIN_END_NM = 400.0, 700.0
#: CxF3 schema bounds of a reflectance value (``ReflectanceSpectrum``: minExclusive −0.1,
#: maxExclusive 3.0): slightly negative dark readings and fluorescent peaks above 1 are legal.
CXF_VALUE_RANGE = (-0.1, 3.0)
#: Measurement intervals ASTM E308-15 weights directly (its §7.2; colour-science refuses others).
ASTM_E308_STEPS_NM = (1.0, 5.0, 10.0, 20.0)


@dataclass(frozen=True)
class Reflectance:
    """A reflectance factor spectrum sampled every ``step_nm`` from ``start_nm``; values 0–1.

    Tuples, not arrays, so that an ``Ink`` holding one stays hashable.
    """

    start_nm: float
    step_nm: float
    values: tuple[float, ...]

    @property
    def wavelengths(self) -> np.ndarray:
        """(n,) float64 wavelengths in nm."""
        return self.start_nm + self.step_nm * np.arange(len(self.values), dtype=np.float64)

    @property
    def end_nm(self) -> float:
        return self.start_nm + self.step_nm * (len(self.values) - 1)

    def to_sd(self, name: str = "") -> "colour.SpectralDistribution":
        """The spectrum as a colour-science ``SpectralDistribution``."""
        return _colour().SpectralDistribution(dict(zip(self.wavelengths, self.values)), name=name)


def check_reflectance(start_nm, step_nm, values, *, value_range=(0.0, 1.0)) -> Reflectance:
    """A ``Reflectance`` from raw numbers, or ``ValueError`` with a one-line reason.

    Requires at least 3 finite values, ``step_nm`` one of ASTM E308's intervals (1, 5, 10, 20 nm), coverage of 400–700 nm and every value in
    ``value_range`` (inclusive; TOML inks: 0–1, reflectance factors and not percent).
    """
    try:
        start, step = float(start_nm), float(step_nm)
        vals = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError("start, step and values must be numbers") from None
    if len(vals) < 3:
        raise ValueError(f"needs at least 3 values, got {len(vals)}")
    if step not in ASTM_E308_STEPS_NM:
        raise ValueError(f"step must be one of ASTM E308's measurement intervals "
                         f"{', '.join(f'{s:g}' for s in ASTM_E308_STEPS_NM)} nm, got {step_nm!r}")
    if not np.isfinite(start):
        raise ValueError(f"start must be a finite wavelength in nm, got {start_nm!r}")
    if not all(np.isfinite(vals)):
        raise ValueError("values must be finite numbers")
    lo, hi = value_range
    bad = [v for v in vals if not lo <= v <= hi]
    if bad:
        raise ValueError(f"values must be reflectance factors in [{lo}, {hi}] (not percent), got {bad[0]}")
    refl = Reflectance(start, step, vals)
    if refl.start_nm > MIN_START_NM or refl.end_nm < MIN_END_NM:
        raise ValueError(f"spectrum covers {refl.start_nm:g}–{refl.end_nm:g} nm; CIELAB needs at least "
                         f"{MIN_START_NM:g}–{MIN_END_NM:g} nm")
    return refl


@lru_cache(maxsize=1)
def _weighting_inputs():
    colour = _colour()
    return colour.MSDS_CMFS[_CMFS_NAME], colour.SDS_ILLUMINANTS["D50"]


def reflectance_to_xyz_d50(reflectance: Reflectance) -> np.ndarray:
    """Tristimulus values of a reflectance spectrum under CIE D50, CIE 1931 2°, ASTM E308 weighting.

    | | | |
    |---|---|---|
    | domain | ``reflectance`` | reflectance factor spectrum, 0–1 |
    | range | returns | (3,) float64 XYZ, Y of the perfect reflecting diffuser = 1 |

    Reference: ASTM E308-15 (the practice colour-science implements in ``sd_to_XYZ_ASTME308``).

    >>> import numpy as np
    >>> white = Reflectance(380.0, 10.0, (1.0,) * 41)
    >>> [round(float(v), 3) for v in reflectance_to_xyz_d50(white)]
    [0.964, 1.0, 0.825]
    """
    cmfs, illuminant = _weighting_inputs()
    colour = _colour()
    with warnings.catch_warnings():
        # colour-science reports (ColourRuntimeWarning) that it aligns the illuminant to the CMFs'
        # shape and trims/extends the spectrum to the weighting tables' range: that *is* the
        # ASTM E308 practice (§7.3), so there is nothing for a user to act on.
        warnings.simplefilter("ignore", colour.utilities.ColourRuntimeWarning)
        xyz = colour.sd_to_XYZ(reflectance.to_sd(), cmfs, illuminant, method="ASTM E308")
    return np.asarray(xyz, np.float64) / 100.0


def reflectance_to_lab_d50(reflectance: Reflectance) -> tuple[float, float, float]:
    """CIELAB D50/2° of a reflectance spectrum (``reflectance_to_xyz_d50`` then ``colour.XYZ_to_Lab``
    with the CIE D50 white ``XY_D50_CIE``).

    | | | |
    |---|---|---|
    | domain | ``reflectance`` | reflectance factor spectrum, 0–1 |
    | range | returns | (L*, a*, b*), L* 0–100 |

    The perfect reflecting diffuser gives L* = 100 and |a*|, |b*| ≤ 0.02 (the CIE D50 chromaticity
    is rounded to 4 digits). References: CIE 15:2004 §8.2.1 (CIELAB); ASTM E308-15.

    >>> white = Reflectance(380.0, 10.0, (1.0,) * 41)
    >>> [round(v, 1) + 0.0 for v in reflectance_to_lab_d50(white)]
    [100.0, 0.0, 0.0]
    """
    lab = _colour().XYZ_to_Lab(reflectance_to_xyz_d50(reflectance), XY_D50_CIE)
    return tuple(float(v) for v in lab)


# --- CxF3 -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MeasurementConditions:
    """What a CxF ColorSpecification says about how a value was measured and computed
    (every field ``None`` where the file does not say)."""

    spec_id: str | None = None
    illuminant: str | None = None      # TristimulusSpec/Illuminant, e.g. "D50"
    observer: str | None = None        # TristimulusSpec/Observer, "2_Degree" | "10_Degree"
    method: str | None = None          # TristimulusSpec/Method, e.g. "E308_Table5"
    m_condition: str | None = None     # Device/DeviceIllumination (ISO 13655), e.g. "M1_Daylight"
    geometry: str | None = None        # "45/0" (SingleAngle illumination/measurement) or "sphere …"
    backing: str | None = None         # MeasurementSpec/Backing, e.g. "White", "Black"

    @property
    def m_code(self) -> str | None:
        """Short ISO 13655 name ("M0" … "M3") of ``m_condition``, or the full text for others."""
        if self.m_condition is None:
            return None
        head = self.m_condition.split("_", 1)[0]
        return head if head in ("M0", "M1", "M2", "M3") else self.m_condition


@dataclass(frozen=True)
class CxfSpectrum:
    """One ``cc:ReflectanceSpectrum`` of an object, with its measurement conditions."""

    reflectance: Reflectance
    conditions: MeasurementConditions


@dataclass(frozen=True)
class CxfLab:
    """One ``cc:ColorCIELab`` of an object, with the conditions (illuminant, observer) it was computed for."""

    lab: tuple[float, float, float]
    conditions: MeasurementConditions


@dataclass(frozen=True)
class CxfColor:
    """One ``cc:Object`` of a CxF3 file.

    ``tint`` (0–1) comes from the CxF/X-4 ``sic:Measurement TintLevel`` or the object's
    ``SpotColor/Percentage``; ``background`` ("Substrate", "Black", …) and ``spot_ink`` (the
    ``SpotInkName``) only from a CxF/X-4 ``SpotInkCharacterisation`` that references the object.
    """

    name: str
    object_id: str
    object_type: str | None
    spectra: tuple[CxfSpectrum, ...] = ()
    labs: tuple[CxfLab, ...] = ()
    tint: float | None = None
    background: str | None = None
    spot_ink: str | None = None
    source: Path | None = field(default=None, compare=False)

    @property
    def on_black(self) -> bool:
        """True if a CxF/X-4 measurement set puts this object over black (background "Black")."""
        return self.background is not None and "black" in self.background.casefold()

    def spectrum(self, m_condition: str | None = None) -> CxfSpectrum:
        """The object's spectrum: the only one, or the one measured in ``m_condition`` ("M0"…"M3" or
        the file's full name). Several spectra and no ``m_condition``, or none → ``InputError``."""
        where = f"CxF object {self.name!r}"
        if not self.spectra:
            raise InputError(f"{where} has no ReflectanceSpectrum", self.source)
        if m_condition is None:
            if len(self.spectra) > 1:
                have = ", ".join(str(s.conditions.m_code) for s in self.spectra)
                raise InputError(f"{where} has {len(self.spectra)} spectra ({have}); choose one with "
                                 "cxf_m_condition", self.source)
            return self.spectra[0]
        hits = [s for s in self.spectra if m_condition in (s.conditions.m_code, s.conditions.m_condition)]
        if len(hits) != 1:
            have = ", ".join(str(s.conditions.m_code) for s in self.spectra)
            raise InputError(f"{where} has {len(hits) or 'no'} spectra measured in {m_condition!r} "
                             f"(it has: {have})", self.source)
        return hits[0]


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _text(el: ET.Element | None) -> str | None:
    return None if el is None or el.text is None else el.text.strip()


def _number(text: str | None, what: str, path: Path) -> float:
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{what} is not a number ({text!r})", path) from None
    if not np.isfinite(value):
        raise InputError(f"{what} is not a finite number ({text!r})", path)
    return value


@dataclass(frozen=True)
class _Spec:
    conditions: MeasurementConditions
    start_wl: str | None
    increment: str | None


def _read_spec(cs: ET.Element) -> _Spec:
    tri = cs.find("cc:TristimulusSpec", _NS)
    ms = cs.find("cc:MeasurementSpec", _NS)
    geometry = None
    wl = None
    if ms is not None:
        single = ms.find("cc:GeometryChoice/cc:SingleAngle", _NS)
        sphere = ms.find("cc:GeometryChoice/cc:SphereGeometry", _NS)
        if single is not None:
            ill = _text(single.find("cc:IlluminationAngle", _NS))
            meas = _text(single.find("cc:MeasurementAngle", _NS))
            try:
                geometry = f"{float(ill):g}/{float(meas):g}"  # type: ignore[arg-type]
            except (TypeError, ValueError):
                geometry = f"{ill}/{meas}"
        elif sphere is not None:
            geometry = " ".join(["sphere", *(t for t in (_text(c) for c in sphere) if t)])
        wl = ms.find("cc:WavelengthRange", _NS)
    cond = MeasurementConditions(
        spec_id=cs.get("Id"),
        illuminant=_text(tri.find("cc:Illuminant", _NS)) if tri is not None else None,
        observer=_text(tri.find("cc:Observer", _NS)) if tri is not None else None,
        method=_text(tri.find("cc:Method", _NS)) if tri is not None else None,
        m_condition=_text(ms.find("cc:Device/cc:DeviceIllumination", _NS)) if ms is not None else None,
        geometry=geometry,
        backing=_text(ms.find("cc:Backing", _NS)) if ms is not None else None,
    )
    return _Spec(cond, None if wl is None else wl.get("StartWL"), None if wl is None else wl.get("Increment"))


def _spec_for(el: ET.Element, specs: dict[str, _Spec], where: str, path: Path) -> _Spec:
    ref = el.get("ColorSpecification")
    if ref is None:
        return _Spec(MeasurementConditions(), None, None)
    if ref not in specs:
        raise InputError(f"{where} refers to ColorSpecification {ref!r}, which the file does not define", path)
    return specs[ref]


def _read_spectrum(rs: ET.Element, specs: dict[str, _Spec], where: str, path: Path) -> CxfSpectrum:
    spec = _spec_for(rs, specs, where, path)
    start = rs.get("StartWL") or spec.start_wl
    step = spec.increment or rs.get("Increment")
    if start is None:
        raise InputError(f"{where}: ReflectanceSpectrum has no StartWL (attribute or WavelengthRange)", path)
    if step is None:
        raise InputError(f"{where}: no wavelength Increment (its ColorSpecification has no WavelengthRange)", path)
    tokens = (rs.text or "").split()
    if not tokens:
        raise InputError(f"{where}: ReflectanceSpectrum is empty", path)
    values = [_number(t, f"{where}: ReflectanceSpectrum value", path) for t in tokens]
    try:
        refl = check_reflectance(_number(start, f"{where}: StartWL", path),
                                 _number(step, f"{where}: Increment", path), values,
                                 value_range=CXF_VALUE_RANGE)
    except ValueError as e:
        raise InputError(f"{where}: ReflectanceSpectrum {e}", path) from None
    return CxfSpectrum(refl, spec.conditions)


def _read_lab(el: ET.Element, specs: dict[str, _Spec], where: str, path: Path) -> CxfLab:
    spec = _spec_for(el, specs, where, path)
    lab = tuple(_number(_text(el.find(f"cc:{k}", _NS)), f"{where}: ColorCIELab {k}", path) for k in "LAB")
    return CxfLab(lab, spec.conditions)  # type: ignore[arg-type]


def _read_x4(root: ET.Element, path: Path) -> dict[str, tuple[str, str | None, float]]:
    """ObjectRef → (SpotInkName, Background, tint 0–1) from CxF/X-4 SpotInkCharacterisation blocks."""
    out: dict[str, tuple[str, str | None, float]] = {}
    for sic in root.iter():
        if _local(sic.tag) not in ("SpotInkCharacterisation", "SpotInkCharacterization"):
            continue
        ink = sic.get("SpotInkName")
        if not ink:
            raise InputError("SpotInkCharacterisation without SpotInkName", path)
        for ms in sic.iter():
            if _local(ms.tag) != "MeasurementSet":
                continue
            background = ms.get("Background")
            for m in ms:
                if _local(m.tag) != "Measurement":
                    continue
                ref = m.get("ObjectRef")
                tint = _number(m.get("TintLevel"), f"{ink!r}: Measurement TintLevel", path)
                if ref is None:
                    raise InputError(f"{ink!r}: Measurement without ObjectRef", path)
                if not 0.0 <= tint <= 100.0:
                    raise InputError(f"{ink!r}: TintLevel must be a percentage 0–100, got {tint:g}", path)
                out[ref] = (ink, background, tint / 100.0)
    return out


def read_cxf(path: str | Path) -> list[CxfColor]:
    """The colour objects of a CxF3 file, in file order.

    Each ``CxfColor`` has its name, its reflectance spectra (with illuminant, observer, M-condition,
    geometry and backing from their ColorSpecification), any CIELAB values in the file, and — for
    CxF/X-4 spot-ink characterisation data — its tint level, background and spot-ink name.

    | | | |
    |---|---|---|
    | domain | ``path`` | a CxF3 (ISO 17972-1) XML file; CxF/X-4 (ISO 17972-4) extensions are read too |
    | range | returns | ``list[CxfColor]``, at least one with a spectrum |

    Errors (``InputError``, one line, naming the file): not found / unreadable, not XML, a DTD, not
    CxF3 (root element), no ``cc:Object``, no ``ReflectanceSpectrum`` in any object, a value that is
    not a number, a spectrum outside the schema's range or not covering 400–700 nm, a missing
    wavelength increment, a reference to an undefined ColorSpecification or object.

    Reference: ISO 17972-1:2015 (CxF3 core), ISO 17972-4:2018 (CxF/X-4), the CxF3 XSD.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError("CxF file not found", path) from None
    except OSError as e:
        raise InputError(f"cannot read CxF file ({e.strerror or e.__class__.__name__})", path) from None
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise InputError("CxF file declares a DTD (<!DOCTYPE>/<!ENTITY>); CxF3 needs none and inkproof "
                         "refuses them", path)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise InputError(f"not XML ({e})", path) from None
    except LookupError as e:  # an XML declaration naming an encoding Python does not know
        raise InputError(f"not readable XML ({e})", path) from None
    if root.tag != f"{{{CXF3_NS}}}CxF":
        raise InputError(f"not a CxF3 file: the root element is {root.tag!r}, expected CxF in namespace "
                         f"{CXF3_NS}", path)
    specs = {cs.get("Id"): _read_spec(cs) for cs in
             root.iterfind("cc:Resources/cc:ColorSpecificationCollection/cc:ColorSpecification", _NS)}
    x4 = _read_x4(root, path)
    objects = root.findall("cc:Resources/cc:ObjectCollection/cc:Object", _NS)
    if not objects:
        raise InputError("no cc:Object in cc:Resources/cc:ObjectCollection", path)
    colors = []
    for obj in objects:
        oid = obj.get("Id") or ""
        name = obj.get("Name") or oid
        where = f"object {name!r}"
        spectra = tuple(_read_spectrum(rs, specs, where, path)
                        for rs in obj.iterfind("cc:ColorValues/cc:ReflectanceSpectrum", _NS))
        labs = tuple(_read_lab(el, specs, where, path) for el in obj.iterfind("cc:ColorValues/cc:ColorCIELab", _NS))
        tint = None
        pct = obj.find("cc:DeviceColorValues/cc:ColorCustom/cc:SpotColor/cc:Percentage", _NS)
        if pct is not None:
            tint = _number(_text(pct), f"{where}: SpotColor Percentage", path) / 100.0
            if not 0.0 <= tint <= 1.0:
                raise InputError(f"{where}: SpotColor Percentage must be 0–100, got {tint * 100:g}", path)
        spot_ink = background = None
        if oid in x4:
            spot_ink, background, tint = x4[oid]
        colors.append(CxfColor(name, oid, obj.get("ObjectType"), spectra, labs, tint, background, spot_ink, path))
    missing = set(x4) - {c.object_id for c in colors}
    if missing:
        raise InputError(f"SpotInkCharacterisation refers to object {sorted(missing)[0]!r}, which the file "
                         "does not have", path)
    if not any(c.spectra for c in colors):
        raise InputError("no ReflectanceSpectrum in any cc:Object (inkproof needs spectral data)", path)
    return colors

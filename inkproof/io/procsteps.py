"""ISO 19593-1 processing steps: the optional-content groups of a PDF that hold die lines and finishes.

ISO 19593-1:2018 ("Use of PDF to associate processing steps and content data — Part 1: Processing
steps for packaging and labels") marks content that is not printed artwork by putting it in an
optional-content group (ISO 32000-1 §8.11) whose dictionary has a ``GTS_Metadata`` entry:

    << /Type /OCG /Name (Die line)
       /GTS_Metadata << /GTS_ProcStepsGroup /Structural /GTS_ProcStepsType /Cutting >> >>

``GTS_ProcStepsGroup`` is one of Structural, Dimensions, Braille, Legend, Positions, White,
Varnish, Primer, PlateMaking (ISO 19593-1 Table 2); ``GTS_ProcStepsType`` — required for
Structural, Positions and PlateMaking — one of Cutting, PartialCutting, Creasing, CuttingCreasing,
Perforating, Bleed, FoilStamping, ColdFoilStamping, Embossing, Debossing, Drilling, Gluing, …
(Table 3; key names and values as the PDF Association's Arlington PDF model lists them,
``tsv/latest/GTS_ProcStepsGroup.tsv``). What each step is for the proof:
``inkproof.separations.classify_step``.

The reader draws the page with every step group hidden (``pdf_enable_layer`` in the MuPDF worker:
the ink proof), and each step group's content as its own plane: the page drawn with that group
alone shown, minus the page with none shown (``inkproof.io.pdf``). Steps are found in the
document's ``/OCProperties /OCGs`` array and switched by object number.
"""

from __future__ import annotations

from dataclasses import dataclass

from inkproof.separations import PlaneClass, classify_step

__all__ = ["ProcStep", "read_steps"]


@dataclass(frozen=True)
class ProcStep:
    """One optional-content group carrying ISO 19593-1 processing-step metadata.

    ``layer``: its index in ``/OCProperties /OCGs``, ``xref`` its object number, ``name`` its ``/Name``, ``group`` / ``step_type`` the PDF names (no slash; None when
    absent), ``cls`` what it is to the proof."""

    layer: int
    xref: int
    name: str
    group: str | None
    step_type: str | None
    cls: PlaneClass

    @property
    def label(self) -> str:
        """The plane's name in proofs and reports: ``Die line (Structural/Cutting)``."""
        what = "/".join(x for x in (self.group, self.step_type) if x)
        return f"{self.name} ({what})" if self.name else what


def _name(mupdf, obj) -> str | None:
    return mupdf.pdf_to_name(obj) if mupdf.pdf_is_name(obj) else None


def read_steps(mupdf, pdf) -> tuple[ProcStep, ...]:
    """The processing-step groups of the open MuPDF ``pdf`` document (``pdf_document``), in
    ``/OCGs`` order: every OCG whose ``GTS_Metadata`` dictionary names a group or a type. A PDF
    without optional content has none."""
    name = mupdf.pdf_new_name
    root = mupdf.pdf_dict_get(mupdf.pdf_trailer(pdf), name("Root"))
    ocgs = mupdf.pdf_dict_get(mupdf.pdf_dict_get(root, name("OCProperties")), name("OCGs"))
    if not mupdf.pdf_is_array(ocgs):
        return ()
    steps = []
    for i in range(mupdf.pdf_array_len(ocgs)):
        ocg = mupdf.pdf_array_get(ocgs, i)
        meta = mupdf.pdf_dict_get(ocg, name("GTS_Metadata"))
        if not mupdf.pdf_is_dict(meta):
            continue
        group = _name(mupdf, mupdf.pdf_dict_get(meta, name("GTS_ProcStepsGroup")))
        step_type = _name(mupdf, mupdf.pdf_dict_get(meta, name("GTS_ProcStepsType")))
        if group is None and step_type is None:
            continue
        label = mupdf.pdf_dict_get(ocg, name("Name"))
        text = mupdf.pdf_to_text_string(label) if mupdf.pdf_is_string(label) else ""
        steps.append(ProcStep(i, mupdf.pdf_to_num(ocg), text, group, step_type, classify_step(group, step_type)))
    return tuple(steps)

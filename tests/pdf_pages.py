"""Multi-page test PDFs written byte by byte (no PDF library): every page paints its own content
with a /Gold Separation colour space named /S (alternate DeviceCMYK; not /G: Ghostscript 10.00 then drops the plate)."""

from __future__ import annotations

from pathlib import Path

#: US Letter in points (8.5 × 11 in).
LETTER_PT = (0, 0, 612, 792)
GOLD_CS = "/S [/Separation /Gold /DeviceCMYK << /FunctionType 2 /Domain [0 1] /C0 [0 0 0 0] /C1 [0 0.15 0.6 0.25] /N 1 >>]"


def page_content(i: int, media=LETTER_PT) -> str:
    """Page ``i`` (1-based): a gold panel and a cyan panel whose sizes depend on the page, so each
    page's plates differ."""
    w, h = media[2] - media[0], media[3] - media[1]
    s = 40 + 10 * (i % 7)
    return (f"/S cs 1 scn 36 36 {w / 2 - 54:.0f} {h / 3:.0f} re f "
            f"0.6 0 0 0 k {w / 2} 36 {s} {s} re f 0 0 0 1 k 36 {h - 100} {w - 72} 20 re f")


def write_pages_pdf(path: Path, contents: list[str], *, media=LETTER_PT, resources: str | None = None,
                    extra: dict[int, str] | None = None) -> Path:
    """A PDF with one page per entry of ``contents`` (content streams); ``media`` one MediaBox for
    every page or a list of one per page; ``resources`` the pages' resource dictionary (default:
    the /S Gold colour space); ``extra``: page number (1-based) → more entries of its page
    dictionary (``"/TrimBox [0 0 0 0]"``). An empty ``contents`` writes a PDF whose page tree has no
    pages."""
    resources = resources or f"<< /ColorSpace << {GOLD_CS} >> >>"
    n = len(contents)
    medias = list(media) if media and isinstance(media[0], (tuple, list)) else [media] * n
    extra = extra or {}
    kids = " ".join(f"{3 + 2 * i} 0 R" for i in range(n))
    objs: list[bytes] = [b"<< /Type /Catalog /Pages 2 0 R >>", f"<< /Type /Pages /Kids [{kids}] /Count {n} >>".encode()]
    for i, content in enumerate(contents):
        objs.append(f"<< /Type /Page /Parent 2 0 R /MediaBox [{' '.join(map(str, medias[i]))}] "
                    f"/Contents {4 + 2 * i} 0 R /Resources {resources} {extra.get(i + 1, '')} >>".encode())
        objs.append(stream_object(content.encode("latin-1")))
    return write_objects(path, objs)


def stream_object(data: bytes, entries: str = "") -> bytes:
    """The body of a stream object: its dictionary (``entries`` + /Length) and ``data``."""
    return f"<< {entries} /Length {len(data)} >>\nstream\n".encode() + data + b"\nendstream"


def write_objects(path: Path, objs: list[bytes]) -> Path:
    """A PDF 1.7 file of the objects ``objs`` (bodies, numbered from 1; object 1 is the catalog),
    with a classic xref table and trailer."""
    out = bytearray(b"%PDF-1.7\n")
    offsets = []
    for i, body in enumerate(objs, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objs) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += f"trailer\n<< /Size {len(objs) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    path.write_bytes(bytes(out))
    return path


def letter_pdf(path: Path, n_pages: int) -> Path:
    """``n_pages`` Letter pages, each with gold, cyan and black."""
    return write_pages_pdf(path, [page_content(i + 1) for i in range(n_pages)])

"""Floating-point evaluation of a CMYK output profile's device → PCS tag, without LittleCMS.

Pillow's ImageCms runs LittleCMS at 8 bits per channel (docs/model.md §4.1): CMYK is quantised to
1/255 on the way in and CIELAB to 100/255 L*, 1 a*/b* on the way out. This module reads the profile's
AToB tag itself (plain ``struct``) and evaluates it in float32 so the only error left is the
profile's own:

    pcs      = B(matrix(M(CLUT(A(cmyk)))))          ICC.1:2010 lutAtoBType 'mAB '
    pcs      = output(CLUT(input(cmyk)))            lut16Type 'mft2', lut8Type 'mft1'
    lab_d50  = decode(pcs)                          PCS encoding of the tag type (table below)
    xyz_abs  = xyz_rel · wtpt / D50                 ICC-absolute colorimetric, per channel

| notation | meaning | type, range |
|---|---|---|
| cmyk | process coverage, fractions | float (…, 4), [0, 1] (clipped; NaN → NaN out) |
| A, B, M, input, output | per-channel 1-D curves: ``curv`` table / gamma, ``para`` types 0–4 | [0, 1] → [0, 1] |
| CLUT | n-D grid, first input varies slowest; multilinear (2^n corners) | [0, 1]^n → [0, 1]^3 |
| matrix | 3×3 + offset, s15Fixed16 (mAB only; lut16's matrix only applies to XYZ input) | |
| wtpt | media white, PCS-relative XYZ (the 'wtpt' tag) | (3,) float64 |
| D50 | ICC PCS illuminant 0.9642, 1, 0.8249 (as LittleCMS's cmsD50_XYZ) | (3,) |

PCS encodings of the normalised tag output v ∈ [0, 1] (v = code / 65535, or / 255 for mft1):

| tag type | PCS Lab | PCS XYZ | reference |
|---|---|---|---|
| mft2 | L = 100·v·k, a = 255·v·k − 128, k = 65535/65280 (legacy: 0xFF00 = 100) | X = v·65535/32768 | lut16Type |
| mft1 | L = 100·v, a = 255·v − 128 | as mft2 | lut8Type |
| mAB  | L = 100·v, a = 255·v − 128 (v4, 0xFFFF = 100) | as mft2 | PCS encodings, §6.3 |

The legacy encoding is a property of the tag type, not of the profile version: an mft2 tag in a v4
profile is still legacy-encoded (LittleCMS does the same: it adds its V2→V4 stage only for lut16).

Intents: ``relative`` is the tag's own media-relative colorimetry (paper = L* 100); ``absolute``
scales XYZ by wtpt / D50 per channel, the ICC's "wrong von Kries" translation between media-relative
and ICC-absolute colorimetry (ICC.1:2010 §6.3, Annex D). The tag read is AToB1 for both, falling
back to AToB0 when AToB1 is absent (as LittleCMS's ``Device2PCS16`` table does). For a v4 profile
wtpt is already the chromatically adapted media white (mediaWhitePointTag) and the ``chad`` tag is
not part of the absolute-colorimetric computation; LittleCMS (adaptation state 1, its default)
reads it the same way, so ``chad`` is not used here either.

ArgyllCMS's private ``arts`` tag records the cone-space (Bradford) matrix colprof used to turn the
measurements into the media-relative table; LittleCMS ignores it ("TODO: Add support for ArgyllArts
tag", cmscnvrt.c). ``absolute_method="arts"`` undoes the relative table with that transform instead
of the ICC per-channel XYZ scaling; on the shipped profiles it halves the error against the measured
patches (benchmarks/color_accuracy.py). The default stays "icc": it is what the standard defines and
what every ICC CMM computes, so proofs agree with other software.

Interpolation: multilinear over the 2^n corners of the CLUT cell (default), or LittleCMS's scheme
(tetrahedral in the last three inputs, linear in the ones before, cmsintrp.c). Measured on the 1617
FOGRA39L patches, multilinear is closer to the measurements (ΔE00 mean 0.145 against 0.160), as
expected for a table ArgyllCMS fits under a multilinear model.

Speed: the curves-CLUT-curves core runs in one fused numba kernel when numba is importable
(``engine="numba"``; parallel over pixels), otherwise in vectorised numpy (``engine="numpy"``,
chunks in a thread pool: numpy releases the GIL). Both give the same numbers to float32 rounding
(tests/test_clut.py). Input is processed in chunks (``CHUNK_PX``, ``CHUNK_PX_NUMPY``), so memory
stays bounded for any page size: beyond the output, ≈ 50 MB per numpy worker and nothing for numba.

The spot-free pixels of a streamed proof go from the job's integer samples straight to display code
values (``cmyk_to_display_codes``): by default through a device link, the whole chain sampled once
on a 25⁴ grid and interpolated (``device_link``; ΔE00 to the exact chain 0.02 mean, ≤ 0.35 tested;
docs/model.md §4.4), or per pixel (``precision="exact"``).
"""

from __future__ import annotations

import hashlib
import os
import struct
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from inkproof.errors import DeviceError, ProfileError

Intent = Literal["absolute", "relative"]
Interpolation = Literal["multilinear", "tetrahedral"]
AbsoluteMethod = Literal["icc", "arts"]
Engine = Literal["auto", "numba", "numpy"]
_INTENTS = ("absolute", "relative")
_ABSOLUTE_METHODS = ("icc", "arts")

#: ICC PCS illuminant D50 (profile header), the values LittleCMS uses (cmsD50X/Y/Z).
XYZ_D50 = np.array([0.9642, 1.0, 0.8249], np.float64)
#: Pixels per chunk for the numba engine: it needs no temporaries, so chunks only bound the Python
#: overhead (an A4 page at 300 dpi is 9 chunks; peak memory is the output array alone).
CHUNK_PX = 1 << 20
#: Pixels per chunk for the numpy engine, each in its own thread: its temporaries are ≈ 200 bytes
#: per pixel (16 corner weights and gathers), so 256 kpx is ≈ 50 MB per worker; measured on an A4
#: page this is also faster than 1 Mpx chunks (4.6 → 5.8 Mpx/s, the gathers stay in cache).
CHUNK_PX_NUMPY = 1 << 18
#: Largest CLUT we accept (nodes × outputs). A 33^4 grid × 3 is 3.6 M; a corrupt grid count
#: of 255 would ask for 4·10^9 and must be a one-line error, not a MemoryError.
_MAX_CLUT_ENTRIES = 1 << 26
#: Tags tried for each intent, in order (ICC.1:2010 Table 25: AToB1 colorimetric, else AToB0).
_TAGS_FOR_INTENT = {"relative": ("A2B1", "A2B0"), "absolute": ("A2B1", "A2B0")}

# CIE 15:2004 CIELAB constants (exact rationals, as LittleCMS uses them).
_EPS = 216.0 / 24389.0
_KAPPA = 24389.0 / 27.0


# ----------------------------------------------------------------------------------------------
# Parsing


class _Bytes:
    """Bounds-checked big-endian reads from one tag, every failure a one-line ProfileError."""

    def __init__(self, data: bytes, where: str, path):
        self.data, self.where, self.path = data, where, path

    def need(self, off: int, n: int) -> None:
        if off < 0 or n < 0 or off + n > len(self.data):
            raise ProfileError(f"{self.where} is truncated (needs bytes {off}–{off + n}, has {len(self.data)})",
                               self.path)

    def unpack(self, fmt: str, off: int):
        self.need(off, struct.calcsize(fmt))
        return struct.unpack_from(fmt, self.data, off)

    def array(self, dtype: str, off: int, count: int) -> np.ndarray:
        size = np.dtype(dtype).itemsize * count
        self.need(off, size)
        return np.frombuffer(self.data, dtype, count, off)

    def fail(self, message: str):
        raise ProfileError(f"{self.where}: {message}", self.path)


@dataclass(frozen=True, eq=False)
class Curve:
    """One 1-D curve, [0, 1] → [0, 1]: ``identity``, ``gamma`` (curv with one entry), ``table``
    (curv / lut16 / lut8 table, linear interpolation between equally spaced entries) or ``para``
    (ICC.1:2010 parametricCurveType, function types 0–4; output clipped to [0, 1])."""

    kind: Literal["identity", "gamma", "table", "para"]
    table: np.ndarray | None = None  # float32 (n,) for "table"
    params: tuple[float, ...] = ()   # gamma: (g,); para: (g, a, b, c, d, e, f) completed with defaults
    function_type: int = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.clip(x, 0.0, 1.0)
        if self.kind == "identity":
            return x
        if self.kind == "table":
            return _table_interp(self.table, x)
        if self.kind == "gamma":
            return np.power(x, np.float32(self.params[0]))
        g, a, b, c, d, e, f = (np.float32(p) for p in self.params)
        t = self.function_type
        base = np.maximum(a * x + b, 0.0)
        powed = np.power(base, g)
        if t == 0:
            y = np.power(x, g)
        elif t == 1:   # Y = (aX + b)^g for X ≥ −b/a, else 0
            y = np.where(x >= -b / a, powed, 0.0)
        elif t == 2:   # Y = (aX + b)^g + c for X ≥ −b/a, else c
            y = np.where(x >= -b / a, powed + c, c)
        elif t == 3:   # Y = (aX + b)^g for X ≥ d, else cX
            y = np.where(x >= d, powed, c * x)
        else:          # Y = (aX + b)^g + e for X ≥ d, else cX + f
            y = np.where(x >= d, powed + e, c * x + f)
        return np.clip(y, 0.0, 1.0).astype(np.float32)

    def as_table(self) -> np.ndarray | None:
        """The curve as a table the fused kernel can use exactly, or None (analytic curves)."""
        if self.kind == "identity":
            return np.array([0.0, 1.0], np.float32)
        if self.kind == "table":
            return self.table
        return None


def _table_interp(table: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation in a table of equally spaced samples over [0, 1] (x already clipped)."""
    n = table.shape[0]
    pos = x * np.float32(n - 1)
    i = np.minimum(pos.astype(np.int32), n - 2)
    f = pos - i.astype(np.float32)  # float32 − int32 would promote to float64
    lo = table[i]
    return lo + f * (table[i + 1] - lo)


_PARA_COUNTS = {0: 1, 1: 3, 2: 4, 3: 5, 4: 7}


def _read_curve(r: _Bytes, off: int) -> tuple[Curve, int]:
    """One 'curv' or 'para' element at ``off``; returns it and its size in bytes (unpadded)."""
    (sig,) = r.unpack(">4s", off)
    if sig == b"curv":
        (n,) = r.unpack(">I", off + 8)
        if n == 0:
            return Curve("identity"), 12
        if n == 1:
            (g,) = r.unpack(">H", off + 12)
            return Curve("gamma", params=(g / 256.0,)), 14          # u8Fixed8Number
        values = r.array(">u2", off + 12, n).astype(np.float32) / np.float32(65535.0)
        return Curve("table", values), 12 + 2 * n
    if sig == b"para":
        (ftype,) = r.unpack(">H", off + 8)
        if ftype not in _PARA_COUNTS:
            r.fail(f"parametric curve function type {ftype} is not defined (0–4)")
        count = _PARA_COUNTS[ftype]
        raw = [v / 65536.0 for v in r.unpack(f">{count}i", off + 12)]  # s15Fixed16Number
        # (g, a, b, c, d, e, f) in the order the spec stores them; type 0 is X^g (a = 1, rest 0)
        params = [raw[0], 1.0, 0.0, 0.0, 0.0, 0.0, 0.0] if ftype == 0 else raw + [0.0] * (7 - count)
        if ftype in (1, 2) and params[1] == 0.0:
            r.fail("parametric curve has a = 0 (the threshold −b/a is undefined)")
        return Curve("para", params=tuple(params), function_type=ftype), 12 + 4 * count
    r.fail(f"curve element type {sig.decode('latin-1')!r} is not supported (curv, para)")


@dataclass(frozen=True, eq=False)
class Lut:
    """One parsed AToB tag: A curves → CLUT → (M curves → matrix →) B curves, then PCS decoding."""

    tag: str                                   # "A2B1" or "A2B0"
    type_sig: str                              # "mft2", "mft1", "mAB "
    a_curves: tuple[Curve, ...]
    grid: tuple[int, ...]
    clut: np.ndarray                           # float32 (prod(grid), n_out), normalised [0, 1]
    m_curves: tuple[Curve, ...] | None
    matrix: np.ndarray | None                  # float32 (3, 4): 3×3 and offset column
    b_curves: tuple[Curve, ...]
    strides: np.ndarray = field(init=False)

    def __post_init__(self):
        strides = np.ones(len(self.grid), np.int64)
        for k in range(len(self.grid) - 2, -1, -1):
            strides[k] = strides[k + 1] * self.grid[k + 1]
        object.__setattr__(self, "strides", strides)

    @property
    def pcs_scale(self) -> float:
        """k in the PCS decoding table of the module docstring: 65535/65280 for the legacy lut16
        Lab encoding, 1 otherwise."""
        return 65535.0 / 65280.0 if self.type_sig == "mft2" else 1.0

    @cached_property
    def packed_a(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A curves as (tables, lengths) for the numba kernel, None if any is analytic."""
        return _pack_tables(self.a_curves)

    @cached_property
    def packed_b(self) -> tuple[np.ndarray, np.ndarray] | None:
        return _pack_tables(self.b_curves)


def _read_lut16_or_8(r: _Bytes, tag: str, sig: bytes, n_in_expected: int) -> Lut:
    n_in, n_out, g = r.unpack(">BBB", 8)
    _check_channels(r, n_in, n_out, n_in_expected)
    if g < 2:
        r.fail(f"CLUT has {g} grid points (at least 2 needed)")
    entries = g ** n_in * n_out
    if entries > _MAX_CLUT_ENTRIES:
        r.fail(f"CLUT of {g}^{n_in} × {n_out} entries is implausibly large")
    if sig == b"mft2":
        n_in_ent, n_out_ent = r.unpack(">HH", 48)
        if not (2 <= n_in_ent <= 4096 and 2 <= n_out_ent <= 4096):
            r.fail(f"lut16 table sizes {n_in_ent}/{n_out_ent} are outside 2–4096 (lut16Type)")
        dtype, top, off = ">u2", 65535.0, 52
    else:
        n_in_ent = n_out_ent = 256
        dtype, top, off = "u1", 255.0, 48
    size = np.dtype(dtype).itemsize
    inp = r.array(dtype, off, n_in * n_in_ent).reshape(n_in, n_in_ent)
    off += size * n_in * n_in_ent
    clut = r.array(dtype, off, entries).reshape(-1, n_out)
    off += size * entries
    out = r.array(dtype, off, n_out * n_out_ent).reshape(n_out, n_out_ent)
    scale = np.float32(1.0 / top)
    # The lut16/lut8 matrix is applied only when the input space is XYZ (lut8Type, lut16Type);
    # for CMYK input it is not part of the transform, so it is not read.
    return Lut(tag, sig.decode("latin-1"),
               tuple(Curve("table", row.astype(np.float32) * scale) for row in inp),
               (g,) * n_in, np.ascontiguousarray(clut, np.float32) * scale, None, None,
               tuple(Curve("table", row.astype(np.float32) * scale) for row in out))


def _read_curves(r: _Bytes, off: int, n: int) -> tuple[Curve, ...]:
    curves = []
    for _ in range(n):
        c, size = _read_curve(r, off)
        curves.append(c)
        off += (size + 3) & ~3  # each element starts on a 4-byte boundary (lutAtoBType)
    return tuple(curves)


def _read_lut_atob(r: _Bytes, tag: str, n_in_expected: int) -> Lut:
    n_in, n_out = r.unpack(">BB", 8)
    _check_channels(r, n_in, n_out, n_in_expected)
    off_b, off_matrix, off_m, off_clut, off_a = r.unpack(">5I", 12)
    if not off_b:
        r.fail("lutAtoBType without B curves (they are required)")
    if not (off_clut and off_a):
        r.fail("lutAtoBType without CLUT/A curves cannot map 4 device channels to the 3-channel PCS")
    b_curves = _read_curves(r, off_b, n_out)
    a_curves = _read_curves(r, off_a, n_in)
    grid = tuple(int(v) for v in r.unpack(f">{n_in}B", off_clut))
    (precision,) = r.unpack(">B", off_clut + 16)
    if any(g < 2 for g in grid):
        r.fail(f"CLUT grid {grid} has a dimension with fewer than 2 points")
    if precision not in (1, 2):
        r.fail(f"CLUT precision {precision} bytes is not defined (1 or 2)")
    entries = int(np.prod(grid)) * n_out
    if entries > _MAX_CLUT_ENTRIES:
        r.fail(f"CLUT of {'×'.join(map(str, grid))} × {n_out} entries is implausibly large")
    dtype, top = (">u2", 65535.0) if precision == 2 else ("u1", 255.0)
    clut = r.array(dtype, off_clut + 20, entries).reshape(-1, n_out).astype(np.float32) / np.float32(top)
    m_curves = matrix = None
    if off_m or off_matrix:
        if not (off_m and off_matrix):
            r.fail("lutAtoBType has M curves without a matrix or a matrix without M curves")
        m_curves = _read_curves(r, off_m, n_out)
        e = np.array(r.unpack(">12i", off_matrix), np.float64) / 65536.0
        matrix = np.concatenate([e[:9].reshape(3, 3), e[9:, None]], 1).astype(np.float32)
    return Lut(tag, "mAB ", a_curves, grid, np.ascontiguousarray(clut), m_curves, matrix, b_curves)


def _check_channels(r: _Bytes, n_in: int, n_out: int, n_in_expected: int) -> None:
    if n_in != n_in_expected:
        r.fail(f"has {n_in} input channels, the profile's CMYK colour space needs {n_in_expected}")
    if n_out != 3:
        r.fail(f"has {n_out} output channels, the PCS needs 3")


# ----------------------------------------------------------------------------------------------
# Interpolation


def _clut_multilinear(lut: Lut, x: np.ndarray) -> np.ndarray:
    """Multilinear interpolation in the n-D CLUT: the 2^n corners of each cell, weights the products
    of (1 − f_k) or f_k. x: (n, n_in) float32 in [0, 1] → (n, n_out) float32."""
    grid = np.array(lut.grid, np.float32)
    pos = x * (grid - 1.0)
    i0 = np.minimum(pos.astype(np.int32), np.array(lut.grid, np.int32) - 2)
    f = pos - i0.astype(np.float32)
    base = _flat_index(i0, lut.strides)
    # (weight, offset) of every corner, built one input at a time: 2 + 4 + … + 2^n products
    corners: list[tuple[np.ndarray | None, int]] = [(None, 0)]
    for k in range(x.shape[1]):
        fk = np.ascontiguousarray(f[:, k])
        gk = np.float32(1.0) - fk
        step = int(lut.strides[k])
        corners = ([(gk if w is None else w * gk, o) for w, o in corners]
                   + [(fk if w is None else w * fk, o + step) for w, o in corners])
    out = np.zeros((x.shape[0], lut.clut.shape[1]), np.float32)
    for w, offset in corners:
        out += w[:, None] * np.take(lut.clut, base + np.int32(offset), axis=0)
    return out


def _flat_index(i0: np.ndarray, strides: np.ndarray) -> np.ndarray:
    """Row of the CLUT node at grid index i0 (n, n_in) int32: first input varies slowest."""
    base = i0[:, 0] * np.int32(strides[0])
    for k in range(1, i0.shape[1]):
        base += i0[:, k] * np.int32(strides[k])
    return base


def _clut_tetrahedral(lut: Lut, x: np.ndarray) -> np.ndarray:
    """LittleCMS's interpolation: tetrahedral (Kuhn simplex: sort the fractions, walk the cell's
    diagonal) in the last three inputs, linear in each input before them (cmsintrp.c Eval4Inputs …
    Eval15Inputs recurse on the first input). Fewer than 3 inputs: multilinear, as LittleCMS."""
    n_in = x.shape[1]
    if n_in < 3:
        return _clut_multilinear(lut, x)
    grid = np.array(lut.grid, np.float32)
    pos = x * (grid - 1.0)
    i0 = np.minimum(pos.astype(np.int32), np.array(lut.grid, np.int32) - 2)
    f = pos - i0.astype(np.float32)
    strides = lut.strides.astype(np.int32)
    base = _flat_index(i0, lut.strides)
    lead = n_in - 3
    order = np.argsort(-f[:, lead:], axis=1, kind="stable")          # largest fraction first
    fs = np.take_along_axis(f[:, lead:], order, axis=1)
    steps = strides[lead:][order]                                    # stride of each walk step
    fs_next = np.concatenate([fs[:, 1:], np.zeros_like(fs[:, :1])], axis=1)
    out = np.zeros((x.shape[0], lut.clut.shape[1]), np.float32)
    for corner in range(1 << lead):
        offset = 0
        w = np.ones(x.shape[0], np.float32)
        for k in range(lead):
            upper = (corner >> (lead - 1 - k)) & 1
            offset += upper * int(strides[k])
            w = w * (f[:, k] if upper else 1.0 - f[:, k])
        idx = base + offset
        acc = (1.0 - fs[:, :1]) * np.take(lut.clut, idx, axis=0)
        for j in range(3):
            idx = idx + steps[:, j]
            acc += (fs[:, j:j + 1] - fs_next[:, j:j + 1]) * np.take(lut.clut, idx, axis=0)
        out += w[:, None] * acc
    return out


_INTERPOLATORS = {"multilinear": _clut_multilinear, "tetrahedral": _clut_tetrahedral}


def _core_numpy(lut: Lut, x: np.ndarray, interpolation: str = "multilinear") -> np.ndarray:
    """A curves → CLUT → (M → matrix →) B curves in numpy. x (n, n_in) float32 → (n, 3) in [0, 1]."""
    x = np.stack([c(x[:, k]) for k, c in enumerate(lut.a_curves)], axis=1)
    y = _INTERPOLATORS[interpolation](lut, x)
    return _after_clut(lut, y)


def _after_clut(lut: Lut, y: np.ndarray) -> np.ndarray:
    if lut.m_curves is not None:
        y = np.stack([c(y[:, k]) for k, c in enumerate(lut.m_curves)], axis=1)
        y = y @ lut.matrix[:, :3].T + lut.matrix[:, 3]
    return np.stack([c(y[:, k]) for k, c in enumerate(lut.b_curves)], axis=1)


# --- optional numba kernel: the same arithmetic, fused per pixel ------------------------------
#
# ``_kernel`` is plain Python at module level; ``_numba_kernel`` compiles it on first use (numba is
# imported only then) with ``cache=True``, so later processes load the machine code from
# __pycache__ instead of compiling for ~5 s. Numba caches module-level functions only, not closures,
# hence the steps the kernels share (``_cell``, ``_clut_sum``, ``_b_curves``) are module-level too,
# rebound to inlined numba functions, and ``_prange`` to ``numba.prange``, before compiling (numba
# resolves globals when it compiles). Inlined, each kernel runs the same float32 operations in the
# same order as when they were written out in it: the same bits.

_NUMBA_STATE: dict = {}
_NUMBA_LOCK = threading.Lock()
_prange = range
#: Pixels per numba work item: one scratch allocation per block, not per pixel.
_NUMBA_BLOCK = 4096
_F32_EPS = np.float32(_EPS)
_F32_KAPPA = np.float32(_KAPPA)
#: f(t) = t^(1/3) exactly when f > 6/29, i.e. t > ε (CIE 15:2004).
_F32_KNEE = np.float32(6.0 / 29.0)
_F32_WHITE = XYZ_D50.astype(np.float32)
_F32_XYZ_FROM_U1F15 = np.float32(65535.0 / 32768.0)


def numba_available() -> bool:
    """True if numba can be imported (the fast engine); the numpy engine is always available."""
    return _numba_kernel() is not None


def _numba_kernel():
    global _prange, _cell, _clut_sum, _b_curves, _code
    with _NUMBA_LOCK:
        if "kernel" not in _NUMBA_STATE:
            try:
                import numba
            except ImportError:
                _NUMBA_STATE["kernel"] = None
            else:
                _prange = numba.prange
                inline = numba.njit(inline="always", cache=True)
                _cell, _clut_sum, _b_curves, _code = inline(_cell), inline(_clut_sum), inline(_b_curves), inline(_code)
                _NUMBA_STATE["kernel"] = numba.njit(parallel=True, cache=True)(_kernel)
        return _NUMBA_STATE["kernel"]


def _compiled(name: str, function):
    """``function`` (a module-level kernel) compiled by numba on first use, once per process; None
    without numba. After ``_numba_kernel``, so ``_prange`` and the shared steps are numba's."""
    have_numba = _numba_kernel() is not None  # takes _NUMBA_LOCK itself (and rebinds the globals)
    with _NUMBA_LOCK:
        if name not in _NUMBA_STATE:
            if not have_numba:
                _NUMBA_STATE[name] = None
            else:
                import numba
                _NUMBA_STATE[name] = numba.njit(parallel=True, cache=True)(function)
        return _NUMBA_STATE[name]


def _cell(t, k, a_tab, a_len, grid):
    """Input ``k`` at coverage ``t`` (clipped to [0, 1]) through its tabulated A curve
    (``_table_interp``) into the CLUT grid: (fraction in the cell, float32; the cell's lower node)."""
    t = min(max(t, np.float32(0.0)), np.float32(1.0))
    size = a_len[k]
    pos = t * np.float32(size - 1)
    i = min(np.int64(pos), size - 2)
    lo = a_tab[k, i]
    t = lo + (pos - np.float32(i)) * (a_tab[k, i + 1] - lo)
    pos = t * np.float32(grid[k] - 1)
    i = min(np.int64(pos), grid[k] - 2)
    return pos - np.float32(i), i


def _clut_sum(fr, base, n_in, strides, clut, w, off):
    """Multilinear CLUT output (3 float32) of the cell at flat node ``base`` with fractions ``fr``:
    corner c — its bits, most significant first, pick the lower (0) or upper (1) node of inputs
    0, 1, … — has weight ((g0 · g1) · g2) · …, g_k = 1 − fr[k] or fr[k], built input by input into
    the scratch ``w``, ``off`` (2^n_in long) and summed in corner order (``_clut_multilinear``)."""
    one = np.float32(1.0)
    w[0] = one - fr[0]
    w[1] = fr[0]
    off[0] = base
    off[1] = base + strides[0]
    count = 2
    for k in range(1, n_in):
        for j in range(count - 1, -1, -1):
            wj = w[j]
            oj = off[j]
            w[2 * j + 1] = wj * fr[k]
            w[2 * j] = wj * (one - fr[k])
            off[2 * j + 1] = oj + strides[k]
            off[2 * j] = oj
        count *= 2
    acc0 = acc1 = acc2 = np.float32(0.0)
    for c in range(1 << n_in):
        acc0 += w[c] * clut[off[c], 0]
        acc1 += w[c] * clut[off[c], 1]
        acc2 += w[c] * clut[off[c], 2]
    return acc0, acc1, acc2


def _code(x, o, thresholds, code_start):
    """Output code of display-linear ``x`` in channel ``o``: clamp_highlights' negative → 0, then the
    number of ``thresholds[o]`` ≤ x — from the count below x's cell of [0, 1] (``code_start``), stepped
    up (``_code_search``'s tables; the last threshold column is +inf)."""
    one = np.float32(1.0)
    x = max(x, np.float32(0.0))
    n_cells = code_start.shape[1]
    cell = n_cells - 1 if x >= one else np.int64(x * np.float32(n_cells))
    code = code_start[o, cell]
    code += np.int64(thresholds[o, code] <= x)    # branch-free: ≤ 1 boundary per cell at 8 bits
    while thresholds[o, code] <= x:
        code += 1
    return code


def _b_curves(v, b_tab, b_len):
    """The three tabulated B curves on ``v`` (3 float32, clipped to [0, 1]) in place."""
    for o in range(3):
        t = min(max(v[o], np.float32(0.0)), np.float32(1.0))
        size = b_len[o]
        pos = t * np.float32(size - 1)
        i = min(np.int64(pos), size - 2)
        lo = b_tab[o, i]
        v[o] = lo + (pos - np.float32(i)) * (b_tab[o, i + 1] - lo)


def _kernel(x, a_tab, a_len, clut, grid, strides, b_tab, b_len, mode, pcs_scale, absolute, m, out):
    """Per pixel: clip, A table curves, multilinear CLUT, then by ``mode`` — 0: stop (raw CLUT
    output); 1: B table curves + Lab PCS decode; 2: B table curves + XYZ PCS decode — and in modes
    1 and 2 relative CIELAB, or absolute (XYZ times m) when ``absolute``. NaN in → NaN out.
    The arithmetic of _table_interp, _clut_multilinear, _pcs_to_lab_relative, lab_to_xyz_d50 and
    xyz_d50_to_lab, in float32; for a diagonal m the cube-root branch uses f(s·t) = s^(1/3)·f(t)."""
    zero = np.float32(0.0)
    n, n_in = x.shape
    diagonal = (m[0, 1] == 0 and m[0, 2] == 0 and m[1, 0] == 0 and m[1, 2] == 0
                and m[2, 0] == 0 and m[2, 1] == 0)
    s3 = np.empty(3, np.float32)
    for o in range(3):
        s3[o] = np.cbrt(m[o, o])
    n_blocks = (n + _NUMBA_BLOCK - 1) // _NUMBA_BLOCK
    for blk in _prange(n_blocks):
        fr = np.empty(8, np.float32)   # fractions in the CLUT cell (n_in ≤ 8, checked by the caller)
        w = np.empty(256, np.float32)  # corner weights and offsets (2^n_in)
        off = np.empty(256, np.int64)
        v = np.empty(3, np.float32)    # CLUT output, then B curves' output
        f = np.empty(3, np.float32)    # CIELAB f(X/Xn), f(Y/Yn), f(Z/Zn)
        xyz = np.empty(3, np.float32)
        for p in range(blk * _NUMBA_BLOCK, min(n, (blk + 1) * _NUMBA_BLOCK)):
            nan = False
            base = 0
            for k in range(n_in):
                t = x[p, k]
                if t != t:
                    nan = True
                    t = zero
                fr[k], i = _cell(t, k, a_tab, a_len, grid)
                base += i * strides[k]
            if nan:
                out[p, 0] = out[p, 1] = out[p, 2] = np.nan
                continue
            acc0, acc1, acc2 = _clut_sum(fr, base, n_in, strides, clut, w, off)
            if mode == 0:
                out[p, 0], out[p, 1], out[p, 2] = acc0, acc1, acc2
                continue
            v[0], v[1], v[2] = acc0, acc1, acc2
            _b_curves(v, b_tab, b_len)
            if mode == 1:
                lab_l = v[0] * (pcs_scale * np.float32(100.0))
                lab_a = v[1] * (pcs_scale * np.float32(255.0)) - np.float32(128.0)
                lab_b = v[2] * (pcs_scale * np.float32(255.0)) - np.float32(128.0)
                if not absolute:
                    out[p, 0], out[p, 1], out[p, 2] = lab_l, lab_a, lab_b
                    continue
                f[1] = (lab_l + np.float32(16.0)) / np.float32(116.0)
                f[0] = f[1] + lab_a / np.float32(500.0)
                f[2] = f[1] - lab_b / np.float32(200.0)
                for o in range(3):
                    fo = f[o]
                    if diagonal and fo > _F32_KNEE and s3[o] * fo > _F32_KNEE:
                        f[o] = s3[o] * fo  # both on the cube-root branch: f(s·t) = s^(1/3)·f(t)
                        continue
                    cube = fo * fo * fo
                    t = cube if cube > _F32_EPS else (np.float32(116.0) * fo - np.float32(16.0)) / _F32_KAPPA
                    if diagonal:
                        r = t * m[o, o]
                        f[o] = np.cbrt(r) if r > _F32_EPS else (_F32_KAPPA * r + np.float32(16.0)) / np.float32(116.0)
                    else:
                        xyz[o] = t * _F32_WHITE[o]
                if diagonal:
                    out[p, 0] = np.float32(116.0) * f[1] - np.float32(16.0)
                    out[p, 1] = np.float32(500.0) * (f[0] - f[1])
                    out[p, 2] = np.float32(200.0) * (f[1] - f[2])
                    continue
            else:
                for o in range(3):
                    xyz[o] = v[o] * _F32_XYZ_FROM_U1F15
            if absolute:
                x0, x1, x2 = xyz[0], xyz[1], xyz[2]
                for o in range(3):
                    xyz[o] = m[o, 0] * x0 + m[o, 1] * x1 + m[o, 2] * x2
            for o in range(3):
                r = xyz[o] / _F32_WHITE[o]
                f[o] = np.cbrt(r) if r > _F32_EPS else (_F32_KAPPA * r + np.float32(16.0)) / np.float32(116.0)
            out[p, 0] = np.float32(116.0) * f[1] - np.float32(16.0)
            out[p, 1] = np.float32(500.0) * (f[0] - f[1])
            out[p, 2] = np.float32(200.0) * (f[1] - f[2])


def _pack_tables(curves) -> tuple[np.ndarray, np.ndarray] | None:
    tables = [c.as_table() for c in curves]
    if any(t is None for t in tables):
        return None
    width = max(t.shape[0] for t in tables)
    packed = np.zeros((len(tables), width), np.float32)
    for k, t in enumerate(tables):
        packed[k, : t.shape[0]] = t
    return packed, np.array([t.shape[0] for t in tables], np.int64)


# ----------------------------------------------------------------------------------------------
# PCS


def _pcs_to_lab_relative(lut: Lut, pcs_is_lab: bool, v: np.ndarray) -> np.ndarray:
    """Normalised tag output (n, 3) → media-relative CIELAB D50, float32."""
    s = np.float32(lut.pcs_scale)
    if pcs_is_lab:
        lab = np.empty_like(v)
        lab[:, 0] = v[:, 0] * (s * np.float32(100.0))
        lab[:, 1:] = v[:, 1:] * (s * np.float32(255.0)) - np.float32(128.0)
        return lab
    xyz = v * np.float32(65535.0 / 32768.0)   # u1Fixed15Number: 0x8000 = 1.0
    return xyz_d50_to_lab(xyz)


def lab_to_xyz_d50(lab_d50: np.ndarray) -> np.ndarray:
    """CIELAB D50 → XYZ D50 (Y white = 1), float32, CIE 15:2004 with the ICC D50 white.
    Domain: L* any (0–100 meaningful); Range: XYZ, unbounded. Same formulae as icc.lab_to_xyz.
    Large arrays run in a numba kernel (the same float32 operations in the same order, so the same
    bits: tests/test_clut.py)."""
    lab = np.asarray(lab_d50, np.float32)
    kernel = _colour_kernel_for(lab)
    if kernel is not None:
        return _run_colour_kernel(kernel, lab, 0, None)
    fy = (lab[..., 0] + np.float32(16.0)) / np.float32(116.0)
    fx = fy + lab[..., 1] / np.float32(500.0)
    fz = fy - lab[..., 2] / np.float32(200.0)
    f = np.stack([fx, fy, fz], axis=-1)
    cube = f * f * f
    lin = (np.float32(116.0) * f - np.float32(16.0)) / np.float32(_KAPPA)
    return np.where(cube > np.float32(_EPS), cube, lin) * XYZ_D50.astype(np.float32)


def xyz_d50_to_lab(xyz_d50: np.ndarray) -> np.ndarray:
    """XYZ D50 (Y white = 1) → CIELAB D50, float32 (CIE 15:2004, ICC D50 white). numpy only: numba's
    cube root differs from numpy's in the last bit, and a pixel's result must not depend on the size
    of the array it is converted in (the banded proof equals the whole-page one)."""
    r = np.asarray(xyz_d50, np.float32) / XYZ_D50.astype(np.float32)
    f = np.where(r > np.float32(_EPS), np.cbrt(r), (np.float32(_KAPPA) * r + np.float32(16.0)) / np.float32(116.0))
    lab = np.empty_like(f)
    lab[..., 0] = np.float32(116.0) * f[..., 1] - np.float32(16.0)
    lab[..., 1] = np.float32(500.0) * (f[..., 0] - f[..., 1])
    lab[..., 2] = np.float32(200.0) * (f[..., 1] - f[..., 2])
    return lab


def lab_to_display_linear(lab_d50: np.ndarray, display_from_xyz: np.ndarray) -> np.ndarray:
    """CIELAB D50 (..., 3) → display linear RGB (..., 3) float32, unbounded: ``lab_to_xyz_d50`` then the
    3×3 ``display_from_xyz`` (XYZ D50 → display linear), the product summed left to right in float32,
    (m₀·X + m₁·Y) + m₂·Z. Large arrays in one numba pass with the same operations, so the result of a
    pixel does not depend on the size of the array (not BLAS, whose rounding depends on it)."""
    lab = np.asarray(lab_d50, np.float32)
    m = np.ascontiguousarray(display_from_xyz, np.float32)
    kernel = _colour_kernel_for(lab)
    if kernel is not None:
        return _run_colour_kernel(kernel, lab, 2, m)
    xyz = lab_to_xyz_d50(lab)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    return np.stack([(m[o, 0] * x + m[o, 1] * y) + m[o, 2] * z for o in range(3)], axis=-1)


#: Smallest array (pixels) the colour conversions hand to numba: below it numpy's few passes cost
#: less than a parallel launch.
_COLOUR_KERNEL_MIN_PX = 1 << 15


def _colour_kernel_for(values: np.ndarray):
    if values.ndim == 0 or values.shape[-1] != 3 or values.size < 3 * _COLOUR_KERNEL_MIN_PX:
        return None
    return _colour_kernel_compiled()


def _run_colour_kernel(kernel, values: np.ndarray, mode: int, m: np.ndarray | None) -> np.ndarray:
    flat = np.ascontiguousarray(values.reshape(-1, 3))
    out = np.empty_like(flat)
    kernel(flat, mode, np.eye(3, dtype=np.float32) if m is None else m, out)
    return out.reshape(values.shape)


def _colour_kernel_compiled():
    return _compiled("colour", _colour_kernel)


def _colour_kernel(src, mode, m, out):
    """Per pixel: mode 0 CIELAB → XYZ (lab_to_xyz_d50), 2 CIELAB → XYZ → m · XYZ summed left to right
    (lab_to_display_linear); the numpy functions' float32 operations in their order, so the same bits."""
    n = src.shape[0]
    n_blocks = (n + _NUMBA_BLOCK - 1) // _NUMBA_BLOCK
    for blk in _prange(n_blocks):
        f = np.empty(3, np.float32)
        for p in range(blk * _NUMBA_BLOCK, min(n, (blk + 1) * _NUMBA_BLOCK)):
            fy = (src[p, 0] + np.float32(16.0)) / np.float32(116.0)
            f[0] = fy + src[p, 1] / np.float32(500.0)
            f[1] = fy
            f[2] = fy - src[p, 2] / np.float32(200.0)
            for o in range(3):
                fo = f[o]
                cube = fo * fo * fo
                t = cube if cube > _F32_EPS else (np.float32(116.0) * fo - np.float32(16.0)) / _F32_KAPPA
                f[o] = t * _F32_WHITE[o]
            if mode == 0:
                out[p, 0], out[p, 1], out[p, 2] = f[0], f[1], f[2]
            else:
                for o in range(3):
                    out[p, o] = (m[o, 0] * f[0] + m[o, 1] * f[1]) + m[o, 2] * f[2]


def _lab_abs_from_lab_rel(lab: np.ndarray, xyz_matrix: np.ndarray) -> np.ndarray:
    """Relative → absolute CIELAB through XYZ times ``xyz_matrix`` (3×3), float32.

    For a diagonal matrix s (the ICC method) f(s·t) = s^(1/3)·f(t) holds exactly wherever t and s·t
    both lie on the cube-root branch (f > 6/29), so only the darkest colours need the round trip
    through XYZ; the numba kernel does the same."""
    off_diagonal = xyz_matrix - np.diag(np.diag(xyz_matrix))
    if np.count_nonzero(off_diagonal):
        return xyz_d50_to_lab(lab_to_xyz_d50(lab) @ xyz_matrix.T)
    s = np.diag(xyz_matrix).astype(np.float32)
    s3 = np.cbrt(s)
    fy = (lab[:, 0] + np.float32(16.0)) / np.float32(116.0)
    f = np.stack([fy + lab[:, 1] / np.float32(500.0), fy, fy - lab[:, 2] / np.float32(200.0)], axis=1)
    knee = np.float32(6.0 / 29.0)
    slow = ~((f > knee) & (f * s3 > knee))
    res = f * s3
    if slow.any():
        fo = f[slow]
        cube = fo * fo * fo
        t = np.where(cube > np.float32(_EPS), cube, (np.float32(116.0) * fo - np.float32(16.0)) / np.float32(_KAPPA))
        r = t * np.broadcast_to(s, f.shape)[slow]
        res[slow] = np.where(r > np.float32(_EPS), np.cbrt(r),
                             (np.float32(_KAPPA) * r + np.float32(16.0)) / np.float32(116.0))
    out = np.empty_like(lab)
    out[:, 0] = np.float32(116.0) * res[:, 1] - np.float32(16.0)
    out[:, 1] = np.float32(500.0) * (res[:, 0] - res[:, 1])
    out[:, 2] = np.float32(200.0) * (res[:, 1] - res[:, 2])
    return out


# ----------------------------------------------------------------------------------------------
# The transform


class ClutTransform:
    """A CMYK output profile's AToB tags, parsed once, evaluated in float32.

    Build with ``ClutTransform(data)`` or, cached per profile digest, ``ClutTransform.for_profile``.
    State: the header fields, the tag table, the media white (``wtpt``), the ArgyllCMS ``arts``
    matrix if present, and each AToB tag parsed on first use.
    """

    def __init__(self, data: bytes, *, name: str = "profile", path=None):
        self.name = name
        self.path = path
        self.digest = hashlib.sha256(data).hexdigest()[:16]
        hdr = _Bytes(data, "ICC header", path)
        if len(data) < 132:
            hdr.fail(f"profile is {len(data)} bytes, shorter than the 128-byte header and tag count")
        (size,) = hdr.unpack(">I", 0)
        if data[36:40] != b"acsp":
            hdr.fail("no 'acsp' signature at byte 36: not an ICC profile")
        if size > len(data):
            hdr.fail(f"header declares {size} bytes, the data has {len(data)}")
        self.version = f"{data[8]}.{data[9] >> 4}.{data[9] & 15}"
        self.device_class = data[12:16].decode("latin-1")
        self.color_space = data[16:20].decode("latin-1").strip()
        pcs = data[20:24]
        if self.color_space != "CMYK":
            hdr.fail(f"colour space is {self.color_space}, not CMYK")
        if pcs not in (b"Lab ", b"XYZ "):
            hdr.fail(f"PCS is {pcs.decode('latin-1')!r}, not Lab or XYZ")
        self.pcs = pcs.decode("latin-1").strip()
        (count,) = hdr.unpack(">I", 128)
        hdr.need(132, 12 * count)
        tags: dict[str, tuple[int, int]] = {}
        for i in range(count):
            sig, off, n = hdr.unpack(">4sII", 132 + 12 * i)
            if off + n > len(data) or n < 8:
                hdr.fail(f"tag {sig.decode('latin-1')!r} lies outside the profile or is empty "
                         f"(offset {off}, size {n})")
            tags[sig.decode("latin-1")] = (off, n)
        self._data = data
        self._tags = tags
        self.media_white = self._read_xyz("wtpt")
        self.arts = self._read_arts()
        self._luts: dict[str, Lut] = {}
        self._lock = threading.Lock()
        # Parse the colorimetric tag now so a broken profile fails when it is opened.
        self.lut("relative")

    @classmethod
    def for_profile(cls, profile) -> "ClutTransform":
        """The transform for an ``icc.Profile``, built once per profile digest (sha256 of the bytes)."""
        digest = profile.digest
        with _CACHE_LOCK:
            hit = _CACHE.get(digest)
        if hit is not None:
            return hit
        t = cls(profile.data, name=profile.name, path=profile.path)
        with _CACHE_LOCK:
            _CACHE[digest] = t
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.pop(next(iter(_CACHE)))
        return t

    # --- tags
    def _tag_bytes(self, sig: str) -> _Bytes:
        off, n = self._tags[sig]
        return _Bytes(self._data[off:off + n], f"tag {sig}", self.path)

    def _read_xyz(self, sig: str) -> np.ndarray | None:
        if sig not in self._tags:
            return None
        r = self._tag_bytes(sig)
        (type_sig,) = r.unpack(">4s", 0)
        if type_sig != b"XYZ ":
            r.fail(f"type is {type_sig.decode('latin-1')!r}, not 'XYZ '")
        white = np.array(r.unpack(">3i", 8), np.float64) / 65536.0
        if not (white > 0).all():
            r.fail(f"media white {white.round(4).tolist()} is not a positive XYZ")
        return white

    def _read_arts(self) -> np.ndarray | None:
        if "arts" not in self._tags:
            return None
        r = self._tag_bytes("arts")
        (type_sig,) = r.unpack(">4s", 0)
        if type_sig != b"sf32":
            r.fail(f"type is {type_sig.decode('latin-1')!r}, not 'sf32'")
        m = np.array(r.unpack(">9i", 8), np.float64).reshape(3, 3) / 65536.0
        if abs(np.linalg.det(m)) < 1e-6:
            r.fail("matrix is singular")
        return m

    def tag_for(self, intent: Intent) -> str:
        """Which AToB tag ``intent`` reads (AToB1, else AToB0)."""
        _check_option("intent", intent, _INTENTS)
        for sig in _TAGS_FOR_INTENT[intent]:
            if sig in self._tags:
                return sig
        raise ProfileError("profile has no AToB1 or AToB0 tag (device → PCS)", self.path)

    def lut(self, intent: Intent) -> Lut:
        """The parsed AToB tag used for ``intent``."""
        sig = self.tag_for(intent)
        with self._lock:
            if sig not in self._luts:
                r = self._tag_bytes(sig)
                (type_sig,) = r.unpack(">4s", 0)
                if type_sig in (b"mft2", b"mft1"):
                    self._luts[sig] = _read_lut16_or_8(r, sig, type_sig, 4)
                elif type_sig == b"mAB ":
                    self._luts[sig] = _read_lut_atob(r, sig, 4)
                else:
                    r.fail(f"tag type {type_sig.decode('latin-1')!r} is not supported (mft2, mft1, mAB)")
            return self._luts[sig]

    def xyz_abs_from_xyz_rel(self, absolute_method: AbsoluteMethod = "icc") -> np.ndarray:
        """3×3 matrix media-relative XYZ D50 → ICC-absolute XYZ D50.

        "icc": diag(wtpt / D50), the ICC.1:2010 translation — what LittleCMS and every ICC CMM computes.
        "arts": arts⁻¹ · diag(arts·wtpt / arts·D50) · arts, the scaling in ArgyllCMS's cone space
        that colprof used to make the relative table (ArgyllCMS 'arts' tag V1.0); only for profiles
        that carry the tag.
        """
        _check_option("absolute_method", absolute_method, _ABSOLUTE_METHODS)
        if self.media_white is None:
            raise ProfileError("profile has no media white point (wtpt) for absolute colorimetric", self.path)
        if absolute_method == "icc":
            return np.diag(self.media_white / XYZ_D50)
        if self.arts is None:
            raise ProfileError("absolute_method='arts' needs ArgyllCMS's 'arts' tag, this profile has none",
                               self.path)
        a = self.arts
        return np.linalg.inv(a) @ np.diag((a @ self.media_white) / (a @ XYZ_D50)) @ a

    def describe(self, intent: Intent = "absolute", *, interpolation: Interpolation = "multilinear",
                 absolute_method: AbsoluteMethod = "icc") -> dict:
        """Provenance: what is evaluated and how (for reports and output metadata)."""
        lut = self.lut(intent)
        d = {"profile": self.name, "digest": self.digest, "version": self.version, "intent": intent,
             "tag": lut.tag, "type": lut.type_sig.strip(), "grid": list(lut.grid), "pcs": self.pcs,
             "interpolation": interpolation, "precision": "float32"}
        if intent == "absolute":
            d["absolute_method"] = absolute_method
        return d

    # --- evaluation
    def cmyk_to_lab(self, cmyk: np.ndarray, intent: Intent = "absolute", *,
                    interpolation: Interpolation = "multilinear", absolute_method: AbsoluteMethod = "icc",
                    engine: Engine = "auto", workers: int | None = None) -> np.ndarray:
        """Process ink coverage → CIELAB D50, evaluated in float32.

        | argument | domain | range |
        |---|---|---|
        | cmyk | (..., 4) float32/float64 fractions [0, 1]; outside is clipped; NaN pixel → NaN | |
        | returns | | ``lab_d50`` (..., 3) float32, L* 0–100, D50/2° |

        ``intent``: "absolute" (paper white simulated) or "relative" (paper =
        L* 100). ``interpolation``: "multilinear" (default: closest to the measured patches, see
        benchmarks/color_accuracy.py) or "tetrahedral" (LittleCMS's scheme, numpy only: equal to
        an unoptimised LittleCMS transform but for its 16-bit rounding). ``absolute_method``: "icc"
        (default) or "arts", see ``xyz_abs_from_xyz_rel``. ``engine``: "auto" (numba if importable,
        else numpy), "numba", "numpy": equal to float32 rounding. ``workers``: threads for the
        numpy engine (default: CPU count, at most 8). Reference: module docstring.

        >>> from inkproof.color import icc
        >>> t = ClutTransform.for_profile(icc.press_profile("FOGRA39"))
        >>> t.cmyk_to_lab(np.zeros(4, np.float32), "relative", engine="numpy").round(1).tolist()
        [100.0, -0.0, -0.0]
        """
        _check_option("intent", intent, _INTENTS)
        _check_option("interpolation", interpolation, _INTERPOLATORS)
        cmyk = np.asarray(cmyk)
        if not np.issubdtype(cmyk.dtype, np.floating):
            raise TypeError(f"cmyk must be float fractions in [0, 1], got {cmyk.dtype} "
                            "(convert integer images explicitly, e.g. v / 255)")
        if cmyk.shape[-1:] != (4,):
            raise ValueError(f"cmyk must have 4 channels last, got shape {cmyk.shape}")
        lut = self.lut(intent)
        xyz_matrix = None
        if intent == "absolute":
            xyz_matrix = self.xyz_abs_from_xyz_rel(absolute_method).astype(np.float32)
        use_numba = _pick_engine(engine, lut, interpolation)
        shape = cmyk.shape[:-1]
        flat = cmyk.reshape(-1, 4)
        n = flat.shape[0]
        out = np.empty((n, 3), np.float32)
        chunk = CHUNK_PX if use_numba else CHUNK_PX_NUMPY
        starts = range(0, n, chunk)

        def run(start: int) -> None:
            stop = min(start + chunk, n)
            self._evaluate(lut, flat[start:stop], xyz_matrix, interpolation, use_numba, out[start:stop])

        if use_numba or n <= chunk:
            for s in starts:
                run(s)
        else:
            workers = workers or min(os.cpu_count() or 1, 8)
            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(run, starts))
        return out.reshape(*shape, 3)

    def _evaluate(self, lut: Lut, cmyk: np.ndarray, xyz_matrix: np.ndarray | None, interpolation: str,
                  use_numba: bool, out: np.ndarray) -> None:
        """One chunk: cmyk (n, 4) → CIELAB written into ``out`` (n, 3) float32."""
        x = np.asarray(cmyk, np.float32)
        if use_numba and lut.m_curves is None and lut.packed_a is not None:
            # NaN, clipping, PCS decoding and the intent all happen inside the kernel
            self._run_kernel(lut, x, 1 if self.pcs == "Lab" else 2, xyz_matrix, lut.packed_a, out)
            return
        bad = np.isnan(x).any(axis=1)
        has_bad = bool(bad.any())
        if has_bad:
            x = np.where(np.isnan(x), np.float32(0.0), x)
        x = np.clip(x, 0.0, 1.0)
        if use_numba:  # analytic A curves or M/matrix stages: numba for the CLUT, numpy around it
            x = np.stack([c(x[:, k]) for k, c in enumerate(lut.a_curves)], axis=1)
            raw = np.empty((x.shape[0], 3), np.float32)
            self._run_kernel(lut, x, 0, None, _pack_tables([Curve("identity")] * 4), raw)
            v = _after_clut(lut, raw)
        else:
            v = _core_numpy(lut, x, interpolation)
        lab = _pcs_to_lab_relative(lut, self.pcs == "Lab", v)
        if xyz_matrix is not None:
            lab = _lab_abs_from_lab_rel(lab, xyz_matrix)
        if has_bad:
            lab[bad] = np.nan
        out[...] = lab

    def _run_kernel(self, lut: Lut, x: np.ndarray, mode: int, xyz_matrix: np.ndarray | None, a,
                    out: np.ndarray) -> None:
        b = lut.packed_b if mode else (np.zeros((3, 2), np.float32), np.full(3, 2, np.int64))
        m = np.eye(3, dtype=np.float32) if xyz_matrix is None else np.ascontiguousarray(xyz_matrix, np.float32)
        _numba_kernel()(np.ascontiguousarray(x), a[0], a[1], lut.clut, np.array(lut.grid, np.int64), lut.strides,
                        b[0], b[1], mode, np.float32(lut.pcs_scale), xyz_matrix is not None, m, out)

    def _lab_from_curve_output(self, lut: Lut, u: np.ndarray, xyz_matrix: np.ndarray | None) -> np.ndarray:
        """CIELAB D50 (n, 3) float32 of the A curves' output ``u`` (n, n_in) in [0, 1]: ``_evaluate``
        from the CLUT on (multilinear; the numba kernel with identity A curves where it can)."""
        u = np.ascontiguousarray(u, np.float32)
        out = np.empty((u.shape[0], 3), np.float32)
        identity = _pack_tables([Curve("identity")] * len(lut.grid))
        use_numba = _numba_kernel() is not None and len(lut.grid) <= 8
        if use_numba and lut.m_curves is None and lut.packed_b is not None:
            self._run_kernel(lut, u, 1 if self.pcs == "Lab" else 2, xyz_matrix, identity, out)
            return out
        if use_numba:
            self._run_kernel(lut, u, 0, None, identity, out)
        else:
            out = _clut_multilinear(lut, u)
        lab = _pcs_to_lab_relative(lut, self.pcs == "Lab", _after_clut(lut, out))
        return lab if xyz_matrix is None else _lab_abs_from_lab_rel(lab, xyz_matrix)


_CACHE: dict[str, ClutTransform] = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 16


def _check_option(what: str, value: str, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{what} must be one of {list(allowed)}, got {value!r}")


def _pick_engine(engine: str, lut: Lut, interpolation: str) -> bool:
    _check_option("engine", engine, ("auto", "numba", "numpy"))
    if engine == "numpy":
        return False
    fits = len(lut.grid) <= 8 and interpolation == "multilinear"
    if engine == "numba":
        if _numba_kernel() is None:
            raise DeviceError("engine='numba' needs numba (pip install numba); engine='numpy' works without it")
        if not fits:
            raise ValueError("the numba kernel does multilinear interpolation with at most 8 inputs")
        return True
    return fits and _numba_kernel() is not None


def float_cmyk_to_lab(cmyk: np.ndarray, profile, *, intent: Intent = "absolute",
                      interpolation: Interpolation = "multilinear", absolute_method: AbsoluteMethod = "icc",
                      engine: Engine = "auto") -> np.ndarray:
    """Process CMYK → CIELAB D50 through ``profile`` (an ``icc.Profile``) in float32, without the
    8-bit quantisation of the LittleCMS path. Domain (..., 4) float fractions [0, 1]; range
    ``lab_d50`` (..., 3) float32. Options as ``ClutTransform.cmyk_to_lab``.

    >>> from inkproof.color import icc
    >>> float_cmyk_to_lab(np.zeros(4), icc.press_profile("FOGRA39"), engine="numpy").round(1).tolist()
    [95.0, -0.0, -2.0]
    """
    return ClutTransform.for_profile(profile).cmyk_to_lab(
        cmyk, intent, interpolation=interpolation, absolute_method=absolute_method, engine=engine)


# ----------------------------------------------------------------------------------------------
# Fused CMYK → display code values (the spot-free pixels of a streamed proof)
#
# For a pixel without spot ink the proof is  codes = quantize(encode(clamp(M · XYZ(Lab(cmyk)))))
# (docs/model.md §4.1, §4.3, §9). ``precision="exact"``: this kernel runs that chain per pixel from
# the job file's integer samples to output code values, with the arithmetic of the float path so
# that the codes are the same: coverage v·(1/max) in float32 (io.tiff._coverage), the CLUT exactly as
# ``_kernel`` (the corner weights are built as the same left-to-right products, so bit-identical),
# CIELAB → XYZ in float64 with colour-science's Lab_to_XYZ formula, rounded to float32 (the float
# path's lab_to_xyz_d50 works in float32: a code moves on ≈ 1 pixel in 10⁴), the display matrix in
# float32, and encode + quantize as a search in ``thresholds``: for each channel the smallest float32
# linear value of each code, found with the numpy functions themselves
# (inkproof.stream.code_thresholds), looked up from a count per cell of [0, 1] (``_code_search``).
# Pixels whose largest channel exceeds 1 need the hue clamp (``hue_clamp``): the kernel leaves them
# to the float path (``done`` False). Requires the fully tabulated kernel case (table A curves, no
# M/matrix stage) and numba; else ``None`` is returned. ``precision="link"`` (the default): the
# same chain sampled once on a grid and interpolated (the device link, below).

def _fused_kernel_compiled():
    return _compiled("fused", _fused_kernel)


def _fused_kernel(samples, channels, inv_max, select, a_tab, a_len, clut, grid, strides, b_tab, b_len, mode,
                  pcs_scale, absolute, m, xyz_n, display_from_xyz, thresholds, code_start, hue_clamp, out, done):
    one, zero = np.float32(1.0), np.float32(0.0)
    n = samples.shape[0]
    n_in = 4
    diagonal = (m[0, 1] == 0 and m[0, 2] == 0 and m[1, 0] == 0 and m[1, 2] == 0
                and m[2, 0] == 0 and m[2, 1] == 0)
    s3 = np.empty(3, np.float32)
    for o in range(3):
        s3[o] = np.cbrt(m[o, o])
    n_blocks = (n + _NUMBA_BLOCK - 1) // _NUMBA_BLOCK
    for blk in _prange(n_blocks):
        fr = np.empty(4, np.float32)
        w = np.empty(16, np.float32)
        off = np.empty(16, np.int64)
        v = np.empty(3, np.float32)
        f = np.empty(3, np.float32)
        xyz = np.empty(3, np.float32)
        lab = np.empty(3, np.float32)
        rgb = np.empty(3, np.float32)
        for p in range(blk * _NUMBA_BLOCK, min(n, (blk + 1) * _NUMBA_BLOCK)):
            if not select[p]:
                continue
            base = 0
            for k in range(n_in):
                fr[k], i = _cell(np.float32(samples[p, channels[k]]) * inv_max,   # io.tiff._coverage
                                 k, a_tab, a_len, grid)
                base += i * strides[k]
            v[0], v[1], v[2] = _clut_sum(fr, base, n_in, strides, clut, w, off)   # as _kernel: same bits
            _b_curves(v, b_tab, b_len)
            have_lab = False
            if mode == 1:
                lab[0] = v[0] * (pcs_scale * np.float32(100.0))
                lab[1] = v[1] * (pcs_scale * np.float32(255.0)) - np.float32(128.0)
                lab[2] = v[2] * (pcs_scale * np.float32(255.0)) - np.float32(128.0)
                have_lab = True
                if absolute:
                    f[1] = (lab[0] + np.float32(16.0)) / np.float32(116.0)
                    f[0] = f[1] + lab[1] / np.float32(500.0)
                    f[2] = f[1] - lab[2] / np.float32(200.0)
                    if diagonal:
                        for o in range(3):
                            fo = f[o]
                            if fo > _F32_KNEE and s3[o] * fo > _F32_KNEE:
                                f[o] = s3[o] * fo
                                continue
                            cube = fo * fo * fo
                            t = cube if cube > _F32_EPS else (np.float32(116.0) * fo - np.float32(16.0)) / _F32_KAPPA
                            r = t * m[o, o]
                            f[o] = np.cbrt(r) if r > _F32_EPS else (_F32_KAPPA * r + np.float32(16.0)) / np.float32(116.0)
                        lab[0] = np.float32(116.0) * f[1] - np.float32(16.0)
                        lab[1] = np.float32(500.0) * (f[0] - f[1])
                        lab[2] = np.float32(200.0) * (f[1] - f[2])
                    else:
                        for o in range(3):
                            fo = f[o]
                            cube = fo * fo * fo
                            t = cube if cube > _F32_EPS else (np.float32(116.0) * fo - np.float32(16.0)) / _F32_KAPPA
                            xyz[o] = t * _F32_WHITE[o]
                        have_lab = False
            else:
                for o in range(3):
                    xyz[o] = v[o] * _F32_XYZ_FROM_U1F15
            if not have_lab:
                if absolute:
                    x0, x1, x2 = xyz[0], xyz[1], xyz[2]
                    for o in range(3):
                        xyz[o] = m[o, 0] * x0 + m[o, 1] * x1 + m[o, 2] * x2
                for o in range(3):
                    r = xyz[o] / _F32_WHITE[o]
                    f[o] = np.cbrt(r) if r > _F32_EPS else (_F32_KAPPA * r + np.float32(16.0)) / np.float32(116.0)
                lab[0] = np.float32(116.0) * f[1] - np.float32(16.0)
                lab[1] = np.float32(500.0) * (f[0] - f[1])
                lab[2] = np.float32(200.0) * (f[1] - f[2])
            # CIELAB → XYZ as colour-science's Lab_to_XYZ: float64, Y_n·f³ or Y_n·(f − 16/116)·(108/841)
            fy = (np.float64(lab[0]) + 16.0) / 116.0
            fxyz0 = np.float64(lab[1]) / 500.0 + fy
            fxyz2 = fy - np.float64(lab[2]) / 200.0
            for o in range(3):
                fo = fxyz0 if o == 0 else (fy if o == 1 else fxyz2)
                if fo > 24.0 / 116.0:
                    xyz[o] = np.float32(xyz_n[o] * (fo * fo * fo))  # f³ to float64 rounding; the float32 cast hides it
                else:
                    xyz[o] = np.float32(xyz_n[o] * (fo - 16.0 / 116.0) * (108.0 / 841.0))
            peak = zero
            for o in range(3):
                val = (display_from_xyz[o, 0] * xyz[0] + display_from_xyz[o, 1] * xyz[1]) + display_from_xyz[o, 2] * xyz[2]
                if val != val:
                    val = zero
                rgb[o] = val
                peak = max(peak, val)
            if hue_clamp and peak > one:
                continue
            for o in range(3):
                out[p, o] = _code(rgb[o], o, thresholds, code_start)
            done[p] = True


def _code_search(thresholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' code search tables for ``thresholds`` (3, n): the thresholds with one +inf column
    appended (so a step up never reads past the end), and ``start`` (3, cells) int64: per channel, how
    many thresholds lie below every x of each of ``cells`` equal cells of [0, 1] (x in cell i ⇔
    int(x · cells) = i). A code is then start plus a step up for each further threshold ≤ x: 16 cells
    per code (at most 2^16), so an sRGB cell holds ≤ 1 code boundary at 8 bits, and a few at 16 bits
    or for a pure-gamma display's foot. Cached per array (the stream's thresholds are cached too)."""
    hit = _CODE_STARTS.get(id(thresholds))
    if hit is not None and hit[0] is thresholds:
        return hit[1]
    thr = np.ascontiguousarray(thresholds, np.float32)
    cells = min(16 * (thr.shape[1] + 1), 1 << 16)
    # every x that int(x·cells) puts in cell i is ≥ (i/cells)(1 − 1e-6) (float32 rounding of x·cells)
    low = np.arange(cells, dtype=np.float64) / cells * (1.0 - 1e-6)
    start = np.stack([np.searchsorted(thr[o].astype(np.float64), low, side="right") for o in range(3)])
    padded = np.concatenate([thr, np.full((3, 1), np.inf, np.float32)], axis=1)
    _CODE_STARTS[id(thresholds)] = (thresholds, (np.ascontiguousarray(padded), start.astype(np.int64)))
    while len(_CODE_STARTS) > 16:
        _CODE_STARTS.pop(next(iter(_CODE_STARTS)))
    return _CODE_STARTS[id(thresholds)][1]


_CODE_STARTS: dict = {}
_NO_THRESHOLDS = np.full((3, 1), np.inf, np.float32)
DisplayPrecision = Literal["link", "exact"]
_DISPLAY_PRECISIONS = ("link", "exact")


def cmyk_to_display_codes(samples: np.ndarray, profile, *, channels, maxval: float, intent: Intent,
                          display_from_xyz: np.ndarray, xyz_white: np.ndarray, thresholds: np.ndarray,
                          hue_clamp: bool, select: np.ndarray, out: np.ndarray,
                          precision: DisplayPrecision = "link") -> np.ndarray | None:
    """Integer CMYK samples → display code values, the spot-free pixels of a proof (block comments).

    | argument | domain |
    |---|---|
    | samples | (N, S) uint8/uint16 raw samples; ``channels`` the 4 process sample indices |
    | maxval | 2^bits − 1 of the samples (coverage = v / maxval, 0 = no ink) |
    | display_from_xyz | 3×3 float32 XYZ D50 → display linear |
    | xyz_white | (3,) float64 white of colour-science's Lab_to_XYZ (``icc.XY_D50_ICC`` as XYZ) |
    | thresholds | (3, 2^bits − 1) float32: code k ⇔ thresholds[k − 1] ≤ linear < thresholds[k] |
    | select, out | (N,) bool pixels to do; (N, 3) uint8/uint16 written where done |
    | precision | "link" (default) or "exact" |

    ``precision``: "link" interpolates in the cached ``device_link`` (ΔE00 to the exact chain ≤
    ``LINK_DE00_MAX``, docs/model.md §4.4); "exact" runs the whole chain per pixel (fused kernel).

    Returns ``done`` (N,) bool — False where a pixel needs the hue clamp — or None when this profile
    or machine cannot use the kernel (no numba; for "exact" also analytic curves, an M/matrix stage,
    not 4 inputs)."""
    _check_option("precision", precision, _DISPLAY_PRECISIONS)
    if precision == "link":
        if _link_kernel_compiled() is None:
            return None
        link = device_link(profile, intent=intent, display_from_xyz=display_from_xyz, xyz_white=xyz_white)
        return link.codes(samples, channels=channels, maxval=maxval, thresholds=thresholds,
                          hue_clamp=hue_clamp, select=select, out=out)
    kernel = _fused_kernel_compiled()
    t = ClutTransform.for_profile(profile)
    lut = t.lut(intent)
    if kernel is None or lut.m_curves is not None or lut.packed_a is None or lut.packed_b is None \
            or len(lut.grid) != 4:
        return None
    m = (t.xyz_abs_from_xyz_rel("icc").astype(np.float32) if intent == "absolute" else np.eye(3, dtype=np.float32))
    done = np.zeros(samples.shape[0], bool)
    a, b = lut.packed_a, lut.packed_b
    kernel(np.ascontiguousarray(samples), np.asarray(channels, np.int64), np.float32(1.0 / maxval),
           np.ascontiguousarray(select), a[0], a[1], lut.clut, np.array(lut.grid, np.int64), lut.strides,
           b[0], b[1], 1 if t.pcs == "Lab" else 2, np.float32(lut.pcs_scale), intent == "absolute",
           np.ascontiguousarray(m), np.asarray(xyz_white, np.float64),
           np.ascontiguousarray(display_from_xyz, np.float32), *_code_search(thresholds), bool(hue_clamp), out, done)
    return done


# ----------------------------------------------------------------------------------------------
# Device link: the spot-free chain sampled once on a 4-D grid, interpolated per pixel
#
# LittleCMS is fast at 8 bits because it does not run a transform's stages per pixel: it samples the
# whole pipeline once on a grid (its optimised device link) and interpolates in that. This is the same
# idea, built from the exact float path. The grid lives in u = A(cmyk), the space after the profile's
# own input curves, where the profile's CLUT of g nodes per axis is uniform; it has (g − 1)·m + 1 nodes
# per axis, so every CLUT node plane is a link node plane and the kinks of the piecewise-multilinear
# table lie on cell walls, never inside a cell. Each node holds the display-linear RGB of the exact
# chain, rgb_linear = display_from_xyz · XYZ(Lab(u)) (the fused kernel's arithmetic: CLUT, B curves,
# PCS decode, intent, CIELAB → XYZ in float64 with ``xyz_white``, the matrix in float32).
#
# Per pixel: the A curve and the cell position of each sample value come from a table (the exact
# float32 arithmetic, once per sample value), then the node values are interpolated — tetrahedral
# (8 nodes: Kuhn's tetrahedra in C, M, Y on the two K slices, linear in K; LittleCMS's Eval4Inputs
# slices on its first input, C, instead) or multilinear (16 nodes) — and clamp, encode and quantize
# are the exact kernel's (``thresholds``), as is the hand-over of hue-clamped pixels. Linear RGB is
# interpolated because, measured against encoded, cube-root and square-root RGB, it has the smallest
# worst case: the clamp at 0 (out-of-gamut colours) and the encode curve's steep foot are applied after
# the interpolation, exactly, instead of being interpolated across. Accuracy and speed per grid:
# benchmarks/color_accuracy.py; the bound: ``LINK_DE00_MAX``, tests/test_device_link.py.

#: Nodes per axis the link aims for: (g − 1)·m + 1 with the largest m that stays within it (at least
#: the CLUT's own g). FOGRA39 and FOGRA29 have g = 9, so 25 = 3·8 + 1: the accuracy-for-time edge
#: measured in benchmarks/color_accuracy.py — 17⁴ is no faster on a page (1.2× on random CMYK) and
#: has twice the error; 33⁴ halves the error again, but its 14 MB table falls out of cache on
#: incoherent CMYK (0.3–0.6× the speed on random values) and takes 4× as long to build (0.13 s).
LINK_NODES = 25
#: Tetrahedral: 8 nodes against multilinear's 16, 1.5× the speed for 1.2× the error.
LINK_INTERPOLATION: Interpolation = "tetrahedral"
#: The link's tolerance: ΔE00 between the colour shown for the link's and for the exact chain's
#: display-linear RGB (clamped and encoded, before quantisation), on a dense random CMYK set and on
#: the example job (tests/test_device_link.py). Measured with the defaults on 400 000 random 8-bit
#: CMYK values, FOGRA39 → sRGB: mean 0.028, max 0.185 (relative intent 0.029, 0.193; FOGRA29 0.014,
#: 0.074; docs/model.md §4.4); the bounds leave about twice the mean and 1.8× the maximum. For scale:
#: the 8-bit output's own quantisation is 0.23 mean, and the exact path's error against the measured
#: patches 0.15 mean, 0.59 max.
LINK_DE00_MEAN = 0.06
LINK_DE00_MAX = 0.35
#: 8-bit output codes of the link differ from the exact chain's by at most this (measured: 1, on
#: ≈ 11 % of random CMYK values and ≈ 0.5 % of a real job's pixels: where the small error crosses a
#: rounding boundary).
LINK_MAX_CODES_8BIT = 1

_LINKS: dict = {}
_LINK_LOCK = threading.Lock()
_LINK_CACHE_SIZE = 8


def _link_axis(g: int, nodes: int) -> int:
    """Link nodes on an axis whose CLUT has ``g`` nodes: (g − 1)·m + 1, m the largest with ≤ ``nodes``."""
    return (g - 1) * max(1, (nodes - 1) // (g - 1)) + 1


@dataclass(frozen=True, eq=False)
class DeviceLink:
    """A press profile's spot-free chain CMYK → display linear RGB sampled on a 4-D grid.

    ``grid`` nodes per axis (C, M, Y, K) in u = A(cmyk); ``rgb_linear`` the node values, float32,
    flat (node·3 + channel), C slowest and K fastest. Build with ``device_link`` (cached).
    """

    grid: tuple[int, ...]
    interpolation: str
    rgb_linear: np.ndarray
    a_curves: tuple[Curve, ...]
    provenance: dict
    _inputs: dict = field(default_factory=dict, repr=False)

    @property
    def steps(self) -> np.ndarray:
        """Offsets in ``rgb_linear`` of one node step along C, M, Y, K."""
        steps = np.ones(4, np.int64) * 3
        for k in range(2, -1, -1):
            steps[k] = steps[k + 1] * self.grid[k + 1]
        return steps

    def input_tables(self, maxval: float, entries: int) -> tuple[np.ndarray, np.ndarray]:
        """(offset, fraction), each (4, entries): for every sample value v, the link cell's first node
        (offset in ``rgb_linear``) and the position in it along each axis, from the coverage
        v · (1/maxval) clipped to [0, 1] and the A curve in float32, as the exact kernel computes them."""
        key = (float(maxval), int(entries))
        hit = self._inputs.get(key)
        if hit is None:
            t = np.arange(entries, dtype=np.float32) * np.float32(1.0 / maxval)
            off = np.empty((4, entries), np.int64)
            frac = np.empty((4, entries), np.float32)
            for k, (curve, g, step) in enumerate(zip(self.a_curves, self.grid, self.steps)):
                pos = curve(np.clip(t, 0.0, 1.0)) * np.float32(g - 1)
                i = np.minimum(pos.astype(np.int64), g - 2)
                frac[k] = pos - i.astype(np.float32)
                off[k] = i * step
            hit = self._inputs[key] = (off, frac)
        return hit

    def _run(self, samples, channels, maxval, thresholds, hue_clamp, select, out, rgb_out):
        samples = np.ascontiguousarray(samples)
        if samples.dtype not in (np.uint8, np.uint16):
            raise TypeError(f"samples must be uint8 or uint16 (a job file's integers), got {samples.dtype}")
        entries = int(np.iinfo(samples.dtype).max) + 1
        off, frac = self.input_tables(maxval, entries)
        n = samples.shape[0]
        done = np.zeros(n, bool)
        if thresholds is None:
            thresholds = _NO_THRESHOLDS
        kernel = _link_kernel_compiled()
        if kernel is None:
            raise DeviceError("the device link runs in numba (pip install numba)")
        kernel(samples, np.asarray(channels, np.int64), off, frac, self.rgb_linear, self.steps,
                                self.interpolation == "tetrahedral", np.ascontiguousarray(select),
                                *_code_search(thresholds), bool(hue_clamp), out, rgb_out, done)
        return done

    def codes(self, samples: np.ndarray, *, channels, maxval: float, thresholds: np.ndarray, hue_clamp: bool,
              select: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Display code values of the ``select``ed pixels written into ``out``; returns ``done`` (as
        ``cmyk_to_display_codes``: False where the hue clamp is needed, or not selected)."""
        return self._run(samples, channels, maxval, thresholds, hue_clamp, select, out,
                         np.empty((0, 3), np.float32))

    def display_linear(self, samples: np.ndarray, *, channels, maxval: float) -> np.ndarray:
        """(N, 3) float32 display-linear RGB interpolated for integer samples (N, S), unbounded."""
        samples = np.ascontiguousarray(samples)
        rgb = np.empty((samples.shape[0], 3), np.float32)
        self._run(samples, channels, maxval, None, False, np.ones(samples.shape[0], bool),
                  np.empty((0, 3), np.uint8), rgb)
        return rgb


def device_link(profile, *, intent: Intent, display_from_xyz: np.ndarray, xyz_white: np.ndarray,
                nodes: int = LINK_NODES, interpolation: Interpolation = LINK_INTERPOLATION) -> DeviceLink:
    """The device link of ``profile`` (an ``icc.Profile``) for ``intent`` (ICC absolute method) to the
    display given by ``display_from_xyz`` (3×3 XYZ D50 → display linear) and ``xyz_white`` (as
    ``cmyk_to_display_codes``): built once per (profile digest, intent, display, nodes,
    interpolation) and kept in memory (the last 8). ``nodes``: per axis, see ``LINK_NODES``.
    Evaluating it needs numba (a dependency; ``cmyk_to_display_codes`` returns None without it).

    >>> from inkproof.color import icc
    >>> link = device_link(icc.press_profile("FOGRA39"), intent="absolute", xyz_white=XYZ_D50,
    ...                    display_from_xyz=icc.display_from_xyz_d50("sRGB"))
    >>> link.grid
    (25, 25, 25, 25)
    >>> paper = link.display_linear(np.zeros((1, 4), np.uint8), channels=[0, 1, 2, 3], maxval=255.0)
    >>> [round(float(v), 3) for v in paper[0]]          # unprinted FOGRA39 paper, sRGB linear
    [0.865, 0.877, 0.909]
    """
    _check_option("intent", intent, _INTENTS)
    _check_option("interpolation", interpolation, _INTERPOLATORS)
    m = np.ascontiguousarray(display_from_xyz, np.float32)
    white = np.asarray(xyz_white, np.float64)
    key = (profile.digest, intent, m.tobytes(), white.tobytes(), int(nodes), interpolation)
    with _LINK_LOCK:
        hit = _LINKS.get(key)
        if hit is not None:
            return hit
        t = ClutTransform.for_profile(profile)
        lut = t.lut(intent)
        if len(lut.grid) != 4:
            raise ValueError(f"a device link needs a 4-input AToB table, {lut.tag} has {len(lut.grid)}")
        grid = tuple(_link_axis(g, int(nodes)) for g in lut.grid)
        axes = [np.arange(g, dtype=np.float32) / np.float32(g - 1) for g in grid]
        u = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 4)
        xyz_matrix = t.xyz_abs_from_xyz_rel("icc").astype(np.float32) if intent == "absolute" else None
        lab = t._lab_from_curve_output(lut, u, xyz_matrix)
        rgb = _display_linear_from_lab(lab, m, white)
        link = DeviceLink(grid, interpolation, np.ascontiguousarray(rgb.reshape(-1)), lut.a_curves,
                          {"grid": list(grid), "interpolation": interpolation, "space": "display linear",
                           "built_from": "float32 AToB evaluation (inkproof.color.clut)"})
        _LINKS[key] = link
        while len(_LINKS) > _LINK_CACHE_SIZE:
            _LINKS.pop(next(iter(_LINKS)))
        return link


def _display_linear_from_lab(lab_d50: np.ndarray, display_from_xyz: np.ndarray, xyz_white: np.ndarray) -> np.ndarray:
    """CIELAB D50 (N, 3) → display linear (N, 3) float32 with the fused kernel's arithmetic: XYZ in
    float64 as colour-science's Lab_to_XYZ (white ``xyz_white``), rounded to float32, then the matrix
    in float32 summed left to right."""
    lab = lab_d50.astype(np.float64)
    fy = (lab[:, 0] + 16.0) / 116.0
    f = np.stack([lab[:, 1] / 500.0 + fy, fy, fy - lab[:, 2] / 200.0], 1)
    xyz = np.where(f > 24.0 / 116.0, xyz_white * (f * f * f), xyz_white * (f - 16.0 / 116.0) * (108.0 / 841.0))
    x = xyz.astype(np.float32)
    m = display_from_xyz
    return np.stack([(m[o, 0] * x[:, 0] + m[o, 1] * x[:, 1]) + m[o, 2] * x[:, 2] for o in range(3)], 1)


def _link_kernel_compiled():
    return _compiled("link", _link_kernel)


def _link_kernel(samples, channels, in_off, in_frac, table, steps, tetra, select, thresholds, code_start,
                 hue_clamp, out, rgb_out, done):
    """Per selected pixel: cell and fractions from the input tables, interpolation of ``table``
    (tetrahedral in C, M, Y on two K slices, or multilinear), then — if ``out`` has a row per pixel —
    the exact kernel's clamp + code search; if ``rgb_out`` has a row per pixel, the interpolated
    linear RGB is written there too."""
    one = np.float32(1.0)
    n = samples.shape[0]
    want_codes = out.shape[0] == n
    want_rgb = rgb_out.shape[0] == n
    sc, sm, sy, sk = steps[0], steps[1], steps[2], steps[3]
    ch0, ch1, ch2, ch3 = channels[0], channels[1], channels[2], channels[3]
    n_blocks = (n + _NUMBA_BLOCK - 1) // _NUMBA_BLOCK
    for blk in _prange(n_blocks):
        rgb = np.empty(3, np.float32)
        for p in range(blk * _NUMBA_BLOCK, min(n, (blk + 1) * _NUMBA_BLOCK)):
            if not select[p]:
                continue
            vc, vm, vy, vk = samples[p, ch0], samples[p, ch1], samples[p, ch2], samples[p, ch3]
            b = in_off[0, vc] + in_off[1, vm] + in_off[2, vy] + in_off[3, vk]
            fc, fm, fy, fk = in_frac[0, vc], in_frac[1, vm], in_frac[2, vy], in_frac[3, vk]
            if tetra:
                # Kuhn's tetrahedron of the C, M, Y cell: walk from the low corner along the axes in
                # order of decreasing fraction (w1 ≥ w2 ≥ w3), d1, d2, d3 the corners passed
                if fc >= fm:
                    if fm >= fy:
                        d1, d2, w1, w2, w3 = sc, sc + sm, fc, fm, fy
                    elif fc >= fy:
                        d1, d2, w1, w2, w3 = sc, sc + sy, fc, fy, fm
                    else:
                        d1, d2, w1, w2, w3 = sy, sy + sc, fy, fc, fm
                else:
                    if fc >= fy:
                        d1, d2, w1, w2, w3 = sm, sm + sc, fm, fc, fy
                    elif fm >= fy:
                        d1, d2, w1, w2, w3 = sm, sm + sy, fm, fy, fc
                    else:
                        d1, d2, w1, w2, w3 = sy, sy + sm, fy, fm, fc
                d3 = sc + sm + sy
                for o in range(3):
                    q = b + o
                    c0, c1, c2, c3 = table[q], table[q + d1], table[q + d2], table[q + d3]
                    lo = c0 + w1 * (c1 - c0) + w2 * (c2 - c1) + w3 * (c3 - c2)
                    q += sk
                    c0, c1, c2, c3 = table[q], table[q + d1], table[q + d2], table[q + d3]
                    hi = c0 + w1 * (c1 - c0) + w2 * (c2 - c1) + w3 * (c3 - c2)
                    rgb[o] = lo + fk * (hi - lo)
            else:
                for o in range(3):
                    q = b + o
                    # linear in K at the 8 corners of the C, M, Y cell, then in Y, M, C
                    x000 = table[q] + fk * (table[q + sk] - table[q])
                    q1 = q + sy
                    x001 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sm
                    x010 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sm + sy
                    x011 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sc
                    x100 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sc + sy
                    x101 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sc + sm
                    x110 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    q1 = q + sc + sm + sy
                    x111 = table[q1] + fk * (table[q1 + sk] - table[q1])
                    y00 = x000 + fy * (x001 - x000)
                    y01 = x010 + fy * (x011 - x010)
                    y10 = x100 + fy * (x101 - x100)
                    y11 = x110 + fy * (x111 - x110)
                    z0 = y00 + fm * (y01 - y00)
                    z1 = y10 + fm * (y11 - y10)
                    rgb[o] = z0 + fc * (z1 - z0)
            if want_rgb:
                rgb_out[p, 0], rgb_out[p, 1], rgb_out[p, 2] = rgb[0], rgb[1], rgb[2]
            if not want_codes:
                done[p] = True
                continue
            if hue_clamp and max(rgb[0], max(rgb[1], rgb[2])) > one:
                continue
            for o in range(3):
                out[p, o] = _code(rgb[o], o, thresholds, code_start)
            done[p] = True

"""The ink library: shipped inks, overrides, lookup, colour from CIELAB, spectra or CxF, and errors
that name the ink or file."""

import warnings

import numpy as np
import pytest

from inkproof.color.cxf import reflectance_to_lab_d50
from inkproof.errors import InkError
from inkproof.inks import InkLibrary, read_ink_file

from test_cxf import SOLID, X4_LEVELS, _colour_lab, _lab_of_values, write_x4_cxf, x4_spectra

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour

OHTA = "ColorChecker N Ohta"
#: Lab from a spectrum is colour-science's computation itself (see tests/test_cxf.py).
SAME_COMPUTATION_TOL = 1e-9


def test_shipped_library_has_process_and_metallic_inks():
    lib = InkLibrary.load()
    for name in ("Cyan", "Magenta", "Yellow", "Black"):
        assert lib.find(name).kind == "process"
    gold = lib.find("Gold")
    assert gold.is_metallic
    assert 0 < gold.roughness <= 1 and 0 < gold.metal_fraction <= 1
    # gold reflects red more than blue (Johnson & Christy 1972)
    assert gold.metal_f0[0] > gold.metal_f0[1] > gold.metal_f0[2]
    assert lib.find("Silver").is_metallic


def test_alias_and_case_insensitive_lookup_find_the_same_ink():
    lib = InkLibrary.load()
    assert lib.find("PANTONE 871 C").name == "Gold"
    assert lib.find("gold").name == "Gold"
    assert lib.find("PANTONE  871C").name == "Gold"
    assert lib.find("Silber").name == "Silver"


def test_unknown_spot_is_an_error_naming_the_ink():
    lib = InkLibrary.load()
    with pytest.raises(InkError, match="'PANTONE 999 X' has no ink definition"):
        lib.resolve(["Cyan", "PANTONE 999 X"], source="job.tif")


def test_user_file_adds_and_overrides(tmp_path):
    f = tmp_path / "shop.toml"
    f.write_text('[Gold]\nkind = "metallic"\nlab_d50 = [60, 3, 30]\nmetal_f0 = [0.9, 0.7, 0.3]\n'
                 'metal_fraction = 0.8\nroughness = 0.2\nopacity = 1\n'
                 '[Varnish]\nkind = "spot"\nlab_d50 = [95, 0, -2]\n')
    lib = InkLibrary.load([f])
    assert lib.find("Gold").lab_d50 == (60.0, 3.0, 30.0)
    assert lib.find("Gold").origin == str(f)
    assert lib.find("Varnish").kind == "spot"
    assert lib.find("PANTONE 871 C").name == "Gold"  # keys not overridden (aliases) are kept


def test_user_file_overrides_one_key_and_keeps_the_rest(tmp_path):
    f = tmp_path / "rough.toml"
    f.write_text("[Gold]\nroughness = 0.2\n")
    shipped, lib = InkLibrary.load().find("Gold"), InkLibrary.load([f]).find("Gold")
    assert lib.roughness == 0.2
    assert lib.metal_f0 == shipped.metal_f0 and lib.lab_d50 == shipped.lab_d50


@pytest.mark.parametrize("body, message", [
    ("[X]\nkind = 'spot'\n", "'lab_d50' is required"),
    ("[X]\nkind = 'glitter'\nlab_d50 = [50, 0, 0]\n", "kind must be"),
    ("[X]\nlab_d50 = [50, 0]\n", "three numbers"),
    ("[X]\nlab_d50 = [150, 0, 0]\n", "L\\* must lie"),
    ("[X]\nlab_d50 = [50, 0, 0]\nopacity = 2\n", "'opacity' must be a number in"),
    ("[X]\nkind = 'metallic'\nlab_d50 = [50, 0, 0]\n", "'metal_f0' is required"),
    ("[X\n", "not valid TOML"),
])
def test_malformed_ink_file_is_a_one_line_error_naming_the_file(tmp_path, body, message):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(InkError, match=message) as e:
        read_ink_file(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_missing_ink_file_is_an_error(tmp_path):
    with pytest.raises(InkError, match="not found"):
        InkLibrary.load([tmp_path / "nope.toml"])


# --- colour from spectra and CxF --------------------------------------------------------------

def _toml_list(values):
    return "[" + ", ".join(f"{float(v)!r}" for v in values) + "]"


def test_reflectance_key_gives_colour_sciences_lab_and_keeps_the_spectrum(tmp_path):
    sd = colour.SDS_COLOURCHECKERS[OHTA]["orange"]
    f = tmp_path / "spectral.toml"
    f.write_text(f"[Orange]\nreflectance = {{ start_nm = 380, step_nm = 5, values = {_toml_list(sd.values)} }}\n")
    ink = read_ink_file(f)[0]
    np.testing.assert_allclose(ink.lab_d50, _colour_lab(sd), atol=SAME_COMPUTATION_TOL)
    np.testing.assert_array_equal(ink.reflectance.values, sd.values)
    assert ink.colour_source == "reflectance" and ink.tints is None


def test_cxf_key_is_relative_to_the_toml_file(tmp_path, data_dir):
    sub = tmp_path / "shop"
    sub.mkdir()
    (sub / "cc.cxf").write_bytes((data_dir / "cxf" / "colorchecker_ohta.cxf").read_bytes())
    f = sub / "inks.toml"
    f.write_text('[Leaf]\nkind = "spot"\ncxf = "cc.cxf"\ncxf_name = "foliage"\nopacity = 0.2\n')
    ink = InkLibrary.load([f]).find("Leaf")
    np.testing.assert_allclose(ink.lab_d50, _colour_lab(colour.SDS_COLOURCHECKERS[OHTA]["foliage"]),
                               atol=SAME_COMPUTATION_TOL)
    assert ink.opacity == 0.2 and ink.colour_source.endswith("cc.cxf#foliage")


def test_cxf_files_are_part_of_the_library_digest(tmp_path, data_dir):
    cxf = tmp_path / "cc.cxf"
    cxf.write_bytes((data_dir / "cxf" / "colorchecker_ohta.cxf").read_bytes())
    f = tmp_path / "inks.toml"
    f.write_text('[Leaf]\ncxf = "cc.cxf"\ncxf_name = "foliage"\n')
    before = InkLibrary.load([f]).digest()
    cxf.write_text(cxf.read_text().replace("0.048 ", "0.049 ", 1))
    assert InkLibrary.load([f]).digest() != before


def test_cxf_x4_gives_the_measured_tone_scale(tmp_path):
    write_x4_cxf(tmp_path / "red.cxf")
    f = tmp_path / "x4.toml"
    f.write_text('[Red]\ncxf = "red.cxf"\ncxf_name = "PANTONE Test Red"\n')
    ink = read_ink_file(f)[0]
    t = ink.tints
    assert t.levels == X4_LEVELS
    np.testing.assert_allclose(ink.lab_d50, _lab_of_values(SOLID), atol=1e-3)  # the file holds 6 decimals
    for level, on_sub, on_blk in zip(t.levels, t.lab_on_substrate, t.lab_on_black):
        np.testing.assert_allclose(on_sub, _lab_of_values(x4_spectra(level)[0]), atol=1e-3)
        np.testing.assert_allclose(on_blk, _lab_of_values(x4_spectra(level)[1]), atol=1e-3)
    np.testing.assert_allclose(t.substrate_lab, _lab_of_values(x4_spectra(0.0)[0]), atol=1e-3)
    np.testing.assert_allclose(t.black_lab, _lab_of_values(x4_spectra(0.0)[1]), atol=1e-3)


def test_toml_over_black_pair_becomes_a_one_level_tone_scale(tmp_path):
    f = tmp_path / "ob.toml"
    f.write_text("[S]\nlab_d50 = [50, 10, 40]\nlab_d50_over_black = [30, 5, 20]\nblack_lab_d50 = [16, 0, 0]\n")
    t = read_ink_file(f)[0].tints
    assert t.levels == (1.0,) and t.lab_on_black == ((30.0, 5.0, 20.0),) and t.substrate_lab is None


def test_a_later_colour_source_replaces_the_shipped_lab(tmp_path):
    sd = colour.SDS_COLOURCHECKERS[OHTA]["yellow"]
    f = tmp_path / "gold.toml"
    f.write_text(f"[Gold]\nreflectance = {{ start_nm = 380, step_nm = 5, values = {_toml_list(sd.values)} }}\n")
    shipped, gold = InkLibrary.load().find("Gold"), InkLibrary.load([f]).find("Gold")
    assert gold.colour_source == "reflectance" and gold.lab_d50 != shipped.lab_d50
    assert gold.metal_f0 == shipped.metal_f0 and gold.roughness == shipped.roughness  # the rest is kept


def test_shipped_inks_still_come_from_lab():
    for ink in InkLibrary.load()._inks.values():
        assert ink.colour_source == "lab_d50" and ink.reflectance is None and ink.tints is None


REFL_OK = "{ start_nm = 380, step_nm = 10, values = " + _toml_list([0.5] * 36) + " }"


@pytest.mark.parametrize("body, message", [
    (f"[X]\nlab_d50 = [50, 0, 0]\nreflectance = {REFL_OK}\n", "give one of .*lab_d50 and reflectance"),
    ("[X]\nreflectance = [0.5, 0.5]\n", "must be a table"),
    ("[X]\nreflectance = { start_nm = 380, step_nm = 10, values = " + _toml_list([50.0] * 36) + " }\n",
     "not percent"),
    ("[X]\nreflectance = { start_nm = 380, step_nm = 10, values = " + _toml_list([0.5] * 10) + " }\n",
     "covers 380–470 nm"),
    ("[X]\nreflectance = { start_nm = 380, step_nm = 10, values = ['a', 'b', 'c'] }\n", "list of numbers"),
    ("[X]\ncxf = 'cc.cxf'\n", "needs 'cxf_name'"),
    ("[X]\ncxf = 'nope.cxf'\ncxf_name = 'A'\n", "ink 'X'.*nope.cxf: CxF file not found"),
    ("[X]\ncxf = 'cc.cxf'\ncxf_name = 'violet'\n", "no CxF objects named 'violet' \\(the file has: blue sky"),
    ("[X]\ncxf = 'cc.cxf'\ncxf_name = 'foliage'\ncxf_m_condition = 'M2'\n", "no spectra measured in 'M2'"),
    ("[X]\nlab_d50 = [50, 0, 0]\nlab_d50_over_black = [30, 0, 0]\n", "go together"),
    ("[X]\nlab_d50 = [50, 0, 0]\nlab_d50_over_black = [30, 0, 0]\nblack_lab_d50 = [160, 0, 0]\n", "L\\* must lie"),
])
def test_malformed_colour_sources_are_one_line_errors_naming_the_ink(tmp_path, data_dir, body, message):
    (tmp_path / "cc.cxf").write_bytes((data_dir / "cxf" / "colorchecker_ohta.cxf").read_bytes())
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(InkError, match=message) as e:
        read_ink_file(f)
    assert "'X'" in str(e.value) and "\n" not in str(e.value)


def test_x4_without_a_solid_is_an_error(tmp_path):
    p = write_x4_cxf(tmp_path / "red.cxf")
    p.write_text(p.read_text().replace('TintLevel="100"', 'TintLevel="90"'))
    f = tmp_path / "x4.toml"
    f.write_text('[Red]\ncxf = "red.cxf"\ncxf_name = "PANTONE Test Red"\n')
    with pytest.raises(InkError, match="no 100% tint on the substrate"):
        read_ink_file(f)


def test_lab_of_a_spectrum_is_not_the_lab_of_another():
    # guards the tests above against comparing a function with itself
    a = colour.SDS_COLOURCHECKERS[OHTA]["orange"]
    from inkproof.color.cxf import check_reflectance
    r = check_reflectance(380, 5, a.values * 0.8)
    assert colour.delta_E(reflectance_to_lab_d50(r), _colour_lab(a), method="CIE 2000") > 3


def test_shipped_metals_carry_their_complex_index_consistent_with_f0():
    # Johnson & Christy 1972 (gold), McPeak et al. 2015 (aluminium): F_Conductor at normal incidence
    # is metal_f0 (how the f0 values were made).
    from inkproof.gloss.shading import F_Conductor

    lib = InkLibrary.load()
    for name in ("Gold", "Silver"):
        ink = lib.find(name)
        assert ink.metal_n is not None and ink.metal_k is not None
        np.testing.assert_allclose(F_Conductor(np.array(ink.metal_n), np.array(ink.metal_k), 1.0), ink.metal_f0,
                                   atol=0.005)


@pytest.mark.parametrize("extra, message", [
    ("metal_n = [0.2, 0.4, 1.4]\n", "'metal_n' and 'metal_k' go together"),
    ("metal_n = [1.5, 1.5, 1.5]\nmetal_k = [0, 0, 0]\n", "reflect"),
])
def test_inconsistent_complex_index_is_a_one_line_error(tmp_path, extra, message):
    f = tmp_path / "inks.toml"
    f.write_text("[X]\nkind = 'metallic'\nlab_d50 = [50, 0, 0]\nmetal_f0 = [0.9, 0.8, 0.4]\nmetal_fraction = 0.5\n" + extra)
    with pytest.raises(InkError, match=message):
        read_ink_file(f)


def test_overriding_f0_alone_drops_the_shipped_index(tmp_path):
    f = tmp_path / "inks.toml"
    f.write_text("[Gold]\nmetal_f0 = [0.9, 0.7, 0.3]\n")
    gold = InkLibrary.load([f]).find("Gold")
    assert gold.metal_f0 == (0.9, 0.7, 0.3) and gold.metal_n is None and gold.metal_k is None

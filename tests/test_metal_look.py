"""What the user sees of the metal: presets that put a light into the reflection, the hue clamp
engaging, a highlight and a dark reflection on the example card's gold panel (docs/model.md §6.2, §9)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from inkproof import render
from inkproof.color.clamp import clamp_difference
from inkproof.gloss import environment as envmod
from inkproof.io import read_job

#: The demo's tracked heads (examples/frames/webcam-head-centre.jpg, -right.jpg), mm.
HEAD_CENTRE_MM = (1.1, 139.0, 615.8)
HEAD_RIGHT_MM = (152.4, 139.2, 570.6)
#: The README's eyes (mm): the demo's three tracked heads, the default viewer, ``--eye -150,80,500``.
README_EYES_MM = ((-149.3, 140.8, 646.6), HEAD_CENTRE_MM, HEAD_RIGHT_MM, (0.0, 0.0, 500.0), (-150.0, 80.0, 500.0))


@pytest.fixture(scope="module")
def card():
    return render.prepare(read_job("examples/card.tif"))


def _panel(static):
    g = static.gloss
    return g.index[g.metallic > 0.5]


@pytest.mark.parametrize("preset", envmod.preset_names())  # every preset, a new one too
def test_hue_and_clip_clamps_differ_on_the_example_card_under_every_preset(card, preset):
    env = envmod.environment_from_preset(preset, face_size=render.face_size_for(card.gloss))
    best = (0.0, 0.0)
    for eye in README_EYES_MM:  # the view where the preset's light is reflected
        rgb = render.render_view(card, env, eye)
        hue = render.finish(card, rgb)
        clip = render.finish(replace(card, settings=replace(card.settings, clamp="clip")), rgb)
        best = max(best, clamp_difference(hue, clip, _panel(card)))
    share, dhue = best
    # measured 0.32-0.87 of the panel, 4.7-28 degrees (docs/model.md §9.2)
    assert share >= 0.2, f"{preset}: only {100 * share:.1f} % of the panel differs"
    assert dhue >= 3.0, f"{preset}: hue differs by at most {dhue:.2f}°"


def test_bloom_makes_the_highlight_glow_and_0_turns_it_off(card):
    env = envmod.environment_from_preset("studio", face_size=render.face_size_for(card.gloss))
    rgb = render.render_view(card, env, HEAD_CENTRE_MM)
    on = render.finish(card, rgb)
    off = render.finish(replace(card, settings=replace(card.settings, bloom=0.0)), rgb)
    from inkproof.color.clamp import clamp_highlights
    from inkproof.color.icc import transfer_encode
    assert np.array_equal(off, transfer_encode(clamp_highlights(rgb), "sRGB"))  # --bloom 0: clamp + encode only
    assert not np.array_equal(on, off)
    # light above white moved off the panel onto its surroundings: non-metal pixels got brighter
    mask = np.ones(card.job.shape[0] * card.job.shape[1], bool)
    mask[card.gloss.index] = False
    lift = (on.reshape(-1, 3)[mask] - off.reshape(-1, 3)[mask]).max()
    assert lift > 2 / 255


def test_turned_equirect_roll_equals_resampling_and_turns_plus_z_towards_plus_x():
    rng = np.random.default_rng(3)
    rgb = rng.random((64, 128, 3), dtype=np.float32)
    rolled = envmod._turned_equirect(rgb, 45.0, 0.0)          # 16 whole columns: np.roll
    resampled = envmod._turned_equirect(rgb, 45.0, 1e-9)      # the bilinear path
    np.testing.assert_allclose(rolled, resampled, atol=1e-5)
    spot = np.zeros((64, 128, 3), np.float32)
    spot[31:33, 63:65] = 100.0                                 # a lamp at +z
    env = envmod.environment_from_equirect(envmod._turned_equirect(spot, 30.0, 20.0), face_size=32,
                                           exposure=1.0)
    d = env.light.direction
    want = np.array([np.sin(np.radians(30)) * np.cos(np.radians(20)), np.sin(np.radians(20)),
                     np.cos(np.radians(30)) * np.cos(np.radians(20))])
    assert np.degrees(np.arccos(np.clip(d @ want, -1, 1))) < 8.0  # one light-grid block is ~9°



#: A highlight: the panel's brightest pixels (p98) at L* ≥ 90, the reflection of a light at display
#: white or over it (gold's reflectance of white, Johnson & Christy's f0, is L* 91.9; docs/model.md
#: §9.2). A dark reflection: its darkest (p2) at L* ≤ 70, a part of the room at most about half
#: of white. Both in one view: what matte paint (L* range ~2) never shows.
HIGHLIGHT_L, DARK_L = 90.0, 70.0


@pytest.mark.parametrize("preset", envmod.preset_names())  # every preset, a new one too
def test_every_preset_shows_the_panel_a_highlight_and_a_dark_reflection_in_one_view(card, preset):
    """From one of the README's eyes the gold panel holds both a highlight and a dark reflection
    (L* p98 and p2 of its pixels, displayed); main at 6e12c4b: studio never did (its best view
    61 … 75, no highlight)."""
    from inkproof.color import icc

    env = envmod.environment_from_preset(preset, face_size=render.face_size_for(card.gloss))
    xyz_from_rgb = np.linalg.inv(icc.display_from_xyz_d50("sRGB")).astype(np.float32)
    views = []
    for eye in README_EYES_MM:
        shown = render.finish(card, render.render_view(card, env, eye)).reshape(-1, 3)[_panel(card)]
        lightness = icc.xyz_to_lab(icc.transfer_decode(shown, "sRGB") @ xyz_from_rgb.T)[:, 0]
        views.append(tuple(float(v) for v in np.percentile(lightness, [2, 98])))
    assert any(lo <= DARK_L and hi >= HIGHLIGHT_L for lo, hi in views), \
        f"{preset}: panel L* p2 … p98 per README eye {[(round(lo, 1), round(hi, 1)) for lo, hi in views]}"


def test_turned_equirect_roll_turns_plus_x_towards_plus_y():
    spot = np.zeros((64, 128, 3), np.float32)
    spot[31:33, 31:33] = 100.0                                 # a lamp at +x (u = 1/4, the horizon)
    env = envmod.environment_from_equirect(envmod._turned_equirect(spot, 0.0, 0.0, 90.0), face_size=32,
                                           exposure=1.0)
    assert env.light.direction[1] >= 0.93  # overhead: the light grid's top band (centre sin 15/16)

"""implicit-grid's `hierarchy` switch (the coarse level of Ikkala et al.'s grid): off, the build
writes no coarse masks and the walk ANDs every word of the cells' common range. Both settings
visit the same bits in the same order, so they render the same image, which agrees with brute
force by the suite's rule (harness.metrics.agrees), with the same candidates on every pixel.
Scenes of thousands of items, so that the range spans many coarse words: were the flat walk to
read the coarse masks its build no longer writes, it would find nothing."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import render
from harness.metrics import agrees, image_error
from harness.render.frame import FrameConfig, Renderer
from test_bitmask_grids import lights_many, scene_many

CASES = {"lights": (lights_many, dict(decals="none", falloff="windowed"), "light_params", 3),
         "decals": (scene_many, dict(lights="none", blend="ordered"), "decal_params", 1)}


@pytest.mark.parametrize("kind", list(CASES))
def test_hierarchy_off_renders_the_same_image(ctx, kind):
    make, cfg, params_key, overlap = CASES[kind]
    scene = make()
    ref_img, ref_tot, ref_cnt = render(ctx, scene, **{kind: "brute-force"}, **cfg)
    out = {h: render(ctx, scene, **{kind: "implicit-grid", params_key: {"hierarchy": h}}, **cfg)
           for h in (True, False)}
    pixels = ref_img.shape[0] * ref_img.shape[1]
    for h, (img, tot, cnt) in out.items():
        err = image_error(img, ref_img)
        assert agrees(err, pixels), f"hierarchy {h}: {err}"
        np.testing.assert_array_equal(cnt[..., overlap], ref_cnt[..., overlap], err_msg=f"hierarchy {h}")
    np.testing.assert_array_equal(out[True][0], out[False][0])
    np.testing.assert_array_equal(out[True][2], out[False][2])  # the same candidates per pixel


def test_hierarchy_off_holds_no_coarse_masks(ctx):
    scene = scene_many()
    sizes = {}
    for h in (True, False):
        with Renderer(ctx, scene, FrameConfig(decals="implicit-grid", lights="none",
                                              decal_params={"hierarchy": h})) as r:
            r.render(1)
            s = r.techniques["decals"].stats()
        sizes[h] = s
        assert s["hierarchy"] == int(h)
    assert sizes[False]["coarse_words"] == 0 < sizes[True]["coarse_words"]
    assert sizes[False]["mask_bytes"] == 4 * sizes[False]["cells"] * sizes[False]["words"] < sizes[True]["mask_bytes"]

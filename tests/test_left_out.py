"""A frame builds only what its scene needs, says what it left out, and renders the same image
as if it had built everything."""
import dataclasses

import numpy as np
import pytest

import harness.render.frame as frame
from harness.scene import builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
from harness.render.frame import FrameConfig, Renderer

W, H = 96, 64


def _image(ctx, scene, **cfg):
    with Renderer(ctx, scene, FrameConfig(**cfg)) as r:
        r.render(1)
        return r.image(), list(r.left_out), r


def test_a_kind_without_items_gets_no_technique(ctx):
    s = builtin_scene("floor", width=W, height=H)
    s = with_lights(s, scatter_lights(s, 20, seed=1))
    img, left, _ = _image(ctx, s, decals="clustered", lights="brute-force")
    ref, left_ref, _ = _image(ctx, s, decals="none", lights="brute-force")
    assert any(line.startswith("decals: none in the scene") and "clustered" in line for line in left)
    assert left_ref == []
    assert np.array_equal(img, ref)
    with Renderer(ctx, s, FrameConfig(decals="clustered", lights="brute-force")) as r:
        assert r.techniques["decals"].name == "none"
        assert not any("decals" in k for k in r.render(1)[0])  # no decal pass at all


def test_what_was_asked_for_is_checked_even_without_items(ctx):
    # deferred decals blend with the hardware's "over": layered-wboit is refused, decals or not
    from techniques.base import TechniqueError
    s = builtin_scene("floor", width=W, height=H)
    with pytest.raises(TechniqueError, match="deferred-decals.*layered-wboit"):
        Renderer(ctx, s, FrameConfig(decals="deferred-decals", lights="none", blend="layered-wboit"))


def test_reflections_without_smooth_surfaces_build_nothing(ctx):
    s = builtin_scene("floor", width=W, height=H)
    s = with_decals(s, scatter_decals(s, 30, seed=2))
    rough = dataclasses.replace(s.materials, roughness=np.full_like(s.materials.roughness, 0.9))
    drough = dataclasses.replace(s.decal_materials, roughness=np.full_like(s.decal_materials.roughness, 0.9))
    s = dataclasses.replace(s, materials=rough, decal_materials=drough)
    try:
        img, left, r = _image(ctx, s, reflections=True)
    except Exception as exc:  # pragma: no cover - reflections need an AS device
        pytest.skip(f"reflections cannot run here: {exc}")
    ref, _, _ = _image(ctx, s, reflections=False)
    assert any(line.startswith("reflections:") for line in left)
    assert r.scene_tlas is None
    assert np.array_equal(img, ref)


@pytest.mark.parametrize("layers", [1, 2])
def test_layered_wboit_accumulates_only_the_used_layers(ctx, monkeypatch, layers):
    s = builtin_scene("floor", width=W, height=H)
    s = with_decals(s, scatter_decals(s, 120, layers=layers, seed=3))
    img, left, r = _image(ctx, s, blend="layered-wboit")
    assert r.decal_layers == layers
    assert any(line.startswith(f"layers: the decals use {layers} of") for line in left)
    monkeypatch.setattr(frame, "_layers", lambda scene: frame.MAX_LAYERS)  # build all four
    full, _, r4 = _image(ctx, s, blend="layered-wboit")
    assert r4.decal_layers == frame.MAX_LAYERS
    assert np.abs(img - full).max() < 1e-6

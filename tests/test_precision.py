"""Precision knobs: deferred-decals position = "gbuffer" | "depth" and the depth format.

position = "depth" reconstructs the camera-relative point from the depth buffer with
frame.inv_view_proj (Kim & Pope) instead of reading the fp32 position image; brute force (the
reference) always uses the fp32 position image. Tolerances, display values after tone mapping:
  - d32 + depth: max_abs <= 8/255 and at most 0.5 % of the pixels off by > 1/255 (the
    reconstruction moves points by ~1e-6 relative: only pixels on a decal edge or a texel edge
    change; measured at 160x90, 200 decals: rmse 8e-5, max_abs 5.6e-3, 3 pixels off);
  - d16 + depth: error measurably larger (rmse >= 3x that of d32 + depth; measured ~40x), no NaN;
  - far from the origin (scene translated by 1e3 / 1e5, camera near the decals): camera-relative
    reconstruction is as good as at the origin (same tolerance as d32, against brute force of the
    translated scene).
  - d24s8 + depth: between the two (24-bit fixed point), under the validation layers (its layout
    barrier once named only the depth aspect: VUID-VkImageMemoryBarrier-image-03320).
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import render
from harness.hardcases import translate
from harness.metrics import BAD_FRACTION, image_error
from harness.scene import builtin_scene, scatter_decals, with_decals
from techniques.base import TechniqueError

W, H = 160, 90
D32_MAX_ABS = 8 / 255


@pytest.fixture(scope="module")
def scene():
    s = builtin_scene("floor", width=W, height=H)
    return with_decals(s, scatter_decals(s, 200, size=0.5, layers=2, seed=1))


def _deferred(ctx, scene, position, depth_format="d32"):
    return render(ctx, scene, decals="deferred-decals", lights="none", depth_format=depth_format,
                  decal_params={"position": position})


def test_depth_reconstruction_d32_matches_brute_force(ctx, scene):
    ref, rt, rc = render(ctx, scene, decals="brute-force", lights="none")
    assert rt["decal_overlaps"] > 300, "test scene puts (almost) no decal on screen"
    img, t, c = _deferred(ctx, scene, "depth")
    e = image_error(img, ref)
    assert e["max_abs"] <= D32_MAX_ABS, e
    assert e["bad_pixels"] <= BAD_FRACTION * W * H, e
    # The exact test on the reconstructed point accepts (almost) the same pixels.
    assert np.count_nonzero(c[..., 1] != rc[..., 1]) <= BAD_FRACTION * W * H
    assert abs(t["decal_overlaps"] - rt["decal_overlaps"]) <= 0.005 * rt["decal_overlaps"]


def test_d24s8_renders_under_validation_between_d32_and_d16(ctx, scene):
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="none")
    err = {f: image_error(_deferred(ctx, scene, "depth", f)[0], ref)["rmse"] for f in ("d32", "d24s8", "d16")}
    assert err["d32"] <= err["d24s8"] <= err["d16"], err
    assert err["d24s8"] < err["d16"], err


def test_gbuffer_position_is_the_default_and_unchanged(ctx, scene):
    a, _, ca = render(ctx, scene, decals="deferred-decals", lights="none")
    b, _, cb = _deferred(ctx, scene, "gbuffer")
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ca, cb)


def test_d16_is_worse_than_d32_but_finite(ctx, scene):
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="none")
    e32 = image_error(_deferred(ctx, scene, "depth", "d32")[0], ref)
    img16 = _deferred(ctx, scene, "depth", "d16")[0]
    assert np.isfinite(img16).all()
    e16 = image_error(img16, ref)
    assert e16["rmse"] >= 3 * e32["rmse"], (e16, e32)
    assert e16["rmse"] > 5e-4, e16          # visibly wrong somewhere, not just rounding
    # Position from the G-buffer is less affected by d16 (only the depth tests of the G-buffer pass
    # and of the decal boxes see it) than reconstruction from the 16-bit depth.
    e16g = image_error(_deferred(ctx, scene, "gbuffer", "d16")[0], ref)
    assert e16g["rmse"] < e16["rmse"], (e16g, e16)


@pytest.mark.parametrize("offset", [1e3, 1e5])
def test_depth_reconstruction_far_from_origin(ctx, scene, offset):
    far = translate(scene, (offset, 0.0, -offset))
    ref, rt, _ = render(ctx, far, decals="brute-force", lights="none")
    img, t, _ = _deferred(ctx, far, "depth")
    assert np.isfinite(img).all()
    e = image_error(img, ref)
    assert e["max_abs"] <= D32_MAX_ABS, e
    assert e["bad_pixels"] <= BAD_FRACTION * W * H, e
    # and the same as at the origin
    e0 = image_error(img, _deferred(ctx, scene, "depth")[0])
    assert e0["max_abs"] <= D32_MAX_ABS, e0


@pytest.mark.parametrize("bad", ["Depth", "position", None, 1])
def test_invalid_position_param(ctx, scene, bad):
    with pytest.raises(TechniqueError, match=r"position = .*must be one of gbuffer, depth"):
        _deferred(ctx, scene, bad)


def test_unknown_param_and_depth_format(ctx, scene):
    with pytest.raises(TechniqueError, match="posiiton"):
        render(ctx, scene, decals="deferred-decals", lights="none", decal_params={"posiiton": "depth"})
    with pytest.raises(Exception, match="d8"):
        render(ctx, scene, decals="deferred-decals", lights="none", depth_format="d8")


def test_sweep_spec_axes():
    """The accuracy spec expands to the knobs it claims (no GPU)."""
    from harness.sweep import SweepError, load_spec, parse_spec
    pts = load_spec("accuracy#decals").points()
    dd = [(p["decal_params"]["position"], p["depth_format"]) for p in pts if p["decal_technique"] == "deferred-decals"]
    assert sorted(dd) == sorted((a, b) for a in ("gbuffer", "depth") for b in ("d32", "d24s8", "d16"))
    assert sorted(p["decal_params"]["k"] for p in pts if p["decal_technique"] == "ray-query"
                  and p["blend"] == "ordered") == [2, 4, 8]
    assert {p["depth_format"] for p in pts if p["decal_technique"] != "deferred-decals"} == {"d32"}
    lights = load_spec("accuracy#lights").points()
    assert len(lights) == 4 * 2 * 3
    with pytest.raises(SweepError, match="depth_format = 'd8'"):
        parse_spec({"axes": {"depth_format": ["d8"]}})
    with pytest.raises(SweepError, match=r"\[decal_axes.deferred-decals\] depth_format"):
        parse_spec({"axes": {"depth_format": ["d32"]}, "decal_axes": {"deferred-decals": {"depth_format": ["d16"]}}})

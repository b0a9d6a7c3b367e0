"""deferred-decals and light-volumes against the brute-force reference.

Decals. Both paths store the decorated surface in the rgba16f G-buffer; brute force blends all
decals in fp32 in the shading pass and rounds once, deferred decals blend in the attachments,
so every "over" step rounds to fp16 (relative 2^-11 ~ 5e-4 per step). After shading and tone
mapping that is far below one display step for the overlap depths used here, so we require
max_abs <= 2/255 (display values) and at most 0.5 % of the pixels off by more than 1/255 (room
for the rare pixel where accumulated rounding crosses a texel/alpha edge). Measured: max_abs
~2e-4, 0 bad pixels. True overlaps (decal_eval accepted) must match brute force exactly,
per pixel: the boxes are rasterised conservatively and the same exact test decides.

Lights. The light-volume pass sums in fp32 (additive blending into rgba32f) in raster order,
brute force in buffer order: the images agree to float rounding (rtol 1e-4). Lights applied per
pixel (counters .w) must equal brute force's exactly; candidates are bounded by the proxies.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import render
from harness.metrics import BAD_FRACTION as DECAL_BAD_FRACTION
from harness.metrics import MAX_ABS_TOL as DECAL_MAX_ABS
from harness.metrics import image_error
from harness.scene import (Decals, Lights, builtin_scene, decal_frames, scatter_decals, scatter_lights,
                           with_decals, with_lights)

W, H = 128, 72


def _floor(w=W, h=H):
    return builtin_scene("floor", width=w, height=h)


def _one_decal(center, half_extents, rotation=None, opacity=1.0, material=0) -> Decals:
    R = np.eye(3) if rotation is None else rotation
    return Decals(center=np.array([center], float),
                  rotation=np.array([R], np.float32),
                  half_extents=np.array([half_extents], np.float32),
                  layer=np.zeros(1, np.uint32), weight=np.ones(1, np.float32),
                  material=np.array([material], np.uint32), opacity=np.array([opacity], np.float32))


# Projection axis up (+y), local x = world x, local y = world -z: axis-aligned, det +1.
UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float).T  # columns x, y, z
assert np.isclose(np.linalg.det(UP), 1.0) and np.allclose(UP[:, 2], [0, 1, 0])


def _compare_decals(ctx, scene, min_overlaps=1):
    ref, rt, rc = render(ctx, scene, decals="brute-force", lights="none")
    img, t, c = render(ctx, scene, decals="deferred-decals", lights="none")
    err = image_error(img, ref)
    assert rt["decal_overlaps"] >= min_overlaps, "test scene puts (almost) no decal on screen"
    assert err["max_abs"] <= DECAL_MAX_ABS, err
    assert err["bad_pixels"] <= DECAL_BAD_FRACTION * W * H, err
    # True overlaps per pixel: exactly brute force's.
    np.testing.assert_array_equal(c[..., 1], rc[..., 1])
    # Candidates are box fragments that passed the depth test: never fewer than the overlaps.
    assert np.all(c[..., 0] >= c[..., 1])
    return err, rt, t


def test_decals_axis_aligned(ctx):
    s = _floor()
    d = scatter_decals(s, 60, size=1.5, seed=1)
    d.rotation = decal_frames(d.rotation[:, :, 2].astype(np.float64), 0.0).astype(np.float32)
    _compare_decals(ctx, with_decals(s, d), min_overlaps=200)


def test_decals_rotated_45(ctx):
    s = _floor()
    _compare_decals(ctx, with_decals(s, scatter_decals(s, 60, size=1.5, rotation_deg=45.0, seed=4)),
                    min_overlaps=200)


def test_decals_many_overlapping_layers(ctx):
    s = _floor()
    d = scatter_decals(s, 120, size=2.5, layers=4, seed=5)
    d.opacity = np.random.default_rng(5).uniform(0.3, 1.0, len(d)).astype(np.float32)
    s = with_decals(s, d)
    err, rt, _ = _compare_decals(ctx, s, min_overlaps=2000)
    ov = render(ctx, s, decals="brute-force", lights="none")[2][..., 1]
    assert ov.max() >= 6, "decals should overlap deeply"


def test_decals_angle_fade(ctx):
    """Boxes tilted 65 deg: N . axis ~ 0.42 lies inside the fade ramp (0.2, 0.5), so the fade
    changes the image; plus untilted decals on floor and pillars, where the fade is 1 or 0
    depending on the (undecorated, per-pixel) normal: a shader that used a fixed normal fails."""
    s = _floor()
    s = with_decals(s, Decals.concat(scatter_decals(s, 60, size=1.5, rotation_deg=65.0, thickness=1.0, seed=6),
                                       scatter_decals(s, 60, size=1.5, seed=1)))
    assert s.angle_fade
    _compare_decals(ctx, s, min_overlaps=200)
    faded = render(ctx, s, decals="deferred-decals", lights="none")[0]
    unfaded = render(ctx, dataclasses.replace(s, angle_fade=False), decals="deferred-decals", lights="none")[0]
    assert image_error(faded, unfaded)["max_abs"] > 0.02, "the angle fade had no effect: test is vacuous"


def test_decals_camera_inside_box(ctx):
    s = _floor()
    d = _one_decal([0.0, 0.5, 10.0], [3.0, 3.0, 1.5], UP)
    assert d.contains(s.camera.position[None])[0, 0]
    s = with_decals(s, Decals.concat(d, scatter_decals(s, 10, size=1.0, seed=7)))
    _compare_decals(ctx, s, min_overlaps=300)


def test_decals_box_crossing_near_plane(ctx):
    s = _floor()
    cam = s.camera
    d = _one_decal([0.0, 0.85, 11.0], [0.5, 0.98, 0.9], UP)   # y in [-0.05, 1.75], z in [10.02, 11.98]
    near_point = cam.position + cam.forward() * cam.near
    assert not d.contains(cam.position[None])[0, 0] and d.contains(near_point[None])[0, 0]
    _compare_decals(ctx, with_decals(s, d), min_overlaps=100)


# -- light volumes ---------------------------------------------------------------------------------

def _compare_lights(ctx, scene, falloff="windowed", params=None):
    ref, rt, rc = render(ctx, scene, decals="none", lights="brute-force", falloff=falloff)
    img, t, c = render(ctx, scene, decals="none", lights="light-volumes", falloff=falloff, light_params=params)
    np.testing.assert_allclose(img, ref, rtol=1e-4, atol=1e-6)
    # Each light at most once per pixel, and exactly where brute force applies it.
    np.testing.assert_array_equal(c[..., 3], rc[..., 3])
    assert np.all(c[..., 2] >= c[..., 3])
    assert rt["light_overlaps"] > 0
    return rt, t, c


def test_lights_floor(ctx):
    s = _floor()
    s = with_lights(s, scatter_lights(s, 40, height=0.1, intensity=0.05, seed=1))
    rt, t, c = _compare_lights(ctx, s)
    pixels, n = W * H, len(s.lights)
    # No full-screen pass per light: fragments are bounded by the proxies' footprints.
    assert t["light_candidates"] < 0.1 * pixels * n, t


def test_lights_arena(ctx):
    s = builtin_scene("arena", width=W, height=H)
    s = with_lights(s, scatter_lights(s, 40, height=0.3, intensity=0.1, seed=2))
    rt, t, c = _compare_lights(ctx, s)
    assert t["light_candidates"] < 0.1 * W * H * len(s.lights), t


def test_lights_camera_inside_sphere(ctx):
    s = _floor()
    tau = 5 / 256
    cam = s.camera.position
    big = Lights(position=np.array([cam + [0.3, -0.9, -1.5]]), color=np.array([[1.0, 0.8, 0.6]], np.float32),
                 intensity=np.array([9.0 * tau], np.float32))   # r = 3
    assert np.linalg.norm(cam - big.position[0]) < big.radius(tau)[0]
    s = with_lights(s, Lights.concat(big, scatter_lights(s, 20, seed=3)))
    rt, t, c = _compare_lights(ctx, s)
    assert (c[..., 3] > 0).mean() > 0.3, "the big light should cover much of the floor"


@pytest.mark.parametrize("proxy", ["box", "icosahedron"])
def test_lights_proxies_windowed(ctx, proxy):
    s = _floor()
    s = with_lights(s, scatter_lights(s, 30, height=0.1, intensity=0.05, seed=4))
    _compare_lights(ctx, s, params={"proxy": proxy})


def test_lights_paper_falloff(ctx):
    s = _floor()
    s = with_lights(s, scatter_lights(s, 30, height=0.1, intensity=0.05, seed=5))
    _compare_lights(ctx, s, falloff="paper")


def test_icosahedron_fewer_fragments_than_box(ctx):
    s = _floor()
    s = with_lights(s, scatter_lights(s, 30, height=0.1, intensity=0.05, seed=6))
    box = render(ctx, s, decals="none", lights="light-volumes", light_params={"proxy": "box"})[1]
    ico = render(ctx, s, decals="none", lights="light-volumes", light_params={"proxy": "icosahedron"})[1]
    assert ico["light_candidates"] < box["light_candidates"]
    assert ico["light_overlaps"] == box["light_overlaps"]


def test_deferred_decals_and_light_volumes_together(ctx):
    """Both deferred techniques in one frame against brute force for both. Light volumes read
    the decorated normal back from the fp16 G-buffer (brute force keeps it in fp32), so the
    decal tolerance applies."""
    s = _floor()
    s = with_decals(s, scatter_decals(s, 30, size=1.0, layers=2, seed=8))
    s = with_lights(s, scatter_lights(s, 30, seed=8))
    ref, rt, rc = render(ctx, s, decals="brute-force", lights="brute-force")
    img, t, c = render(ctx, s, decals="deferred-decals", lights="light-volumes")
    err = image_error(img, ref)
    assert err["max_abs"] <= DECAL_MAX_ABS and err["bad_pixels"] <= DECAL_BAD_FRACTION * W * H, err
    np.testing.assert_array_equal(c[..., 1], rc[..., 1])
    np.testing.assert_array_equal(c[..., 3], rc[..., 3])


def test_unsupported_modes(ctx):
    from techniques.base import TechniqueError
    s = with_lights(_floor(), scatter_lights(_floor(), 5, seed=9))
    with pytest.raises(TechniqueError):
        render(ctx, s, decals="deferred-decals", blend="layered-wboit")
    with pytest.raises(TechniqueError):
        render(ctx, s, lights="light-volumes", falloff="physical")
    with pytest.raises(TechniqueError):
        render(ctx, s, lights="light-volumes", falloff="paper", light_params={"proxy": "icosahedron"})

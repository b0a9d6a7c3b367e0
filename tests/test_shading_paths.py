"""Shading paths (deferred / forward / visibility buffer) and ray-traced reflections.

Tolerances (display values, harness.metrics.image_error):
  forward vs deferred: the deferred path stores albedo, normal and roughness in fp16 G-buffer
      images, forward keeps them in float32: max_abs <= 2/255, no pixel off by more than 1/255.
  visibility buffer vs deferred: additionally the barycentrics come from intersecting the camera
      ray with the triangle plane instead of rasterised (perspective-correct) interpolation: the
      same bound, measured on 0 pixels off by more than 1/255 here.
  Counters (true decal overlaps, lights applied) are equal EXACTLY on all three paths: the same
      exact tests run on the same points up to rounding, on scenes whose decals are not grazing.
  Reflections: brute-force vs ray-query decals over the reflective pixels: max_abs <= 2/255.
      Techniques that cannot find decals at a reflection hit (deferred-decals, clustered) must
      show an error in the reflective pixels (max_abs > 0.1, the red paint missing from the mirror)
      and none elsewhere (max_abs <= 2/255).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from harness import gpu
from harness.metrics import image_error
from harness.scene import (MAT_FLOOR, MAT_WALL, Camera, DecalMaterials, Decals, Geometry, Lights, _box,
                           _floor_grid, _scene_common, builtin_scene, scatter_decals, scatter_lights, with_decals,
                           with_lights)
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer

W, H = 96, 64
PATHS = ("deferred", "forward", "visibility-buffer")
MAX_ABS = 2 / 255


def run(ctx, scene, **cfg):
    with Renderer(ctx, scene, FrameConfig(**cfg)) as r:
        r.render(1)
        img = r.image()
        return img, r.counter_image().copy(), r.reflective_mask(), r.reflection_rays()


def assert_close(img, ref, what, max_abs=MAX_ABS, bad=0, mask=None):
    e = image_error(img, ref, mask)
    assert e["max_abs"] <= max_abs and e["bad_pixels"] <= bad, f"{what}: {e}"
    return e


@pytest.fixture(scope="module")
def floor():
    s = builtin_scene("floor", width=W, height=H)
    s = with_decals(s, scatter_decals(s, 40, size=1.5, seed=1))
    return with_lights(s, scatter_lights(s, 30, seed=2))


# -- path equivalence ----------------------------------------------------------------------------
@pytest.mark.parametrize("decals,lights,blend,paths", [
    ("brute-force", "brute-force", "ordered", PATHS),
    ("clustered", "clustered", "ordered", ("forward", "visibility-buffer")),
    ("ray-query", "ray-query", "layered-wboit", PATHS),
    ("ray-query", "brute-force", "ordered", ("visibility-buffer",)),
])
def test_paths_match_deferred(ctx, floor, decals, lights, blend, paths):
    ref, ref_cnt, _, _ = run(ctx, floor, decals="brute-force", lights="brute-force", blend=blend)
    assert ref_cnt[..., 1].sum() > 0 and ref_cnt[..., 3].sum() > 0  # decals and lights do show
    for path in paths:
        img, cnt, _, _ = run(ctx, floor, decals=decals, lights=lights, blend=blend, shading=path)
        assert np.isfinite(img).all()
        assert_close(img, ref, f"{decals}/{lights} on {path}")
        np.testing.assert_array_equal(cnt[..., 1], ref_cnt[..., 1], err_msg=f"decal overlaps, {path}")
        np.testing.assert_array_equal(cnt[..., 3], ref_cnt[..., 3], err_msg=f"lights applied, {path}")


def test_rt_pipeline_on_visibility_buffer(ctx, floor):
    if not ctx.info.has("ray_tracing_pipeline"):
        pytest.skip("no ray-tracing pipeline")
    ref, ref_cnt, _, _ = run(ctx, floor, decals="brute-force", lights="brute-force", blend="layered-wboit")
    img, cnt, _, _ = run(ctx, floor, decals="ray-tracing-pipeline", lights="ray-tracing-pipeline",
                         blend="layered-wboit", shading="visibility-buffer")
    assert_close(img, ref, "ray-tracing-pipeline on visibility-buffer")
    np.testing.assert_array_equal(cnt[..., 1], ref_cnt[..., 1])
    np.testing.assert_array_equal(cnt[..., 3], ref_cnt[..., 3])


def test_forward_is_not_trivially_equal(ctx, floor):
    """The comparison can fail: a forward image with one light fewer differs from deferred."""
    ref, *_ = run(ctx, floor)
    fewer = with_lights(floor, floor.lights.subset(np.arange(1, len(floor.lights))))
    img, *_ = run(ctx, fewer, shading="forward")
    assert image_error(img, ref)["max_abs"] > MAX_ABS


# -- refusals ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind,name,path", [
    ("decals", "deferred-decals", "forward"), ("decals", "deferred-decals", "visibility-buffer"),
    ("lights", "light-volumes", "forward"), ("lights", "light-volumes", "visibility-buffer"),
    ("decals", "ray-tracing-pipeline", "forward"), ("lights", "ray-tracing-pipeline", "forward"),
])
def test_unsupported_combinations_are_refused(ctx, floor, kind, name, path):
    cfg = {"decals": "brute-force", "lights": "brute-force", kind: name, "shading": path}
    with pytest.raises(TechniqueError, match=f"does not support shading path '{path}'"):
        Renderer(ctx, floor, FrameConfig(**cfg))


def test_bad_shading_and_reflection_parameters(ctx, floor):
    with pytest.raises(TechniqueError, match="shading = 'tiled'"):
        Renderer(ctx, floor, FrameConfig(shading="tiled"))
    if ctx.info.has("ray_query"):
        with pytest.raises(TechniqueError, match="reflection_bounces"):
            Renderer(ctx, floor, FrameConfig(reflections=True, reflection_bounces=0))
        with pytest.raises(TechniqueError, match="reflection_roughness"):
            Renderer(ctx, floor, FrameConfig(reflections=True, reflection_roughness=float("nan")))
    with pytest.raises(TechniqueError, match="shading_stage = 'tiled'"):
        Renderer(ctx, floor, FrameConfig(shading_stage="tiled"))


# -- triangle 0 in the visibility buffer ---------------------------------------------------------
def test_triangle_zero_is_visible(ctx):
    """A scene whose triangle 0 is a big quad in front of the camera: id 0 must not read as sky."""
    s = builtin_scene("floor", width=W, height=H)
    cam = s.camera
    f = cam.forward()
    c = cam.position + 2.0 * f  # centre at y = 0.7, above the floor
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    quad = np.array([c - r - 0.5 * u, c + r - 0.5 * u, c + r + 0.5 * u, c - r + 0.5 * u])
    n = -f  # facing the camera: cross(b - a, c - a) = cross(r, u) = -f
    first = Geometry(quad, np.repeat(n[None], 4, 0).astype(np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.uint32), np.array([MAT_WALL, MAT_WALL], np.uint32))
    s = dataclasses.replace(s, geometry=Geometry.concat([first, s.geometry]))
    ref, *_ = run(ctx, s)
    with Renderer(ctx, s, FrameConfig(shading="visibility-buffer")) as rv:
        rv.render(1)
        img, ids = rv.image(), rv.vbuffer.read()[..., 0]
    assert (ids == 1).sum() > 100  # triangle 0 (stored as id 1) covers many pixels
    assert_close(img, ref, "visibility buffer with triangle 0 in view")


# -- reflections ---------------------------------------------------------------------------------
def mirror_scene(with_paint=True, lights=False):
    """A floor and a wall (front face z = -3). A metallic puddle decal (roughness 0.02) on the
    floor mirrors a red paint decal on the wall at y 2..4, above the top of the view (the view's top
    row is at the horizon, y = 1.7 at the wall): the paint is seen ONLY in the mirror."""
    geom = Geometry.concat([_floor_grid(40.0, 20, MAT_FLOOR), _box([-4, 0, -3.5], [4, 6, -3], MAT_WALL)])
    pos = np.array([0.0, 1.7, 12.0])
    pitch = math.radians(30.0)
    cam = Camera(pos, pos + np.array([0.0, -math.sin(pitch), -math.cos(pitch)]) * 5.0, fov_y_deg=60.0,
                 width=W, height=H)
    s = _scene_common("mirror", geom, cam)
    S = 8
    alb = np.ones((2, S, S, 4), np.float32)
    alb[0, ..., :3] = 0.95                 # puddle: white metal
    alb[1, ..., :3] = (0.9, 0.1, 0.1)      # paint: red
    nrm = np.zeros((2, S, S, 3), np.float32)
    nrm[..., 2] = 1.0
    mats = DecalMaterials(alb, nrm, np.array([0.02, 0.5], np.float32), np.array([1.0, 0.0], np.float32),
                          names=("puddle", "paint"))
    floor_rot = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], np.float32)  # columns x, -z, +y
    wall_rot = np.eye(3, dtype=np.float32)                                # columns x, y, +z
    n = 2 if with_paint else 1
    d = Decals(center=np.array([[0.0, 0.0, 6.0], [0.0, 3.0, -3.0]])[:n],
               rotation=np.stack([floor_rot, wall_rot])[:n], half_extents=np.array([[2.5, 3.5, 0.2], [2, 1, 0.2]])[:n],
               layer=np.zeros(n, np.uint32), weight=np.ones(n, np.float32), material=np.arange(n, dtype=np.uint32),
               opacity=np.ones(n, np.float32))
    s = dataclasses.replace(s, decal_materials=mats, decals=d)
    if lights:  # a light next to the paint, out of view: lights it in the mirror only
        s = with_lights(s, Lights(position=np.array([[0.0, 3.0, -2.5], [1.5, 0.3, 6.0]]),
                                  color=np.ones((2, 3), np.float32), intensity=np.array([0.6, 0.05], np.float32)))
    return s


def _needs_ray_query(ctx):
    if not ctx.info.has("ray_query"):
        pytest.skip("reflections need ray queries")


def test_reflections_refused_without_ray_query(ctx, monkeypatch):
    """On a device without ray queries (the H100) forward reflections are refused with the reason
    (deferred / visibility-buffer ones go through the ray-tracing pipeline: test_reflections_rt.py);
    here the device's feature table is patched to look like one."""
    monkeypatch.setitem(ctx.info.features, "ray_query", False)
    before = ctx.live_resources
    with pytest.raises(gpu.UnsupportedError, match="ray queries"):
        Renderer(ctx, mirror_scene(), FrameConfig(reflections=True, decals="brute-force", lights="brute-force",
                                                  shading="forward"))
    assert ctx.live_resources == before


def test_decal_seen_only_in_the_mirror(ctx):
    _needs_ray_query(ctx)
    s, bare = mirror_scene(), mirror_scene(with_paint=False)
    ref, cnt, mask, rays = run(ctx, s, reflections=True)
    no_paint, *_ = run(ctx, bare, reflections=True)
    flat, *_ = run(ctx, s)  # reflections off
    assert np.isfinite(ref).all() and np.isfinite(no_paint).all()
    assert mask.sum() > 200 and rays.max() <= 2
    assert cnt[..., 1].sum() > 0
    # The paint is not in view: without reflections the paint changes nothing; with them it
    # changes reflective pixels only, and a lot.
    flat_bare, *_ = run(ctx, bare)
    assert image_error(flat, flat_bare)["max_abs"] == 0.0
    assert image_error(ref, no_paint, ~mask)["max_abs"] == 0.0
    assert image_error(ref, no_paint, mask)["max_abs"] > 0.1
    # Red in the mirror: the puddle's reflective pixels got redder.
    red = (ref[..., 0] - ref[..., 1]) - (no_paint[..., 0] - no_paint[..., 1])
    assert (red[mask] > 0.05).sum() > 20
    # Techniques that find decals at any point see it; screen-space / froxel ones do not.
    rq, _, rq_mask, _ = run(ctx, s, decals="ray-query", reflections=True)
    np.testing.assert_array_equal(rq_mask, mask)
    assert_close(rq, ref, "ray-query with reflections", bad=2)
    for name in ("clustered", "deferred-decals"):
        img, _, m, _ = run(ctx, s, decals=name, reflections=True)
        np.testing.assert_array_equal(m, mask)
        assert np.isfinite(img).all()
        assert image_error(img, ref, ~mask)["max_abs"] <= MAX_ABS, name      # primary pixels fine
        assert image_error(img, ref, mask)["max_abs"] > 0.1, name            # the mirror misses the paint
        assert image_error(img, no_paint, mask)["max_abs"] <= MAX_ABS, name  # = no paint at all


@pytest.mark.parametrize("path", ["forward", "visibility-buffer"])
def test_reflections_on_every_path(ctx, path):
    _needs_ray_query(ctx)
    s = mirror_scene(lights=True)
    ref, _, mask, _ = run(ctx, s, reflections=True)
    img, _, m, _ = run(ctx, s, decals="ray-query", lights="ray-query", shading=path, reflections=True)
    assert np.isfinite(img).all()
    # the mask may differ on a few puddle-edge pixels (fp16 roughness in the G-buffer)
    assert (m != mask).sum() <= 4
    assert_close(img, ref, f"ray-query with reflections on {path}", bad=4)


def test_lights_at_reflection_hits(ctx):
    _needs_ray_query(ctx)
    s = mirror_scene(lights=True)
    ref, _, mask, _ = run(ctx, s, reflections=True)
    rq, *_ = run(ctx, s, lights="ray-query", reflections=True)
    assert_close(rq, ref, "ray-query lights with reflections", bad=2)
    cl, *_ = run(ctx, s, lights="clustered", reflections=True)
    assert image_error(cl, ref, ~mask)["max_abs"] <= MAX_ABS
    assert image_error(cl, ref, mask)["max_abs"] > MAX_ABS  # froxels cannot light the hit points


def test_reflection_bounces(ctx):
    """Two facing mirrors: a second bounce is traced where the first hit is a mirror too."""
    _needs_ray_query(ctx)
    s = mirror_scene()
    mats = dataclasses.replace(s.materials, roughness=np.where(np.arange(len(s.materials.roughness)) == MAT_WALL,
                                                               np.float32(0.03), s.materials.roughness)
                               .astype(np.float32),
                               metalness=np.where(np.arange(len(s.materials.metalness)) == MAT_WALL,
                                                  np.float32(1.0), s.materials.metalness).astype(np.float32))
    s = dataclasses.replace(s, materials=mats)
    one, _, _, r1 = run(ctx, s, reflections=True, reflection_bounces=1)
    two, _, _, r2 = run(ctx, s, reflections=True, reflection_bounces=2)
    assert r1.max() == 1 and r2.max() == 2
    assert np.isfinite(two).all()
    assert image_error(two, one, r2 == 2)["max_abs"] > MAX_ABS
    assert image_error(two, one, r2 < 2)["max_abs"] == 0.0

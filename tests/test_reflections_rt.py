"""Reflections through the ray-tracing pipeline: where a device has no ray queries (the
H100), or a technique shades in a ray-generation shader, the shading pass is a ray-generation
shader and the reflection rays are traced with traceRayEXT against the scene's triangle TLAS
(triangle hit group after the techniques' AABB hit groups, its own miss shader). Only the
closest-hit query differs from the ray-query version (include/reflect.glsl, REFL_RT_PIPELINE);
the shading of the hit point is the same code.

Tolerances: lavapipe shares one traversal between ray queries and traceRayEXT, so the reflective
mask, the reflection rays per pixel and the work counters must be EXACTLY equal, and the images
equal within float rounding (display values): max_abs <= 1/255 and at most 0.1 % of the pixels
off by more than 1/255 (measured: bit-identical). Devices without ray queries are simulated by
patching the device feature table (ray_query False): the compute reference is rendered first.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness import gpu
from harness.gpu.rt_pipeline import HitGroup, RayTracingPipeline
from harness.metrics import image_error
from harness.scene import MAT_WALL
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer
from test_shading_paths import H, W, mirror_scene

MAX_ABS = 1 / 255
BAD_FRACTION = 0.001
RT, RQ = "ray-tracing-pipeline", "ray-query"


def _needs(ctx, *features):
    for f in features:
        if not ctx.info.has(f):
            pytest.skip(f"{ctx.info.name}: needs {f}")


def run(ctx, scene, **cfg):
    """One frame: image, counter image, reflection rays per pixel, stage, pipeline class name."""
    with Renderer(ctx, scene, FrameConfig(**cfg)) as r:
        r.render(1)
        out = (r.image(), r.counter_image().copy(), r.reflection_rays(), r.shading_stage,
               isinstance(r.shading_pipeline, RayTracingPipeline))
        assert (r.reflective_mask() == (out[2] > 0)).all()
        return out


def assert_same(a, b, what):
    img_a, cnt_a, rays_a, *_ = a
    img_b, cnt_b, rays_b, *_ = b
    assert np.isfinite(img_a).all() and np.isfinite(img_b).all(), what
    e = image_error(img_a, img_b)
    assert e["max_abs"] <= MAX_ABS and e["bad_pixels"] <= BAD_FRACTION * W * H, f"{what}: {e}"
    np.testing.assert_array_equal(rays_a, rays_b, err_msg=f"{what}: reflection rays per pixel differ")
    np.testing.assert_array_equal(cnt_a, cnt_b, err_msg=f"{what}: per-pixel counters differ")


@pytest.fixture(scope="module")
def scene():
    return mirror_scene(lights=True)


@pytest.fixture(scope="module")
def bare():
    return mirror_scene(with_paint=False, lights=True)


# -- raygen vs compute (ray query), on the mirror scene ------------------------------------------
@pytest.mark.parametrize("decals,lights,blend,path", [
    ("brute-force", "brute-force", "ordered", "deferred"),
    ("brute-force", "brute-force", "layered-wboit", "visibility-buffer"),
    (RT, RT, "ordered", "deferred"),
    (RT, RT, "layered-wboit", "visibility-buffer"),
])
def test_raygen_matches_ray_query(ctx, scene, bare, decals, lights, blend, path):
    _needs(ctx, "ray_query", "ray_tracing_pipeline", "acceleration_structure")
    common = dict(blend=blend, shading=path, reflections=True)
    ref = run(ctx, scene, decals=decals.replace(RT, RQ), lights=lights.replace(RT, RQ), **common)
    assert ref[3] == "compute" and not ref[4]
    got = run(ctx, scene, decals=decals, lights=lights, shading_stage="raygen", **common)
    assert got[3] == "raygen" and got[4]
    assert_same(got, ref, f"{decals}/{lights} {blend} {path}: raygen vs compute")
    # the comparison is not vacuous: the mirror reflects, and the paint (out of view) shows in it
    mask = got[2] > 0
    assert mask.sum() > 200 and got[2].max() <= 2
    no_paint = run(ctx, bare, decals=decals, lights=lights, shading_stage="raygen", **common)
    assert image_error(got[0], no_paint[0], mask)["max_abs"] > 0.1
    assert image_error(got[0], no_paint[0], ~mask)["max_abs"] == 0.0


def test_raygen_two_bounces_and_misses(ctx):
    """Two facing mirrors: second bounces and sky misses through the reflection miss shader."""
    _needs(ctx, "ray_query", "ray_tracing_pipeline", "acceleration_structure")
    s = mirror_scene()
    m = s.materials
    wall = np.arange(len(m.roughness)) == MAT_WALL
    s = dataclasses.replace(s, materials=dataclasses.replace(
        m, roughness=np.where(wall, np.float32(0.03), m.roughness).astype(np.float32),
        metalness=np.where(wall, np.float32(1.0), m.metalness).astype(np.float32)))
    ref = run(ctx, s, reflections=True, reflection_bounces=3)
    got = run(ctx, s, reflections=True, reflection_bounces=3, shading_stage="raygen")
    assert got[3] == "raygen"
    assert_same(got, ref, "two mirrors, 3 bounces")
    assert got[2].max() >= 2


# -- devices without ray queries (feature table patched) -----------------------------------------
@pytest.mark.parametrize("decals,lights", [
    ("brute-force", "brute-force"), ("clustered", "clustered"), ("none", "none"), (RT, RT), (RT, "brute-force"),
])
def test_no_ray_query_goes_through_raygen(ctx, scene, monkeypatch, decals, lights):
    _needs(ctx, "ray_tracing_pipeline", "acceleration_structure")
    ref = None
    if ctx.info.has("ray_query"):  # the reference: ray-query reflections in compute
        ref = run(ctx, scene, decals=decals.replace(RT, RQ), lights=lights.replace(RT, RQ), reflections=True)
        assert ref[3] == "compute"
    monkeypatch.setitem(ctx.info.features, "ray_query", False)
    got = run(ctx, scene, decals=decals, lights=lights, reflections=True)
    assert got[3] == "raygen" and got[4], "reflections without ray queries must use the raygen shading pass"
    assert np.isfinite(got[0]).all()
    if decals != "none":  # the mirror is the puddle decal: no decals, no mirror
        assert (got[2] > 0).sum() > 200
    if ref is not None:
        assert_same(got, ref, f"{decals}/{lights} without ray queries")


def test_no_ray_query_refusals(ctx, scene, monkeypatch):
    _needs(ctx, "ray_tracing_pipeline", "acceleration_structure")
    monkeypatch.setitem(ctx.info.features, "ray_query", False)
    before = ctx.live_resources
    for kind in ("decals", "lights"):
        cfg = {"decals": "brute-force", "lights": "brute-force", kind: RQ}
        with pytest.raises(gpu.UnsupportedError, match=f"{kind} technique 'ray-query' cannot run here: .*ray_query"):
            Renderer(ctx, scene, FrameConfig(reflections=True, **cfg))
    with pytest.raises(gpu.UnsupportedError, match="reflections on the forward path .*ray queries"):
        Renderer(ctx, scene, FrameConfig(reflections=True, shading="forward"))
    with pytest.raises(gpu.UnsupportedError, match="compute shading pass .*ray queries.*'raygen'"):
        Renderer(ctx, scene, FrameConfig(reflections=True, shading_stage="compute"))
    assert ctx.live_resources == before
    # without reflections nothing changes: the compute pass, no ray queries needed
    with Renderer(ctx, scene, FrameConfig()) as r:
        assert r.shading_stage == "compute"


def test_no_ray_tracing_pipeline_either(ctx, scene, monkeypatch):
    monkeypatch.setitem(ctx.info.features, "ray_query", False)
    monkeypatch.setitem(ctx.info.features, "ray_tracing_pipeline", False)
    with pytest.raises(gpu.UnsupportedError, match="ray-generation shading pass cannot run here"):
        Renderer(ctx, scene, FrameConfig(reflections=True))


# -- the shading_stage option ---------------------------------------------------------------------
def test_shading_stage_option(ctx, scene):
    with pytest.raises(TechniqueError, match="shading_stage = 'warp'"):
        Renderer(ctx, scene, FrameConfig(shading_stage="warp"))
    with pytest.raises(TechniqueError, match="shading_stage 'raygen' with shading path 'forward'"):
        Renderer(ctx, scene, FrameConfig(shading_stage="raygen", shading="forward"))
    if ctx.info.has("ray_tracing_pipeline"):
        with pytest.raises(TechniqueError, match="ray-generation shader: shading_stage 'compute'"):
            Renderer(ctx, scene, FrameConfig(decals=RT, shading_stage="compute"))
    if ctx.info.has("ray_tracing_pipeline") and ctx.info.has("ray_query"):
        with pytest.raises(TechniqueError, match="'ray-query' enumerates with ray queries.*'ray-tracing-pipeline'"):
            Renderer(ctx, scene, FrameConfig(lights=RQ, shading_stage="raygen", reflections=True))
        # forced raygen without reflections is the same image as compute
        a = run(ctx, scene, shading_stage="raygen")
        b = run(ctx, scene, shading_stage="compute")
        assert a[3] == "raygen" and b[3] == "compute"
        assert_same(a, b, "raygen vs compute, no reflections")


def test_triangle_hit_group_checks(ctx):
    _needs(ctx, "ray_tracing_pipeline")
    rgen = gpu.compile_source("#version 460\n#extension GL_EXT_ray_tracing : require\nvoid main() {}\n", "rgen",
                              "test-empty-rgen")
    miss = gpu.compile_file("rt/miss.rmiss")
    chit = gpu.compile_file("rt/reflect_hit.rchit")
    before = ctx.live_resources
    with pytest.raises(gpu.GpuError, match="procedural hit group needs an intersection shader"):
        RayTracingPipeline(ctx, rgen, [miss], [HitGroup(closest_hit=chit)], [])
    with pytest.raises(gpu.GpuError, match="triangle hit group: it takes no intersection"):
        RayTracingPipeline(ctx, rgen, [miss], [HitGroup(intersection=chit, closest_hit=chit, triangles=True)], [])
    assert ctx.live_resources == before
    pipe = RayTracingPipeline(ctx, rgen, [miss], [HitGroup(closest_hit=chit, triangles=True)], [])
    try:
        assert pipe.n_hit == 1 and pipe.sbt_layout.hit_size == pipe.sbt_layout.stride
    finally:
        pipe.release()

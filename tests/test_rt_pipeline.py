"""ray-tracing-pipeline decals and lights against the ray-query flavour (same structures, same
exact tests, same evaluation code; only the enumeration differs: an any-hit shader per
candidate instead of an inline rayQueryProceed loop).

Both flavours run on lavapipe, which shares one traversal between them, so the per-pixel
counter images (candidates, true overlaps, light candidates, lights applied) must be EXACTLY
equal, and the images equal within float rounding: max_abs <= 1/255 on display values and at
most 0.1 % of the pixels off by more than 1/255 (summation order may differ between the
flavours). Where a device has ray-tracing pipelines but no ray queries, the tests against brute
force still run."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import render
from harness.gpu.rt_pipeline import RayTracingPipeline, sbt_layout
from harness.metrics import image_error
from harness.scene import Decals, builtin_scene, decal_frames, scatter_decals, scatter_lights, with_decals, \
    with_lights
from techniques import get
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer

W, H = 96, 64
MAX_ABS = 1 / 255
BAD_FRACTION = 0.001
RT, RQ = "ray-tracing-pipeline", "ray-query"


# Each test skips by what it itself needs, so a device with ray-tracing pipelines but no ray
# queries still checks the ray-tracing-pipeline flavour against brute force.
RT_FEATURES = ("acceleration_structure", "ray_tracing_pipeline")
BOTH_FEATURES = RT_FEATURES + ("ray_query",)


def _skip_unless(ctx, features, purpose):
    for f in features:
        reason = ctx.info.why_not(f)
        if reason:
            pytest.skip(f"{reason}: needs {f} {purpose}")


@pytest.fixture
def needs_rt(ctx):
    """The ray-tracing-pipeline flavour alone (checked against brute force)."""
    _skip_unless(ctx, RT_FEATURES, "to run the ray-tracing-pipeline flavour")


@pytest.fixture
def needs_both(ctx):
    """Both flavours (one checked against the other)."""
    _skip_unless(ctx, BOTH_FEATURES, "to compare the two flavours")


def run(ctx, scene, **cfg):
    """One frame; returns (image, totals, counter image, shading pipeline kind)."""
    with Renderer(ctx, scene, FrameConfig(**cfg)) as r:
        r.render(1)
        kind = "raygen" if isinstance(r.shading_pipeline, RayTracingPipeline) else "compute"
        return r.image(), r.counter_totals(), r.counter_image(), kind


def assert_same(a, b, what):
    img_a, tot_a, cnt_a, _ = a
    img_b, tot_b, cnt_b, _ = b
    e = image_error(img_a, img_b)
    assert e["max_abs"] <= MAX_ABS and e["bad_pixels"] <= BAD_FRACTION * W * H, f"{what}: {e}"
    np.testing.assert_array_equal(cnt_a, cnt_b, err_msg=f"{what}: per-pixel counters differ")
    common = set(tot_a) & set(tot_b)  # technique stats (k-buffer overflow) exist on one side only vs brute force
    assert {k: tot_a[k] for k in common} == {k: tot_b[k] for k in common}, what


# -- the SBT layout (pure python) ----------------------------------------------------------------
@pytest.mark.parametrize("props,expect", [
    # (handle size, handle alignment, base alignment) -> stride, miss offset, hit offset, total
    ((32, 16, 32), (32, 32, 64, 128)),   # lavapipe
    ((32, 32, 64), (32, 64, 128, 192)),  # NVIDIA H100
])
def test_sbt_layout_one_miss_two_hit_groups(props, expect):
    lay = sbt_layout(*props, n_miss=1, n_hit=2)
    stride, miss, hit, total = expect
    assert (lay.stride, lay.miss_offset, lay.hit_offset, lay.total) == (stride, miss, hit, total)
    assert lay.raygen_offset == 0 and lay.raygen_size == lay.stride  # raygen: size == stride
    assert lay.miss_size == stride and lay.hit_size == 2 * stride
    for off in (lay.raygen_offset, lay.miss_offset, lay.hit_offset):
        assert off % props[2] == 0


def test_sbt_layout_rounds_stride_and_regions():
    lay = sbt_layout(20, 16, 64, n_miss=3, n_hit=1)
    assert lay.stride == 32 and lay.miss_offset == 64 and lay.miss_size == 96
    assert lay.hit_offset == 192 and lay.total == 224
    lay = sbt_layout(32, 32, 64, n_miss=1, n_hit=0)
    assert lay.hit_size == 0 and lay.total == lay.hit_offset


def test_a_refusal_names_the_missing_extension():
    @dataclasses.dataclass
    class Info:  # a device like lavapipe without ray-tracing pipelines
        name: str = "fake"
        def why_not(self, f):
            return None if f != "ray_tracing_pipeline" else "fake does not expose VK_KHR_ray_tracing_pipeline"
    for kind in ("decals", "lights"):
        reason = get(kind, RT).supports({}, Info())
        assert "VK_KHR_ray_tracing_pipeline" in reason and reason.device
        assert get(kind, RQ).supports({}, Info()) is None


# -- decals -------------------------------------------------------------------------------------
def floor_scene(n=90, size=1.0, rotation_deg=None, layers=1, seed=1, aligned=False):
    s = builtin_scene("floor", width=W, height=H)
    d = scatter_decals(s, n, size=size, rotation_deg=rotation_deg, layers=layers, seed=seed)
    if aligned:
        rot = decal_frames(d.rotation[:, :, 2].astype(np.float64), 0.0).astype(np.float32)
        d = Decals(center=d.center, rotation=rot, half_extents=d.half_extents, layer=d.layer, weight=d.weight,
                   material=d.material, opacity=d.opacity)
    return with_decals(s, d)


DECAL_SCENES = {
    "axis-aligned": lambda: floor_scene(aligned=True),
    "rotated-45": lambda: floor_scene(rotation_deg=45.0, layers=2),
}


@pytest.fixture(scope="module")
def decal_scenes():
    return {k: make() for k, make in DECAL_SCENES.items()}


@pytest.mark.usefixtures("needs_both")
@pytest.mark.parametrize("layout", ["aabb", "instances"])
@pytest.mark.parametrize("blend", ["layered-wboit", "ordered"])
@pytest.mark.parametrize("scene", list(DECAL_SCENES))
def test_decals_equal_ray_query(ctx, decal_scenes, scene, blend, layout):
    s = decal_scenes[scene]
    p = {"layout": layout}
    rq = run(ctx, s, decals=RQ, lights="none", blend=blend, decal_params=p)
    rt = run(ctx, s, decals=RT, lights="none", blend=blend, decal_params=p)
    assert rq[3] == "compute" and rt[3] == "raygen"
    assert rt[1]["decal_overlaps"] > 0
    if scene == "rotated-45" and layout == "aabb":  # the AABBs of rotated boxes give false positives
        assert rt[1]["decal_candidates"] > rt[1]["decal_overlaps"]
    assert_same(rt, rq, f"decals {scene} {blend} {layout}")


@pytest.mark.usefixtures("needs_rt")
def test_decals_true_overlaps_equal_brute_force(ctx, decal_scenes):
    s = decal_scenes["rotated-45"]
    _, rc, rcnt = render(ctx, s, decals="brute-force", lights="none", blend="layered-wboit")
    _, c, cnt, _ = run(ctx, s, decals=RT, lights="none", blend="layered-wboit")
    np.testing.assert_array_equal(cnt[..., 1], rcnt[..., 1])


@pytest.mark.usefixtures("needs_both")
def test_kbuffer_overflow_statistics_equal_ray_query(ctx):
    s = floor_scene(n=200, size=2.5, layers=3, seed=3)
    p = {"k": 2}
    rq = run(ctx, s, decals=RQ, lights="none", blend="ordered", decal_params=p)
    rt = run(ctx, s, decals=RT, lights="none", blend="ordered", decal_params=p)
    assert rt[1]["decals_kbuffer_overflow_pixels"] > 0
    assert_same(rt, rq, "k-buffer overflow")


# -- lights -------------------------------------------------------------------------------------
def light_scene(name="floor", n=12, seed=2):
    s = builtin_scene(name, width=W, height=H)
    return with_lights(s, scatter_lights(s, n, height=0.3, intensity=0.4, seed=seed))


@pytest.mark.usefixtures("needs_both")
@pytest.mark.parametrize("falloff,paper_cube", [("windowed", False), ("paper", False), ("windowed", True)])
@pytest.mark.parametrize("scene", ["floor", "arena"])
def test_lights_equal_ray_query(ctx, scene, falloff, paper_cube):
    s = light_scene(scene)
    p = {"paper_cube": paper_cube}
    rq = run(ctx, s, decals="none", lights=RQ, falloff=falloff, light_params=p)
    rt = run(ctx, s, decals="none", lights=RT, falloff=falloff, light_params=p)
    assert rt[3] == "raygen" and rt[1]["light_overlaps"] > 0
    assert_same(rt, rq, f"lights {scene} {falloff} cube={paper_cube}")


# -- both at once, mixing, empty -----------------------------------------------------------------
@pytest.fixture(scope="module")
def both_scene():
    s = floor_scene(n=60, rotation_deg=45.0, seed=5)
    return with_lights(s, scatter_lights(s, 10, height=0.3, intensity=0.4, seed=6))


@pytest.mark.usefixtures("needs_both")
def test_decals_and_lights_two_hit_groups(ctx, both_scene):
    rq = run(ctx, both_scene, decals=RQ, lights=RQ, blend="layered-wboit")
    rt = run(ctx, both_scene, decals=RT, lights=RT, blend="layered-wboit")
    assert rt[1]["decal_overlaps"] > 0 and rt[1]["light_overlaps"] > 0
    assert_same(rt, rq, "decals + lights")


@pytest.mark.usefixtures("needs_both")
@pytest.mark.parametrize("decals,lights", [(RT, "brute-force"), ("brute-force", RT)])
def test_mixing_with_brute_force(ctx, both_scene, decals, lights):
    ref = run(ctx, both_scene, decals=decals.replace(RT, RQ), lights=lights.replace(RT, RQ), blend="layered-wboit")
    rt = run(ctx, both_scene, decals=decals, lights=lights, blend="layered-wboit")
    assert rt[3] == "raygen"
    assert_same(rt, ref, f"{decals} + {lights}")


@pytest.mark.usefixtures("needs_both")
def test_mixing_with_ray_query_is_refused(ctx, both_scene):
    with pytest.raises(TechniqueError, match="cannot be mixed with a ray-query"):
        run(ctx, both_scene, decals=RT, lights=RQ, blend="layered-wboit")


@pytest.mark.usefixtures("needs_rt")
@pytest.mark.parametrize("blend", ["layered-wboit", "ordered"])
def test_zero_decals_and_lights(ctx, blend):
    s = builtin_scene("floor", width=W, height=H)
    ref = run(ctx, s, decals="brute-force", lights="brute-force", blend=blend)
    for layout in ("aabb", "instances"):
        rt = run(ctx, s, decals=RT, lights=RT, blend=blend, decal_params={"layout": layout})
        assert rt[1]["decal_candidates"] == rt[1]["light_candidates"] == 0
        assert_same(rt, ref, f"empty {blend} {layout}")

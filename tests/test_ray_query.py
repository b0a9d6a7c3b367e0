"""ray-query decals and lights (Hansen & Peters 2021) against the brute-force reference.

Tolerance for images (display values, harness.metrics): max_abs <= 2/255 and at most 0.2 % of
the pixels off by more than 1/255. layered-wboit sums in traversal order instead of buffer order,
so only float rounding may differ. Counters of true overlaps / lights applied are compared
exactly, per pixel (both sides run the same exact test on the same float32 data)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import render
from harness.gpu import GpuError
from harness.gpu.accel import INSTANCE_DTYPE, instance_records, morton_codes, morton_order
from harness.metrics import image_error
from harness.scene import Decals, Lights, builtin_scene, decal_frames, scatter_decals, scatter_lights, with_decals, \
    with_lights
from techniques.base import TechniqueError

W, H = 128, 72
MAX_ABS = 2 / 255
BAD_FRACTION = 0.002
LAYOUTS = ("aabb", "instances")


def assert_close(img, ref, what):
    e = image_error(img, ref)
    assert e["max_abs"] <= MAX_ABS and e["bad_pixels"] <= BAD_FRACTION * W * H, f"{what}: {e}"
    return e


def _with_rotation(d: Decals, rotation: np.ndarray) -> Decals:
    return Decals(center=d.center, rotation=rotation.astype(np.float32), half_extents=d.half_extents,
                  layer=d.layer, weight=d.weight, material=d.material, opacity=d.opacity)


def floor_scene(n=120, size=1.0, rotation_deg=None, layers=1, seed=1, aligned=False):
    s = builtin_scene("floor", width=W, height=H)
    d = scatter_decals(s, n, size=size, rotation_deg=rotation_deg, layers=layers, seed=seed)
    if aligned:  # spin 0 about the surface normal: every box is axis-aligned
        d = _with_rotation(d, decal_frames(d.rotation[:, :, 2].astype(np.float64), 0.0))
    return with_decals(s, d)


SCENES = {
    "axis-aligned": lambda: floor_scene(aligned=True),
    "rotated-45": lambda: floor_scene(rotation_deg=45.0),
    "overlapping-layers": lambda: floor_scene(n=250, size=2.5, layers=3, seed=3),
}


@pytest.fixture(scope="module")
def references(ctx):
    """Brute-force layered-wboit renders of the decal scenes (one each, shared by both layouts)."""
    out = {}
    for name, make in SCENES.items():
        s = make()
        out[name] = (s, render(ctx, s, decals="brute-force", lights="none", blend="layered-wboit"))
    return out


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("scene", list(SCENES))
def test_decals_match_brute_force(ctx, references, scene, layout):
    s, (ref, rc, rcnt) = references[scene]
    img, c, cnt = render(ctx, s, decals="ray-query", lights="none", blend="layered-wboit",
                         decal_params={"layout": layout})
    assert rc["decal_overlaps"] > 0, "the scene must have decals on screen"
    assert_close(img, ref, f"{scene}/{layout}")
    # true overlaps: exactly the brute-force count, pixel by pixel
    assert c["decal_overlaps"] == rc["decal_overlaps"]
    np.testing.assert_array_equal(cnt[..., 1], rcnt[..., 1])
    # every candidate is counted, every true overlap is a candidate
    assert np.all(cnt[..., 0] >= cnt[..., 1])
    if scene == "overlapping-layers":
        assert rcnt[..., 1].max() >= 3, "the overlap scene must stack several decals"


def test_false_positives_grow_with_rotation_for_aabbs(ctx):
    fp = {}
    for deg in (0.0, 45.0):
        _, c, _ = render(ctx, floor_scene(rotation_deg=deg), decals="ray-query", lights="none",
                         blend="layered-wboit", decal_params={"layout": "aabb"})
        fp[deg] = c["decal_false_positives"]
        print(f"aabb layout, {deg:.0f} deg: candidates {c['decal_candidates']}, true {c['decal_overlaps']}, "
              f"candidates/true {c['decal_candidates'] / max(c['decal_overlaps'], 1):.3f}")
    assert fp[45.0] > fp[0.0] > 0, fp


@pytest.mark.parametrize("deg", [0.0, 45.0])
def test_instances_layout_tests_the_oriented_box(ctx, deg):
    _, c, _ = render(ctx, floor_scene(rotation_deg=deg), decals="ray-query", lights="none",
                     blend="layered-wboit", decal_params={"layout": "instances"})
    ratio = c["decal_candidates"] / c["decal_overlaps"]
    print(f"instances layout, {deg:.0f} deg: candidates/true {ratio:.4f}")
    assert c["decal_overlaps"] > 0 and 1.0 <= ratio <= 1.01, c


def test_layered_wboit_vs_ordered_error_is_measured(ctx, references):
    s, _ = references["overlapping-layers"]
    ordered, _, _ = render(ctx, s, decals="brute-force", lights="none", blend="ordered")
    img, _, _ = render(ctx, s, decals="ray-query", lights="none", blend="layered-wboit")
    e = image_error(img, ordered)
    print(f"ray-query layered-wboit vs brute-force ordered: {e}")
    assert np.isfinite(e["rmse"])


@pytest.mark.parametrize("layout", LAYOUTS)
def test_kbuffer_ordered_matches_brute_force_when_it_fits(ctx, references, layout):
    s, (_, _, rcnt) = references["overlapping-layers"]
    k = int(rcnt[..., 1].max())
    ref, rc, _ = render(ctx, s, decals="brute-force", lights="none", blend="ordered")
    img, c, cnt = render(ctx, s, decals="ray-query", lights="none", blend="ordered",
                         decal_params={"layout": layout, "k": k})
    assert_close(img, ref, f"k-buffer k={k}")
    assert c["decals_kbuffer_overflow_pixels"] == 0 and c["decal_overlaps"] == rc["decal_overlaps"]
    # a too small k-buffer drops hits and says so
    img1, c1, _ = render(ctx, s, decals="ray-query", lights="none", blend="ordered",
                         decal_params={"layout": layout, "k": 1})
    over = int((cnt[..., 1] > 1).sum())
    assert c1["decals_kbuffer_overflow_pixels"] == over > 0
    assert c1["decals_kbuffer_dropped"] == int(np.maximum(cnt[..., 1].astype(np.int64) - 1, 0).sum())
    print(f"k=1 error vs ordered: {image_error(img1, ref)}")


# -- lights -------------------------------------------------------------------------------------
def light_scene(name, n=12, inside=False, seed=2):
    s = builtin_scene(name, width=W, height=H)
    li = scatter_lights(s, n, height=0.3, intensity=0.4, seed=seed)
    if inside:  # one light whose sphere holds the camera
        cam = s.camera.position
        li = Lights.concat(li, Lights(position=(cam + np.array([0.3, -0.6, -0.4]))[None], color=[[1.0, 0.9, 0.7]],
                                      intensity=[0.2]))
        assert np.linalg.norm(li.position[-1] - cam) < li.radius(5 / 256)[-1]
    return with_lights(s, li)


@pytest.mark.parametrize("scene,inside", [("floor", False), ("arena", False), ("floor", True), ("arena", True)])
@pytest.mark.parametrize("falloff", ["windowed", "paper"])
def test_lights_match_brute_force(ctx, scene, inside, falloff):
    s = light_scene(scene, inside=inside)
    ref, rc, rcnt = render(ctx, s, decals="none", lights="brute-force", falloff=falloff)
    img, c, cnt = render(ctx, s, decals="none", lights="ray-query", falloff=falloff)
    assert rc["light_overlaps"] > 0
    assert_close(img, ref, f"lights {scene} inside={inside} {falloff}")
    assert c["light_overlaps"] == rc["light_overlaps"]  # each light counted once, exactly
    np.testing.assert_array_equal(cnt[..., 3], rcnt[..., 3])
    assert np.all(cnt[..., 2] >= cnt[..., 3]) and c["light_candidates"] < rc["light_candidates"]


def test_lights_paper_cube_counts_the_cube(ctx):
    s = light_scene("floor")
    _, cube_ref, _ = render(ctx, s, decals="none", lights="brute-force", falloff="paper")
    _, sphere, _ = render(ctx, s, decals="none", lights="ray-query", falloff="windowed")
    _, cube, _ = render(ctx, s, decals="none", lights="ray-query", falloff="windowed",
                        light_params={"paper_cube": True})
    assert cube["light_overlaps"] == cube_ref["light_overlaps"] > sphere["light_overlaps"]


def test_physical_falloff_is_refused(ctx):
    with pytest.raises(TechniqueError, match="falloff"):
        render(ctx, light_scene("floor"), decals="none", lights="ray-query", falloff="physical")


# -- empty scenes and parameters ---------------------------------------------------------------
@pytest.mark.parametrize("blend", ["layered-wboit", "ordered"])
def test_zero_decals_and_lights(ctx, blend):
    s = builtin_scene("floor", width=W, height=H)
    ref, _, _ = render(ctx, s, decals="brute-force", lights="brute-force", blend=blend)
    for layout in LAYOUTS:
        img, c, _ = render(ctx, s, decals="ray-query", lights="ray-query", blend=blend,
                           decal_params={"layout": layout})
        assert_close(img, ref, "empty")
        assert c["decal_candidates"] == c["light_candidates"] == 0


def test_build_passes_are_timed(ctx):
    from harness.render.frame import FrameConfig, Renderer
    s = light_scene("floor", n=4)
    s = with_decals(s, scatter_decals(s, 20, seed=4))
    for layout in LAYOUTS:
        with Renderer(ctx, s, FrameConfig(decals="ray-query", lights="ray-query", blend="layered-wboit",
                                          decal_params={"layout": layout})) as r:
            t = r.render(2)[-1]
            assert "frame/decals/build" in t and "frame/lights/build" in t and t["frame/decals/build"] >= 0


def test_bad_parameters(ctx):
    s = floor_scene(n=5)
    with pytest.raises(TechniqueError, match="layout"):
        render(ctx, s, decals="ray-query", lights="none", blend="layered-wboit", decal_params={"layout": "bvh"})
    with pytest.raises(TechniqueError, match="k ="):
        render(ctx, s, decals="ray-query", lights="none", blend="ordered", decal_params={"k": 0})


# -- host-side helpers of harness.gpu.accel ------------------------------------------------------
def test_instance_records_pack_like_the_c_struct():
    class B:
        address = 0x1234_5678_9ABC
    m = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    rec = instance_records(m, B, custom_index=[7, (1 << 24) - 1], mask=0x0F, sbt_offset=3, flags=0x8)
    assert rec.dtype == INSTANCE_DTYPE and rec.dtype.itemsize == 64
    np.testing.assert_array_equal(rec["m"], m.reshape(2, 12))
    assert list(rec["a"]) == [7 | 0x0F << 24, (1 << 24) - 1 | 0x0F << 24]
    assert list(rec["b"]) == [3 | 0x8 << 24] * 2 and list(rec["ref"]) == [B.address] * 2
    with pytest.raises(GpuError, match="24 bits"):
        instance_records(m, B, custom_index=[0, 1 << 24])


def test_morton_order():
    g = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    codes = morton_codes(g)
    # x holds the most significant bit of each triple, z the least
    assert codes[4] == 0x24924924 and codes[2] == 0x12492492 and codes[1] == 0x09249249
    assert list(np.argsort(codes)) == list(morton_order(g))
    assert codes[0] == 0 and codes[-1] == (1 << 30) - 1
    # neighbours on the curve are spatially close: a sorted random cloud has short steps
    rng = np.random.default_rng(0)
    p = rng.random((4096, 3))
    step_sorted = np.linalg.norm(np.diff(p[morton_order(p)], axis=0), axis=1).mean()
    step_random = np.linalg.norm(np.diff(p, axis=0), axis=1).mean()
    assert step_sorted < 0.2 * step_random

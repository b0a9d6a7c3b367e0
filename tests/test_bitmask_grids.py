"""The bitmask techniques, implicit-grid (Ikkala et al. 2024) and z-binning (Drobot 2017), for
decals and lights, against the brute-force reference.

Tolerances, as for clustered: images equal brute force's within max_abs <= 1/255 (display
values, harness.metrics.image_error); true-overlap counters (decals cnt.y, lights cnt.w) equal
brute force's EXACTLY, per pixel, and candidates >= true overlaps on every pixel. Both walk their
bitmasks in ascending packed index = (layer, weight, index) order, the order brute force blends
and sums in, so `ordered` must be bit-identical to brute force: checked on an order-sensitive pile
of hundreds of translucent decals in three layers. The spatial bit orders (implicit-grid morton,
z-binning depth) find the same candidates on every pixel and equal brute force within the same
tolerance (their sums run in another order); `ordered` decals are refused with them.
Reflections (implicit-grid only: it lives in world space), as in test_shading_paths.py:
brute-force vs implicit-grid max_abs <= 2/255 and at most 4 pixels off by more than 1/255, the
bounds of the ray-query reflection tests (measured: identical on the deferred path, max_abs 1.1e-4
on forward and visibility buffer); z-binning must miss the mirrored paint (max_abs > 0.1 there) like clustered.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import render
from harness import gpu
from harness.metrics import image_error
from harness.scene import Decals, Lights, builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer
from test_shading_paths import mirror_scene

W, H = 128, 72
TOL = 1 / 255
MIRROR_TOL = 2 / 255
TECHS = ("implicit-grid", "z-binning")
PATHS = ("deferred", "forward", "visibility-buffer")


def make_decals(center, R, he, layer=None, opacity=None, seed=0):
    n = len(center)
    rng = np.random.default_rng(seed)
    return Decals(center=np.asarray(center, np.float64), rotation=np.broadcast_to(R, (n, 3, 3)).astype(np.float32),
                  half_extents=np.broadcast_to(np.asarray(he, np.float32), (n, 3)).copy(),
                  layer=np.zeros(n, np.uint32) if layer is None else layer.astype(np.uint32),
                  weight=rng.uniform(0.5, 2.0, n).astype(np.float32),
                  material=rng.integers(0, 4, n).astype(np.uint32),
                  opacity=np.ones(n, np.float32) if opacity is None else opacity.astype(np.float32))


def spun_on_floor(angles):
    """Rotation matrices (columns = local x, y, z) lying on the floor, spun about +y."""
    c, s = np.cos(angles), np.sin(angles)
    R = np.zeros((len(angles), 3, 3))
    R[:, :, 0] = np.stack([c, np.zeros_like(c), -s], -1)
    R[:, :, 1] = np.stack([-s, np.zeros_like(c), -c], -1)
    R[:, :, 2] = [0.0, 1.0, 0.0]
    return R


def floor():
    return builtin_scene("floor", width=W, height=H)


def scene_axis_aligned():
    s = floor()
    rng = np.random.default_rng(1)
    n = 80
    c = np.stack([rng.uniform(-3, 3, n), np.zeros(n), rng.uniform(5, 10.5, n)], -1)
    R = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # columns x, -z, y
    d = make_decals(c, R, (0.3, 0.3, 0.1), seed=1)
    # one big box holding the camera: it crosses the near plane
    big = make_decals([[0.0, 0.0, 11.0]], R, (1.5, 1.5, 2.0), seed=2)
    return with_decals(s, Decals.concat(d, big))


def scene_rotated():
    s = floor()
    return with_decals(s, scatter_decals(s, 150, size=0.6, rotation_deg=45.0, layers=3, seed=3))


def scene_pile(n=300):
    """Hundreds of translucent decals on one spot, in three layers: the result depends on the order."""
    s = floor()
    rng = np.random.default_rng(4)
    c = np.stack([rng.normal(0, 0.08, n), np.zeros(n), 9.0 + rng.normal(0, 0.08, n)], -1)
    he = np.array([0.4, 0.4, 0.1]) * rng.uniform(0.6, 1.2, (n, 1))
    return with_decals(s, make_decals(c, spun_on_floor(rng.uniform(0, 2 * math.pi, n)), he,
                                      layer=rng.integers(0, 3, n), opacity=rng.uniform(0.1, 0.6, n), seed=5))


def scene_many():
    """3000 small decals: 94 words, so the walk crosses several coarse words."""
    s = floor()
    return with_decals(s, scatter_decals(s, 3000, size=0.3, layers=2, seed=6))


DECAL_SCENES = {"axis-aligned": scene_axis_aligned, "rotated-45": scene_rotated, "pile-300x3": scene_pile,
                "many-3000": scene_many}


def assert_matches(tech_out, ref_out, overlap: int, what: str, tol=TOL):
    (img, _, cnt), (ref, _, cref) = tech_out, ref_out
    err = image_error(img, ref)
    assert err["max_abs"] <= tol, f"{what}: {err}"
    np.testing.assert_array_equal(cnt[..., overlap], cref[..., overlap], err_msg=f"{what}: true overlaps")
    assert np.all(cnt[..., overlap - 1] >= cnt[..., overlap]), f"{what}: fewer candidates than overlaps"
    assert cnt[..., overlap].sum() > 0, f"{what}: nothing overlaps"


@pytest.mark.parametrize("blend", ["ordered", "layered-wboit"])
@pytest.mark.parametrize("which", list(DECAL_SCENES))
@pytest.mark.parametrize("tech", TECHS)
def test_decals_equal_brute_force(ctx, tech, which, blend):
    scene = DECAL_SCENES[which]()
    ref = render(ctx, scene, decals="brute-force", lights="none", blend=blend)
    out = render(ctx, scene, decals=tech, lights="none", blend=blend)
    assert_matches(out, ref, 1, f"{tech} {which} {blend}")
    tot, tref = out[1], ref[1]
    assert tot["decal_overlaps"] == tref["decal_overlaps"]
    assert tot["decal_false_positives"] == tot["decal_candidates"] - tot["decal_overlaps"] >= 0
    # the masks cull: far fewer candidates than brute force's every-decal-everywhere
    assert tot["decal_candidates"] < tref["decal_candidates"] / 4


@pytest.mark.parametrize("tech", TECHS)
def test_ordered_is_exact(ctx, tech):
    """On the pile, order matters (ordered vs layered-wboit differ a lot); the bitmask walk gives
    brute force's ordered image bit for bit: it visits decals in blend order, no per-pixel sort."""
    scene = scene_pile()
    ref, tref, _ = render(ctx, scene, decals="brute-force", lights="none", blend="ordered")
    wboit, _, _ = render(ctx, scene, decals="brute-force", lights="none", blend="layered-wboit")
    assert image_error(wboit, ref)["max_abs"] > 4 * TOL
    img, tot, cnt = render(ctx, scene, decals=tech, lights="none", blend="ordered")
    assert cnt[..., 1].max() >= 200  # hundreds of decals on some pixels
    np.testing.assert_array_equal(img, ref)


@pytest.mark.parametrize("tech,params", [
    ("implicit-grid", {"resolution": 1}), ("implicit-grid", {"resolution": 7}),
    ("implicit-grid", {"resolution": 4096}),
    ("z-binning", {"tile": 1, "bins": 1}), ("z-binning", {"tile": 7, "bins": 3000}),
    ("z-binning", {"tile": 4096, "bins": 64})])
def test_other_grid_sizes(ctx, tech, params):
    scene = scene_rotated()
    ref = render(ctx, scene, decals="brute-force", lights="none")
    out = render(ctx, scene, decals=tech, lights="none", decal_params=params)
    assert_matches(out, ref, 1, f"{tech} {params}")


def test_finer_grids_test_fewer_candidates(ctx):
    scene = scene_many()
    ig = [render(ctx, scene, decals="implicit-grid", lights="none", decal_params={"resolution": r})[1]
          for r in (8, 64, 512)]
    assert ig[0]["decal_candidates"] > ig[1]["decal_candidates"] > ig[2]["decal_candidates"]
    zb = [render(ctx, scene, decals="z-binning", lights="none", decal_params={"tile": 16, "bins": b})[1]
          for b in (1, 16, 256)]
    assert zb[0]["decal_candidates"] > zb[1]["decal_candidates"] > zb[2]["decal_candidates"]
    assert len({t["decal_overlaps"] for t in ig + zb}) == 1


@pytest.mark.parametrize("tech", TECHS)
def test_masks_are_conservative(ctx, tech):
    """Read the masks back: every decal whose box contains a G-buffer point (numpy float64) has its
    bit in that point's cells (implicit-grid: all three axes; z-binning: its tile and its bin)."""
    scene = scene_rotated()
    cam = scene.camera
    with Renderer(ctx, scene, FrameConfig(decals=tech, lights="none")) as r:
        r.render(1)
        t = r.techniques["decals"]
        pos = r.gbuffer[3].read()
        order = r.decal_order
        stats = t.stats()
        if tech == "implicit-grid":
            masks, (lo, hi) = t.structure.row_masks(), t.structure.bounds()
        else:
            (tiles, bins), (zlo, zhi) = t.structure.row_masks(), t.structure.depth_range()
    ys, xs = np.nonzero(pos[..., 3] != 0)
    p = pos[ys, xs, :3].astype(np.float64)
    hit = scene.decals.contains(p + cam.position)[:, order]  # columns in packed (blend) order
    assert hit.sum() > 100
    pi, di = np.nonzero(hit)
    word, bit = di // 32, (di % 32).astype(np.uint32)
    if tech == "implicit-grid":
        res = stats["resolution"]
        assert np.all(lo < hi)
        scale = res / float((hi - lo).max())  # cubic cells: res of them on the longest axis
        cells = np.clip(np.floor((p - lo) * scale), 0, res - 1).astype(np.int64)
        for a in range(3):
            assert np.all((masks[a, cells[pi, a], word] >> bit) & 1), f"axis {a}"
        pop = np.unpackbits(masks.view(np.uint8)).sum()
        assert stats["binned_entries"] == pop  # one bit per (item, axis, cell)
    else:
        tile, nb = 16, stats["bins"]
        z = p @ cam.view_rotation()[2]
        b = np.clip(np.floor((z - zlo) * (nb / (zhi - zlo))), 0, nb - 1).astype(np.int64)
        assert np.all((tiles[ys[pi] // tile, xs[pi] // tile, word] >> bit) & 1)
        assert np.all((bins[b[pi], word] >> bit) & 1)
        assert stats["tile_entries"] == np.unpackbits(tiles.view(np.uint8)).sum()
        assert stats["bin_entries"] == np.unpackbits(bins.view(np.uint8)).sum()


# -- lights --------------------------------------------------------------------------------------
def lights_floor():
    s = floor()
    return with_lights(s, scatter_lights(s, 80, height=0.1, intensity=0.05, seed=1))


def lights_arena():
    s = builtin_scene("arena", width=W, height=H)
    return with_lights(s, scatter_lights(s, 80, height=0.3, intensity=0.3, seed=2))


def lights_camera_inside():
    s = floor()
    cam = s.camera
    li = scatter_lights(s, 30, height=0.1, intensity=0.05, seed=3)
    inside = Lights(position=(cam.position + 0.3 * cam.forward())[None], color=np.array([[1.0, 0.8, 0.6]]),
                    intensity=np.array([1.0]))
    return with_lights(s, Lights.concat(li, inside))


def lights_many():
    s = floor()
    return with_lights(s, scatter_lights(s, 2000, height=0.05, intensity=0.01, seed=4))


def lights_zero_distance(ctx):
    """Lights exactly at shaded points (d = 0 at those pixels, bit for bit in camera-relative
    float32), half of them with intensity 0 (radius 0: they touch only their own point)."""
    s = floor()
    with Renderer(ctx, s, FrameConfig(decals="none", lights="none")) as r:
        r.render(1)
        pos = r.gbuffer[3].read()
    ys, xs = np.nonzero(pos[..., 3] != 0)
    pick = np.random.default_rng(5).choice(len(ys), 40, replace=False)
    at = pos[ys[pick], xs[pick], :3].astype(np.float64) + s.camera.position
    intensity = np.where(np.arange(40) % 2 == 0, 0.0, 0.05)
    li = Lights(position=at, color=np.ones((40, 3)), intensity=intensity)
    return with_lights(s, li)


LIGHT_SCENES = {"floor": lights_floor, "arena": lights_arena, "camera-inside": lights_camera_inside,
                "many-2000": lights_many}


@pytest.mark.parametrize("falloff", ["paper", "windowed"])
@pytest.mark.parametrize("which", list(LIGHT_SCENES) + ["zero-distance"])
@pytest.mark.parametrize("tech", TECHS)
def test_lights_equal_brute_force(ctx, tech, which, falloff):
    scene = lights_zero_distance(ctx) if which == "zero-distance" else LIGHT_SCENES[which]()
    ref = render(ctx, scene, decals="none", lights="brute-force", falloff=falloff)
    out = render(ctx, scene, decals="none", lights=tech, falloff=falloff)
    assert_matches(out, ref, 3, f"{tech} {which} {falloff}")
    assert np.isfinite(out[0]).all()
    assert out[1]["light_candidates"] < ref[1]["light_candidates"] / 4


def test_zero_radius_lights_touch_their_point(ctx):
    """A radius-0 light exactly on a shaded point is applied there (windowed: d^2 <= r^2 = 0)."""
    scene = lights_zero_distance(ctx)
    only_zero = with_lights(scene, scene.lights.subset(np.arange(0, 40, 2)))
    for tech in TECHS:
        _, tot, cnt = render(ctx, only_zero, decals="none", lights=tech, falloff="windowed")
        assert tot["light_overlaps"] >= 20, tech


SPATIAL = {"implicit-grid": "morton", "z-binning": "depth"}


@pytest.mark.parametrize("tech", TECHS)
def test_spatial_bit_orders(ctx, tech):
    """order morton / depth relabels the bits: the same candidates and overlaps on every pixel,
    images within float rounding of brute force (lights' sums and layered-wboit's sums run in
    another order), and `ordered` decals refused (the walk is no longer in blend order)."""
    order = {"order": SPATIAL[tech]}
    scene = lights_many()
    ref = render(ctx, scene, decals="none", lights="brute-force", falloff="windowed")
    blend_order = render(ctx, scene, decals="none", lights=tech, falloff="windowed")
    out = render(ctx, scene, decals="none", lights=tech, falloff="windowed", light_params=order)
    assert_matches(out, ref, 3, f"{tech} {order} lights")
    np.testing.assert_array_equal(out[2], blend_order[2])
    scene = scene_many()
    ref = render(ctx, scene, decals="brute-force", lights="none", blend="layered-wboit")
    blend_order = render(ctx, scene, decals=tech, lights="none", blend="layered-wboit")
    out = render(ctx, scene, decals=tech, lights="none", blend="layered-wboit", decal_params=order)
    assert_matches(out, ref, 1, f"{tech} {order} decals")
    np.testing.assert_array_equal(out[2], blend_order[2])
    before = ctx.live_resources
    with pytest.raises(TechniqueError, match="'ordered' needs order 'blend'"):
        Renderer(ctx, scene, FrameConfig(decals=tech, lights="none", blend="ordered", decal_params=order))
    assert ctx.live_resources == before


# -- shading paths, reflections ------------------------------------------------------------------
@pytest.fixture(scope="module")
def decorated():
    s = floor()
    s = with_decals(s, scatter_decals(s, 40, size=1.5, layers=2, seed=1))
    return with_lights(s, scatter_lights(s, 30, seed=2))


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("tech", TECHS)
def test_shading_paths(ctx, decorated, tech, path):
    ref = render(ctx, decorated, decals="brute-force", lights="brute-force", shading=path)
    out = render(ctx, decorated, decals=tech, lights=tech, shading=path)
    assert_matches(out, ref, 1, f"{tech} decals on {path}")
    np.testing.assert_array_equal(out[2][..., 3], ref[2][..., 3])


@pytest.mark.parametrize("tech", TECHS)
def test_build_is_its_own_pass(ctx, decorated, tech):
    with Renderer(ctx, decorated, FrameConfig(decals=tech, lights=tech)) as r:
        times = r.render(2)[-1]
    assert {"frame/decals/build", "frame/lights/build"} <= set(times)
    assert all(times[k] >= 0 for k in times)


def _needs_ray_query(ctx):
    if not ctx.info.has("ray_query"):
        pytest.skip("reflections need ray queries")


def _run_mirror(ctx, scene, **cfg):
    with Renderer(ctx, scene, FrameConfig(reflections=True, **cfg)) as r:
        r.render(1)
        return r.image(), r.reflective_mask()


@pytest.mark.parametrize("path", PATHS)
def test_implicit_grid_at_reflection_hits(ctx, path):
    """The paint and the light next to it are out of view: seen only in the mirror. The implicit
    grid finds them at the reflection hits like brute force; z-binning cannot (screen space)."""
    _needs_ray_query(ctx)
    s = mirror_scene(lights=True)
    ref, mask = _run_mirror(ctx, s)
    bare, _ = _run_mirror(ctx, mirror_scene(with_paint=False, lights=True))
    assert mask.sum() > 200 and image_error(ref, bare, mask)["max_abs"] > 0.1
    img, m = _run_mirror(ctx, s, decals="implicit-grid", lights="implicit-grid", shading=path)
    assert (m != mask).sum() <= 4  # fp16 roughness in the G-buffer at the puddle's edge
    e = image_error(img, ref)
    assert e["max_abs"] <= MIRROR_TOL and e["bad_pixels"] <= 4, e
    if path == "deferred":
        zb, zm = _run_mirror(ctx, s, decals="z-binning", lights="z-binning")
        np.testing.assert_array_equal(zm, mask)
        assert image_error(zb, ref, ~mask)["max_abs"] <= MIRROR_TOL  # primary pixels fine
        assert image_error(zb, ref, mask)["max_abs"] > 0.1            # the mirror misses the paint


def test_implicit_grid_reflections_in_raygen(ctx):
    """Reflection rays through the ray-tracing pipeline (the path of devices without ray queries):
    the implicit grid's gathers run in the ray-generation shader and give the compute result."""
    if not (ctx.info.has("ray_tracing_pipeline") and ctx.info.has("ray_query")):
        pytest.skip("needs ray queries and ray-tracing pipelines")
    s = mirror_scene(lights=True)
    cfg = dict(decals="implicit-grid", lights="implicit-grid")
    comp, mask = _run_mirror(ctx, s, shading_stage="compute", **cfg)
    with Renderer(ctx, s, FrameConfig(reflections=True, shading_stage="raygen", **cfg)) as r:
        r.render(1)
        assert r.shading_stage == "raygen"
        img, m = r.image(), r.reflective_mask()
    np.testing.assert_array_equal(m, mask)
    assert image_error(img, comp)["max_abs"] <= TOL


def test_capabilities():
    import techniques
    for kind in ("decals", "lights"):
        assert techniques.get(kind, "implicit-grid").capabilities["reflections"] is True
        assert techniques.get(kind, "z-binning").capabilities["reflections"] is False


# -- empty scenes, parameters and limits ----------------------------------------------------------
@pytest.mark.parametrize("tech", TECHS)
def test_no_decals_no_lights(ctx, tech):
    scene = with_lights(with_decals(floor(), Decals.empty()), Lights.empty())
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="brute-force")
    img, tot, cnt = render(ctx, scene, decals=tech, lights=tech)
    assert image_error(img, ref)["max_abs"] == 0.0
    assert not cnt.any()


def test_nothing_in_view(ctx):
    """z-binning with every decal behind the camera: an empty depth range, no candidates."""
    s = floor()
    cam = s.camera
    behind = cam.position - 5.0 * cam.forward()
    scene = with_decals(s, make_decals(behind[None] + np.zeros((3, 1)), np.eye(3), (0.3, 0.3, 0.3)))
    with Renderer(ctx, scene, FrameConfig(decals="z-binning", lights="none")) as r:
        r.render(1)
        lo, hi = r.techniques["decals"].structure.depth_range()
        tot = r.counter_totals()
    assert lo > hi and tot["decal_candidates"] == 0 and tot["decals_tile_entries"] == 0


def test_params_checked(ctx):
    scene = lights_floor()
    for tech, params, match in [("implicit-grid", {"resolution": 0}, "resolution"),
                                ("implicit-grid", {"resolution": 1.5}, "expected an integer"),
                                ("implicit-grid", {"capacity": 8}, "unknown parameter"),
                                ("z-binning", {"tile": 0}, "tile"), ("z-binning", {"bins": 1 << 17}, "bins"),
                                ("z-binning", {"resolution": 8}, "unknown parameter"),
                                ("implicit-grid", {"order": "depth"}, "must be one of blend, morton"),
                                ("z-binning", {"order": "morton"}, "must be one of blend, depth")]:
        with pytest.raises(TechniqueError, match=match):
            Renderer(ctx, scene, FrameConfig(decals=tech, lights="none", decal_params=params))
        with pytest.raises(TechniqueError, match=match):
            Renderer(ctx, scene, FrameConfig(decals="none", lights=tech, light_params=params))
    for tech in TECHS:
        with pytest.raises(TechniqueError, match="physical"):
            Renderer(ctx, scene, FrameConfig(lights=tech, falloff="physical"))


@pytest.mark.parametrize("tech,params,match", [
    ("implicit-grid", {"resolution": 1 << 16}, "lower resolution"),
    ("z-binning", {"tile": 1, "bins": 1 << 16}, "raise tile or lower bins")])
def test_device_limits_refused(ctx, monkeypatch, tech, params, match):
    """What does not fit the device's storage buffer range or dispatch size is refused up front,
    with the parameter to change, and nothing is left behind."""
    scene = scene_rotated()
    before = ctx.live_resources
    monkeypatch.setitem(ctx.info.limits, "max_storage_buffer_range", 1 << 20)
    with pytest.raises(TechniqueError, match=match):
        Renderer(ctx, scene, FrameConfig(decals=tech, lights="none", decal_params=params))
    assert ctx.live_resources == before
    monkeypatch.setitem(ctx.info.limits, "max_compute_work_group_count_x", 1)
    with pytest.raises(gpu.UnsupportedError, match="maxComputeWorkGroupCount"):
        Renderer(ctx, scene, FrameConfig(decals=tech, lights="none"))
    assert ctx.live_resources == before
